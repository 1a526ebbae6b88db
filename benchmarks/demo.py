"""The figures of ``make demo`` for the README: fit ``configs/synthetic.yaml``, test its best checkpoint.

Runs the same two commands as ``make demo`` (with the progress bar off) into a fresh data folder, so
the wall time includes simulating the recordings, as on a new machine. Writes
``benchmarks/results/demo.json``; ``python benchmarks/summarize.py`` puts it into the README.

Usage: ``python benchmarks/demo.py [--keep-cache] [--quick]``
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from _support import fit_then_test, machine_info, quick_synthetic, time_note, write_json

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "synthetic.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.epilog = time_note("demo")
    parser.add_argument("--keep-cache", action="store_true", help="reuse .cache/synthetic (wall time then excludes simulation)")
    parser.add_argument("--quick", action="store_true", help="one epoch on seven tiny recordings per split "
                        "(a smoke run of the two commands), written to demo-quick.json")
    parser.add_argument("--out", type=Path, default=None, help="default benchmarks/results/demo.json (demo-quick.json)")
    args = parser.parse_args()
    args.out = args.out or REPO / "benchmarks" / "results" / ("demo-quick.json" if args.quick else "demo.json")
    with tempfile.TemporaryDirectory() as tmp:
        root = REPO / ".cache" / "synthetic" if args.keep_cache else Path(tmp) / "synthetic"
        cli_args = ["--config", str(CONFIG), f"--data.init_args.root={root}", "--trainer.enable_progress_bar=false"]
        if args.quick:
            cli_args += [*quick_synthetic(root), f"--trainer.logger.init_args.save_dir={tmp}/runs"]
        r = fit_then_test(cli_args, cwd=REPO)
        args.out.parent.mkdir(parents=True, exist_ok=True)  # before the quick run's folder goes
        shutil.copy(r["confusion_csv"], args.out.with_name(f"{args.out.stem}_confusion_matrix.csv"))
    payload = {"what": "make demo: fit configs/synthetic.yaml, test the best checkpoint (5 clips per recording)",
               "machine": machine_info(), "date": time.strftime("%Y-%m-%d"), "fresh_data": not args.keep_cache,
               **r, "total_seconds": r["fit_seconds"] + r["test_seconds"]}
    write_json(args.out, payload)
    print(f"test accuracy {100 * r['test_acc']:.1f} % on {r['test_recordings']} recordings, best val "
          f"{100 * r['val_score']:.1f} % ({r['monitor']}), {payload['total_seconds']:.0f} s in all; wrote {args.out}")


if __name__ == "__main__":
    main()
