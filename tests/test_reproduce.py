"""benchmarks/reproduce.py: the protocol's configs are run with the data root, and the results file holds
the measured figures beside the reported ones, with the machine (fit/test replaced by a recorder)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def reproduce(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))  # the script imports its helpers as `_support`, as when it runs
    spec = importlib.util.spec_from_file_location("_benchmark_reproduce", BENCH / "reproduce.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_every_protocol_config_exists(reproduce):
    for rows in reproduce.PROTOCOLS.values():
        for _, config, reported in rows:
            assert (reproduce.REPO / config).is_file() and 0 < reported < 100


def test_runs_each_config_and_writes_results(reproduce, tmp_path, monkeypatch):
    calls = []

    def fake(args, *, cwd=None, ckpt="best"):
        calls.append(args)
        if "nepic_d1_d3" in args[1]:
            raise RuntimeError("eventtransact fit failed (exit 1):\nno data")
        return {"test_acc": 0.5, "test_macro_acc": 0.25, "rec_acc": 0.5, "test_recordings": 10, "best_epoch": 7,
                "val_score": 0.6, "fit_seconds": 7200.0, "test_seconds": 60.0, "run_dir": "runs/x/version_0",
                "report": "runs/x/version_1/test_report.json"}

    import _support

    monkeypatch.setattr(_support, "fit_then_test", fake)
    payload = reproduce.main(["nepic", "--root", str(tmp_path / "data"), "--out-dir", str(tmp_path), "--",
                              "--trainer.precision=bf16-mixed"])
    assert [Path(a[1]).name for a in calls] == ["nepic_d1.yaml", "nepic_d1_d2.yaml", "nepic_d1_d3.yaml"]
    assert all(f"--data.root={tmp_path / 'data'}" in a and a[-1] == "--trainer.precision=bf16-mixed" for a in calls)
    saved = json.loads((tmp_path / "reproduce-nepic.json").read_text())
    provenance = saved.pop("provenance")  # added by the results writer: the commit, the command, the machine, the load
    assert {"commit", "command", "machine", "load_average"} <= set(provenance)
    assert saved == json.loads(json.dumps(payload))
    assert [r["measured_top1"] for r in saved["rows"]] == [50.0, 50.0] and saved["rows"][1]["reported_top1"] == 42.43
    assert list(saved["failed"]) == ["N-EPIC Kitchens D1 -> D3"] and "cpu" in saved["machine"]
    md = (tmp_path / "reproduce-nepic.md").read_text()
    assert "| N-EPIC Kitchens D1 -> D2 | 42.43 | 50.00 | 25.00 | 7 | 2.0 |" in md
    assert reproduce.machine_label(saved["machine"]) in md and "failed: eventtransact fit failed" in md
