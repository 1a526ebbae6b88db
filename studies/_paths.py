"""Puts ``benchmarks/`` on ``sys.path``, so a study imports the measuring tools' helpers (``_support``,
``ablation``) as the tools themselves do. A study imports this module first."""

from __future__ import annotations

import sys
from pathlib import Path

BENCHMARKS = str(Path(__file__).resolve().parents[1] / "benchmarks")
if BENCHMARKS not in sys.path:
    sys.path.insert(1, BENCHMARKS)
