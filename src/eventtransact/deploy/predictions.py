"""Prediction tables: one row per recording (or window of one) with the predicted class and the
probabilities by class name, as CSV or JSON lines (``eventtransact predict``, and Lightning's ``predict``
through :class:`eventtransact.commands.lightning.PredictionsCSV`)."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import IO

import numpy as np

__all__ = ["FORMATS", "Prediction", "PredictionWriter"]

FORMATS = {".csv": "csv", ".jsonl": "jsonl", ".json": "jsonl"}


@dataclass(frozen=True)
class Prediction:
    """The prediction of one recording (``window_ms`` None) or of one window ``[start, end)`` of it."""

    recording: str
    probs: np.ndarray  # (classes,)
    window_ms: tuple[float, float] | None = None
    true: str | None = None


class PredictionWriter:
    """Writes :class:`Prediction` rows to an open file as CSV (a header naming the classes) or JSON lines."""

    def __init__(self, out: IO[str], classes: Sequence[str], fmt: str) -> None:
        if fmt not in ("csv", "jsonl"):
            raise ValueError(f"format must be csv or jsonl, got {fmt!r}")
        self.out, self.classes, self.fmt = out, [str(c) for c in classes], fmt
        self._csv = csv.writer(out) if fmt == "csv" else None
        if self._csv is not None:
            self._csv.writerow(["recording", "window_start_ms", "window_end_ms", "true", "predicted", "confidence",
                                *(f"p_{c}" for c in self.classes)])

    def write(self, row: Prediction) -> None:
        probs = np.asarray(row.probs, dtype=np.float64)
        if probs.shape != (len(self.classes),) or not np.isfinite(probs).all():
            raise ValueError(f"{row.recording}: expected {len(self.classes)} finite probabilities, got {probs}")
        k = int(probs.argmax())
        start, end = row.window_ms if row.window_ms is not None else (None, None)
        if self._csv is not None:
            self._csv.writerow([row.recording, _num(start), _num(end), row.true or "", self.classes[k],
                                f"{probs[k]:.6f}", *(f"{p:.6f}" for p in probs)])
        else:
            record = {"recording": row.recording, "window_ms": None if start is None else [start, end],
                      "predicted": self.classes[k], "confidence": round(float(probs[k]), 6),
                      "probs": {c: round(float(p), 6) for c, p in zip(self.classes, probs, strict=True)}}
            if row.true is not None:
                record["true"] = row.true
            self.out.write(json.dumps(record, allow_nan=False) + "\n")
        self.out.flush()

    def write_all(self, rows: Iterable[Prediction]) -> None:
        for row in rows:
            self.write(row)


def _num(v: float | None) -> str:
    return "" if v is None else (str(int(v)) if float(v).is_integer() else f"{v:.3f}")
