"""N-MNIST recipe and ablations: ``configs/nmnist.yaml`` with and without ``L_EC``, without the event
augmentations, and with the released code's loss variant, over several seeds.

The 1000 real N-MNIST training samples in ``../shared/data/nmnist_small`` are laid out as
``Train/`` (ids 1-800; a validation split is held out of it by the data module) and ``Test/``
(ids 801-1000, never seen in training). Writes ``benchmarks/results/nmnist_ablation.md`` and ``.json``.

Usage: ``python benchmarks/nmnist_ablation.py [--seeds 0 1 2] [--variants paper no_lec ...] [--max-epochs N]``
or ``--make-tree DIR`` to only lay out the tree.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

from eventtransact.benchmarking import fit_then_test, machine_info, mean_sd

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "nmnist_small"
RESULTS = REPO / "benchmarks" / "results"

VARIANTS = {
    "paper": [],  # L_C + L_EC (Eq. 2 as written), random rho + event drop for the twin
    "no_lec": ["--model.alpha=0"],
    "no_event_aug": ["--data.init_args.twin.rho_prob=0", "--data.init_args.twin.drop_prob=0"],
    "released_loss": ["--model.loss_variant=released"],
}


def make_tree(dest: Path) -> Path:
    """``dest/Train`` = ids 1-800, ``dest/Test`` = ids 801-1000 (symlinks to the shared files)."""
    from eventtransact.data.nmnist import nmnist_tree_from_list

    if not SHARED.is_dir():
        raise FileNotFoundError(f"N-MNIST subset not found at {SHARED}")
    labels = SHARED / "train1K.txt"
    nmnist_tree_from_list(SHARED, labels, dest, split="Train", ids=list(range(1, 801)))
    nmnist_tree_from_list(SHARED, labels, dest, split="Test", ids=list(range(801, 1001)))
    return dest


def run(variant: str, seed: int, root: Path, workdir: Path, extra: list[str]) -> dict:
    """Fit then test one configuration; returns its accuracies and wall times."""
    name = f"{variant}_s{seed}"
    args = ["--config", str(REPO / "configs" / "nmnist.yaml"), f"--data.init_args.root={root}",
            f"--data.init_args.cache_dir={workdir / 'cache'}", f"--trainer.logger.init_args.save_dir={workdir}",
            f"--trainer.logger.init_args.name={name}", "--trainer.enable_progress_bar=false",
            f"--seed_everything={seed}", f"--data.init_args.seed={seed}", *VARIANTS[variant], *extra]
    return {"variant": variant, "seed": seed, **fit_then_test(args, cwd=REPO)}


def table(rows: list[dict]) -> str:
    lines = ["| variant | seeds | held-out test acc % (mean ± sd) | val acc % (mean ± sd) | fit time s (mean) |",
             "|---|---|---|---|---|"]
    for variant in VARIANTS:
        rs = [r for r in rows if r["variant"] == variant]
        if not rs:
            continue
        (t, t_sd), (v, v_sd) = (mean_sd([100 * r[key] for r in rs]) for key in ("test_acc", "val_acc"))
        lines.append(f"| {variant} | {len(rs)} | {t:.1f} ± {t_sd:.1f} | {v:.1f} ± {v_sd:.1f} | "
                     f"{statistics.mean(r['fit_seconds'] for r in rs):.0f} |")
    lines += ["", "Per run:", "", "| variant | seed | test acc % | val acc % (best epoch) | fit s |", "|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (list(VARIANTS).index(r["variant"]), r["seed"])):
        lines.append(f"| {r['variant']} | {r['seed']} | {100 * r['test_acc']:.1f} | {100 * r['val_acc']:.1f} "
                     f"({r['best_epoch'] + 1}) | {r['fit_seconds']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--workdir", type=Path, default=REPO / "runs" / "nmnist_ablation")
    parser.add_argument("--make-tree", type=Path, default=None, help="only lay out the N-MNIST tree there")
    parser.add_argument("--results", type=Path, default=RESULTS, help="folder for nmnist_ablation.md/.json")
    parser.add_argument("--resume", action="store_true",
                        help="keep the runs already in results/nmnist_ablation.json and run only the missing ones")
    parser.add_argument("extra", nargs="*", help="more CLI overrides, e.g. --trainer.max_epochs=5 (after --)")
    args = parser.parse_args()
    if args.make_tree:
        print(f"N-MNIST tree: {make_tree(args.make_tree)}")
        return
    root = make_tree(args.workdir / "N-MNIST")
    args.results.mkdir(parents=True, exist_ok=True)
    out_json = args.results / "nmnist_ablation.json"
    rows = []
    if args.resume and out_json.is_file():
        old = json.loads(out_json.read_text())
        if old.get("overrides", []) != args.extra:
            raise SystemExit(f"--resume: {out_json} was made with overrides {old.get('overrides')}, not {args.extra}; "
                             "rerun without --resume (or with the same overrides)")
        rows = old["rows"]
    done = {(r["variant"], r["seed"]) for r in rows}
    for seed in args.seeds:
        for variant in args.variants:
            if (variant, seed) in done:
                continue
            r = run(variant, seed, root, args.workdir, args.extra)
            rows.append(r)
            print(f"{variant} seed {seed}: test {100 * r['test_acc']:.1f} %, val {100 * r['val_acc']:.1f} %, "
                  f"fit {r['fit_seconds']:.0f} s", flush=True)
            payload = {"machine": machine_info(), "date": time.strftime("%Y-%m-%d"), "overrides": args.extra,
                       "rows": rows}
            out_json.write_text(json.dumps(payload, indent=2) + "\n")
    m = machine_info()
    md = (f"# N-MNIST ablation (configs/nmnist.yaml)\n\nMeasured by `python benchmarks/nmnist_ablation.py "
          f"{' '.join(['--seeds', *map(str, args.seeds)])}{' -- ' + ' '.join(args.extra) if args.extra else ''}` "
          f"on {m['cpu']} ({m['cpu_count']} cores), torch {m.get('torch')}, {time.strftime('%Y-%m-%d')}.\n"
          "Train: N-MNIST training ids 1-800 (with a validation split held out of them); test: ids 801-1000, "
          "real N-MNIST training recordings never seen in training (the official test set is not available here).\n\n"
          + table(rows) + "\n")
    (args.results / "nmnist_ablation.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
