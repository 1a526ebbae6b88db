"""The paper's protocols, one command each: fit then test every config of a protocol with the paper's
settings (the configs' defaults: ImageNet ViT-B/16 at 224, n = 16, 100 epochs, Adam 4e-5, L_C + L_EC) and
write the measured accuracies beside the reported ones.

    python benchmarks/reproduce.py dvs-gesture --root PATH    # DVS128 Gesture, 10 and 11 classes
    python benchmarks/reproduce.py nepic --root PATH          # N-EPIC Kitchens D1->D1, D1->D2, D1->D3

(``make reproduce-dvs-gesture ROOT=PATH``, ``make reproduce-nepic ROOT=PATH``). Arguments after ``--`` go
to both ``eventtransact fit`` and ``test``, e.g. ``-- --trainer.precision=bf16-mixed``. Writes
``benchmarks/results/reproduce-<protocol>.json`` and ``.md`` with the machine, rewritten after every run
(an interrupted reproduction keeps the runs it finished).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"

#: protocol -> (row, config, top-1 % reported in the paper)
PROTOCOLS: dict[str, tuple[tuple[str, str, float], ...]] = {
    "dvs-gesture": (
        ("DVS128 Gesture, 10 classes", "configs/dvs_gesture_10.yaml", 97.69),
        ("DVS128 Gesture, 11 classes", "configs/dvs_gesture_11.yaml", 97.92),
    ),
    "nepic": (
        ("N-EPIC Kitchens D1 -> D1", "configs/nepic_d1.yaml", 74.90),
        ("N-EPIC Kitchens D1 -> D2", "configs/nepic_d1_d2.yaml", 42.43),
        ("N-EPIC Kitchens D1 -> D3", "configs/nepic_d1_d3.yaml", 46.66),
    ),
}


def cli_args(config: str, root: str, extra: list[str]) -> list[str]:
    """The arguments of ``eventtransact fit`` / ``test`` for one config."""
    return ["--config", str(REPO / config), f"--data.root={root}", *extra]


def machine_label(machine: dict) -> str:
    """``<GPU>`` or ``<CPU> (<n> cores)``: what the figures were measured on."""
    return machine.get("gpu") or f"{machine.get('cpu', 'unknown CPU')} ({machine.get('cpu_count', '?')} cores)"


def row(name: str, config: str, reported: float, result: dict) -> dict:
    """One results row: the reported figure and the measured ones (percent)."""
    return {"protocol": name, "config": config, "reported_top1": reported,
            "measured_top1": round(100 * result["test_acc"], 2), "measured_macro": round(100 * result["test_macro_acc"], 2),
            "measured_recording_top1": round(100 * result["rec_acc"], 2), "test_recordings": result["test_recordings"],
            "best_epoch": result["best_epoch"], "val_score": result["val_score"], "fit_seconds": round(result["fit_seconds"]),
            "test_seconds": round(result["test_seconds"]), "run_dir": result["run_dir"], "report": result["report"]}


def markdown(payload: dict) -> str:
    lines = [f"# Reproduction: {payload['protocol']}", "",
             f"Measured on {machine_label(payload['machine'])}, torch {payload['machine'].get('torch', '?')}, "
             f"{payload['date']}; extra arguments: {' '.join(payload['extra']) or 'none'}; checkpoint: {payload['checkpoint']}.",
             "", "| protocol | reported top-1 % | measured top-1 % | measured balanced % | best epoch | fit h |",
             "|---|---|---|---|---|---|"]
    for r in payload["rows"]:
        lines.append(f"| {r['protocol']} | {r['reported_top1']:.2f} | {r['measured_top1']:.2f} | {r['measured_macro']:.2f} "
                     f"| {r['best_epoch']} | {r['fit_seconds'] / 3600:.1f} |")
    for name, err in payload["failed"].items():
        lines.append(f"| {name} | | failed: {err.splitlines()[0][:120]} | | | |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    from _support import time_note

    parser.epilog = time_note("reproduce")
    parser.add_argument("protocol", choices=sorted(PROTOCOLS))
    parser.add_argument("--root", required=True, help="the data set's folder (--data.root of the configs)")
    parser.add_argument("--ckpt", choices=["best", "last"], default="best", help="checkpoint tested (best on validation)")
    parser.add_argument("--out-dir", type=Path, default=RESULTS)
    parser.add_argument("--only", nargs="+", default=None, help="configs to run (file names), default all of the protocol")
    parser.add_argument("--quick", action="store_true", help="a smoke run: the protocol's first config, one epoch of "
                        "2 training and 2 validation batches, results reproduce-<protocol>-quick.*")
    args = parser.parse_args(argv)
    if args.quick:
        args.only = args.only or [Path(PROTOCOLS[args.protocol][0][1]).name]
        extra = [*extra, "--trainer.max_epochs=1", "--trainer.limit_train_batches=2", "--trainer.limit_val_batches=2",
                 "--trainer.limit_test_batches=2"]

    from _support import fit_then_test, machine_info, write_json

    root = str(Path(args.root).expanduser().absolute())
    machine = machine_info()
    payload = {"protocol": args.protocol, "root": root, "extra": extra, "checkpoint": args.ckpt, "machine": machine,
               "date": time.strftime("%Y-%m-%d"), "rows": [], "failed": {}}
    stem = args.out_dir / f"reproduce-{args.protocol}{'-quick' if args.quick else ''}"
    for name, config, reported in PROTOCOLS[args.protocol]:
        if args.only and Path(config).name not in args.only and Path(config).stem not in args.only:
            continue
        print(f"== {name}: eventtransact fit/test {' '.join(cli_args(config, root, extra))}", flush=True)
        try:
            result = fit_then_test(cli_args(config, root, extra), cwd=REPO, ckpt=args.ckpt)
        except (RuntimeError, OSError, KeyError) as err:
            payload["failed"][name] = str(err)
            print(f"== {name}: failed\n{err}", file=sys.stderr, flush=True)
        else:
            payload["rows"].append(row(name, config, reported, result))
            print(f"== {name}: {payload['rows'][-1]['measured_top1']:.2f} % (reported {reported:.2f} %)", flush=True)
        write_json(stem.with_suffix(".json"), payload)
        stem.with_suffix(".md").write_text(markdown(payload))
    print(markdown(payload))
    print(f"results: {stem.with_suffix('.json')} and .md")
    return payload


if __name__ == "__main__":
    sys.exit(1 if main()["failed"] else 0)
