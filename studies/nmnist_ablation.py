"""The N-MNIST recipe and the event-contrastive ablation: ``benchmarks/ablation.py`` on
``configs/nmnist.yaml`` with the 1000 real N-MNIST training samples of ``../shared/data/nmnist_small``.

They are laid out as ``Train/`` (ids 1-800; the data module holds a validation split out of it) and
``Test/`` (ids 801-1000, never seen in training and never used for a choice). Variants (paired by seed):

* ``recipe``: the config as it is (cross-entropy, ``alpha = 0``);
* ``lec_paper``: ``+ L_EC`` as Eq. 2 writes it (``alpha = 1``, summed over frames, positive not in the
  denominator, other frames of the same clip as negatives);
* ``lec_released``: ``+ L_EC`` in the released code's NT-Xent form (``alpha = 1``);
* ``lec_paper_small``: Eq. 2 with ``alpha = 0.1`` (its pull scaled down towards the cross-entropy's);
* ``lec_released_batch``: NT-Xent with the frames of every clip in the batch as negatives.

Recipe changes, one at a time against ``recipe`` (run them with ``--dev``, so that no choice of the
recipe is made on ids 801-1000: ``Train`` is then ids 1-640 and ``Test`` the development ids 641-800). Each was
measured against the recipe of its day, which its results file names: 25 epochs with the checkpoint chosen on
validation (``git show 195d10c:configs/nmnist.yaml``), then 50 epochs with a validation tenth and the final epoch
kept (``git show 11d8ead:configs/nmnist.yaml``); since ``long_all`` the config trains 100 epochs on every
``Train`` recording, so ``epochs100``, ``all_train`` and ``long_all`` now repeat it and ``epochs50`` halves it:

* ``epochs50``: 50 epochs instead of 25;
* ``epochs100``: 100 epochs (against the 50-epoch recipe);
* ``frames8``: 8 frames of 50 ms every 40 ms instead of 4 of 100 ms every 75 ms (the same ~330 ms, each
  frame about half a saccade);
* ``affine``: the events themselves moved (``domain: events``): crops keeping 80-100 % of the area
  (a zoom of up to 1.12x), rotations up to 10 degrees, besides the shifts;
* ``cnn_m``: the wider spatial encoder ``event_cnn_m`` (64-128-256 channels, two convolutions per stage);
* ``r3d``: torchvision's R3D-18 (a 3D CNN, 2-channel stem) instead of the VTN, trained under bf16 autocast,
  the recipe otherwise (its frames, augmentation, schedule and final epoch);
* ``coords``: two coordinate channels (each pixel's x and y) beside the polarities (``coord_channels``), so that
  the pooled frame embedding keeps where the strokes are;
* ``frame_norm``: the frame embeddings standardised before the temporal encoder (``frame_norm: batch``);
* ``all_train``: no validation split: every ``Train`` recording trains (the recipe keeps its final epoch, so
  the split only draws a curve);
* ``ema``: an exponential moving average of the weights (decay 0.99) is validated, tested and saved;
* ``no_smoothing``: label smoothing off;
* ``rho_aug``: the paper's random aggregation window on the training view (``data.view_aug``: half the clips
  take a window of 0.5-2x ``rho``, log-uniform; no events dropped);
* ``bs16``: batches of 16 instead of 32 (twice the optimiser steps per epoch);
* ``tbins4``: each frame's 100 ms window cut into 4 parts of 25 ms counted per polarity (``frames.time_bins``: 8
  channels), so that the frame encoder sees which way the strokes moved within a frame;
* ``cutmix``: CutMix on events (``data.mix``: half the training clips take a box of 10-50 % of the sensor from
  another training recording, the labels weighted by their shares of the events);
* ``combo``: ``affine`` + ``epochs50`` + ``ema`` together.
* ``long_all``: ``epochs100`` + ``all_train`` together (each alone within its interval of the recipe).

The ``L_EC`` study (each against ``recipe``, its ``alpha = 0``): ``lec_a0.03``, ``lec_paper_small`` (0.1),
``lec_a0.3`` and ``lec_paper`` (1) sweep Eq. 2's weight; ``lec_tau0.5`` (alpha 0.1, tau 0.5),
``lec_warmup`` (alpha 0.1 reached over 10 epochs), ``lec_weak_twin`` (alpha 0.1, window scale 0.5-2x and
at most 10 % dropped instead of 0.25-4x and 5-30 %), ``lec_released_small`` (NT-Xent, alpha 0.1) and
``lec_batch_small`` (NT-Xent over the batch's frames, alpha 0.1), ``lec_others_small`` (NT-Xent whose negatives
are the frames of the batch's other clips only, alpha 0.1), and the control ``lec_twin_only`` (alpha 1e-6: the twin
view goes through the encoder, so its batch norm sees both views, while the term's pull is negligible).

The ``L_EC`` variants log the gradient norms of both loss terms at the spatial encoder.

A learning curve: ``--train-ids 200 400`` adds a variant ``train<N>`` per size, the recipe trained on ids 1-N
only (its 10 % validation split included) and tested on the same ids 801-1000; run it with ``recipe`` (ids 1-800)
to pair them by seed. It says whether the recipe is limited by the 800 training recordings.

Usage: ``python studies/nmnist_ablation.py [--seeds 0 1 2 3 4] [--variants recipe lec_paper ...]``
(``--make-tree DIR`` only lays out the tree). Writes ``benchmarks/results/nmnist_ablation.md/.json``.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
from pathlib import Path

import _paths  # noqa: F401  (benchmarks/ on sys.path)

from _support import write_json

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "nmnist_small"
RESULTS = REPO / "benchmarks" / "results"
CONFIG = REPO / "configs" / "nmnist.yaml"

_DIAG = ["--model.grad_norm_every=10"]  # gradient norms of both terms at the spatial encoder, every 10 steps
VARIANTS = {
    "recipe": [],
    "lec_paper": ["--model.alpha=1", *_DIAG],
    "lec_released": ["--model.alpha=1", "--model.loss_variant=released", *_DIAG],
    "lec_paper_small": ["--model.alpha=0.1", *_DIAG],
    "lec_released_batch": ["--model.alpha=1", "--model.loss_variant=released_batch", *_DIAG],
    "epochs50": ["--trainer.max_epochs=50"],
    "epochs100": ["--trainer.max_epochs=100"],
    "frames8": ["--data.init_args.frames.n_frames=8", "--data.init_args.frames.spacing_us=40000",
                "--data.init_args.frames.rho_us=50000"],
    "affine": ["--data.init_args.spatial.domain=events", "--data.init_args.spatial.scale=[0.8,1.0]",
               "--data.init_args.spatial.rotate=10"],
    "cnn_m": ["--model.model.init_args.backbone=event_cnn_m"],
    # a model config only (no data config: it would reset the root and logger arguments placed before it)
    "r3d": ["--config=configs/accuracy_latency/models/r3d_18.yaml", "--trainer.precision=bf16-mixed"],
    "coords": ["--model.model.init_args.coord_channels=true"],
    "frame_norm": ["--model.model.init_args.frame_norm=batch"],
    "all_train": ["--data.init_args.val_fraction=0", "--trainer.limit_val_batches=0"],
    "ema": ["--trainer.callbacks+=lightning.pytorch.callbacks.EMAWeightAveraging",
            "--trainer.callbacks.decay=0.99"],
    "no_smoothing": ["--model.label_smoothing=0"],
    # the paper's random aggregation window on the training view (half the clips, 0.5-2x), no events dropped
    "rho_aug": ["--data.init_args.view_aug={rho_prob: 0.5, rho_scale: [0.5, 2.0], drop_prob: 0}"],
    "bs16": ["--data.init_args.batch_size=16"],  # twice the optimiser steps of batch 32, noisier ones
    "tbins4": ["--data.init_args.frames.time_bins=4"],  # each 100 ms frame as 4 parts of 25 ms: 8 channels
    "cutmix": ["--data.init_args.mix={prob: 0.5, area: [0.1, 0.5]}"],
    # EventDrop (Gu et al., 2021) on the training view: random events, a time span or a box of the sensor
    "eventdrop": ["--data.init_args.view_aug={rho_prob: 0, drop_prob: 0.3, time_drop_prob: 0.3, area_drop_prob: 0.3}"],
    # the encoder's features pooled to a 4x4 grid instead of one average (where the strokes are kept), mapped to
    # 128 for the temporal encoder; no projection head (alpha = 0 does not use it)
    "pool4": ["--model.model.init_args.backbone_kwargs={pool: 4}", "--model.model.init_args.temporal_dim=128",
              "--model.model.init_args.proj_dim=null"],
    # bf16 autocast for the fit (the CPU's matrix units): a speed change, measured for what it costs in accuracy
    "bf16": ["--trainer.precision=bf16-mixed"],
    # a residual encoder (ResNet basic blocks, two per stage at the same widths: 7x the parameters), fitted in bf16
    # to stay within the fit budget; paired with ``bf16`` it is the encoder alone
    "resnet_bf16": ["--model.model.init_args.backbone=event_resnet_s", "--trainer.precision=bf16-mixed"],
    # TSM (Lin et al. 2019): a quarter of the channels entering each conv but the first shifted to the neighbouring
    # frames (an eighth each way): the per-frame encoder sees motion as R3D-18's 3D convolutions do, at no cost
    "tsm": ["--model.model.init_args.backbone_kwargs={temporal_shift: 0.25}"],
    # ``r3d`` as a config of its own (configs/nmnist_r3d.yaml, after configs/nmnist.yaml): the same model and precision
    "nmnist_r3d": ["--config=configs/nmnist_r3d.yaml"],
    # the input size: the 34x34 frames resized to 48x48 (bilinear) before the encoder, whose stages then keep twice
    # the positions (24x24 and 12x12 maps after its poolings instead of 17x17 and 8x8): the same events, more compute
    "img48": ["--data.init_args.frames.img_size=48"],
    # knowledge distillation (Hinton et al., 2015) from a trained classifier given by --teacher (e.g. the R3D-18 of
    # ``nmnist_r3d`` fitted on the same training ids): half the loss the teacher's soft labels at temperature 2, the
    # teacher under bf16 autocast; the student, and what is deployed, is the recipe's VTN
    "distill": ["--model.distill_weight=0.5", "--model.distill_temperature=2", "--model.distill_precision=bf16"],
    # function matching (Beyer et al., 2022): the teacher's probabilities alone (weight 1, temperature 1) on clips
    # that CutMix joins from two digits half the time, where the teacher says what the mixed clip shows
    "distill_mix": ["--model.distill_weight=1", "--model.distill_temperature=1", "--model.distill_precision=bf16",
                    "--data.init_args.mix={prob: 0.5, area: [0.1, 0.5]}"],
}
DISTILL = ("distill", "distill_mix")  # the variants that read --teacher
VARIANTS["combo"] = VARIANTS["affine"] + VARIANTS["epochs50"] + VARIANTS["ema"]
# twice the epochs and the validation tenth trained on (nothing is chosen on it; the curve is given up), together:
# each alone left the development score within its interval (nmnist_dev_epochs100, nmnist_dev_all); more training
# in both ways at once, within the fit budget
VARIANTS["long_all"] = VARIANTS["epochs100"] + VARIANTS["all_train"]
# the L_EC study on top of a recipe (alpha 0 = ``recipe``): Eq. 2's weight, temperature, a warm-up of alpha,
# the twin's strength, and the negatives
VARIANTS.update({
    "lec_a0.03": ["--model.alpha=0.03", *_DIAG],
    "lec_a0.3": ["--model.alpha=0.3", *_DIAG],
    "lec_tau0.5": ["--model.alpha=0.1", "--model.tau=0.5", *_DIAG],
    "lec_warmup": ["--model.alpha=0.1", "--model.alpha_warmup_epochs=10", *_DIAG],
    "lec_weak_twin": ["--model.alpha=0.1", "--data.init_args.twin.rho_scale=[0.5,2.0]",
                      "--data.init_args.twin.drop_fraction=[0.0,0.1]", *_DIAG],
    "lec_released_small": ["--model.alpha=0.1", "--model.loss_variant=released", *_DIAG],
    "lec_batch_small": ["--model.alpha=0.1", "--model.loss_variant=released_batch", *_DIAG],
    "lec_others_small": ["--model.alpha=0.1", "--model.loss_variant=released_other_clips", *_DIAG],
    # the control: the twin view through the encoder (its batch norm sees both views), the term's pull ~1e-6
    "lec_twin_only": ["--model.alpha=1e-6", *_DIAG],
})
DEV_IDS = (range(1, 641), range(641, 801))  # the development protocol: ids 801-1000 are not read
TEST_IDS = (range(1, 801), range(801, 1001))


def make_tree(dest: Path, ids: tuple[range, range] = TEST_IDS) -> Path:
    """``dest/Train`` = ids 1-800, ``dest/Test`` = ids 801-1000 (symlinks to the shared files); with
    ``ids = DEV_IDS`` Train = 1-640 and Test = 641-800."""
    from eventtransact.data.nmnist import nmnist_tree_from_list

    if not SHARED.is_dir():
        raise FileNotFoundError(f"N-MNIST subset not found at {SHARED} (this benchmark reads ../shared/data)")
    labels = SHARED / "train1K.txt"
    nmnist_tree_from_list(SHARED, labels, dest, split="Train", ids=list(ids[0]))
    nmnist_tree_from_list(SHARED, labels, dest, split="Test", ids=list(ids[1]))
    return dest


def selection_gap(rows: list[dict]) -> dict:
    """Evidence on the validation/test gap, per run of the recipe: the validation score of the chosen
    epoch (the maximum over epochs of an 80-recording estimate), the mean validation score of the last 5
    epochs (no choice made), and the held-out test accuracy. Read from each run's metrics.csv."""
    import csv
    import statistics

    out = []
    for r in rows:
        path = Path(r["run_dir"]) / "metrics.csv"
        if r["variant"] != "recipe" or not path.is_file():
            continue
        with path.open(newline="") as f:
            val = [float(x["val/macro_acc"]) for x in csv.DictReader(f) if x.get("val/macro_acc")]
        if val:
            out.append({"seed": r["seed"], "chosen_val": max(val), "last5_val": statistics.mean(val[-5:]),
                        "test": r["test_macro_acc"], "epochs": len(val)})
    if not out:
        return {}
    mean = {k: statistics.mean(o[k] for o in out) for k in ("chosen_val", "last5_val", "test")}
    return {"runs": out, "mean": mean}


def _ablation():
    """``benchmarks/ablation.py`` (``_paths`` put its folder on ``sys.path``)."""
    return importlib.import_module("ablation")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--variants", nargs="+", default=None, choices=list(VARIANTS),
                        help="default: recipe lec_paper lec_released (none with --train-ids)")
    parser.add_argument("--workdir", type=Path, default=REPO / "runs" / "nmnist_ablation")
    parser.add_argument("--make-tree", type=Path, default=None, help="only lay out the N-MNIST tree there")
    parser.add_argument("--results", type=Path, default=RESULTS, help="folder for nmnist_ablation.md/.json")
    parser.add_argument("--dev", action="store_true",
                        help="development protocol: train on ids 1-640, test on 641-800 (for choosing a recipe)")
    parser.add_argument("--name", default=None, help="results name (default nmnist_ablation, nmnist_dev with --dev)")
    parser.add_argument("--checkpoint", choices=["best", "last"], default="best",
                        help="test the checkpoint chosen on validation (best) or the final epoch (last); both are tested")
    parser.add_argument("--resume", action="store_true", help="keep the finished runs of the same command")
    parser.add_argument("--render", action="store_true", help="only recompute the tables from the results file")
    parser.add_argument("--retest", action="store_true",
                        help="test the last checkpoint of every finished run that lacks it, then the tables")
    parser.add_argument("--train-ids", type=int, nargs="+", default=[], metavar="N",
                        help="learning curve: a variant train<N> trained on ids 1-N (N < 800), tested on 801-1000")
    parser.add_argument("--test-variant", action="append", default=None, metavar="NAME=OVERRIDES",
                        help="every run's tested checkpoint also tested with these test overrides "
                        "(see benchmarks/ablation.py --test-variant); with --retest, added to the study")
    parser.add_argument("--jobs", type=int, default=1,
                        help="runs at once (default 1; see benchmarks/ablation.py --jobs)")
    parser.add_argument("--teacher", type=Path, default=None, metavar="CKPT",
                        help="the teacher checkpoint of the distillation variants (trained on the same training ids)")
    parser.add_argument("extra", nargs="*", help="more CLI overrides, e.g. --trainer.max_epochs=5 (after --)")
    args = parser.parse_args()
    name = args.name or ("nmnist_dev" if args.dev else "nmnist_ablation")
    ids = DEV_IDS if args.dev else TEST_IDS
    test_variants = dict(_ablation().parse_variant(t) for t in args.test_variant or [])
    if args.render or args.retest:
        if args.retest:
            _ablation().retest(args.results, name, test_variants)
        else:
            _ablation().render(args.results, name)
        add_gap(args.results / f"{name}.json")
        print((args.results / f"{name}.md").read_text())
        return
    if args.make_tree:
        print(f"N-MNIST tree: {make_tree(args.make_tree, ids)}")
        return
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.train_ids and args.dev:
        parser.error("--train-ids is a learning curve on the held-out ids 801-1000: leave out --dev")
    if any(not 10 <= n < len(TEST_IDS[0]) for n in args.train_ids):
        parser.error(f"--train-ids takes sizes in 10..{len(TEST_IDS[0]) - 1}, got {args.train_ids}")
    root = make_tree(args.workdir / ("N-MNIST-dev" if args.dev else "N-MNIST"), ids)
    extra = [f"--data.init_args.root={root}", f"--data.init_args.cache_dir={args.workdir / 'cache'}", *args.extra]
    chosen = args.variants if args.variants is not None else ([] if args.train_ids else
                                                              ["recipe", "lec_paper", "lec_released"])
    variants = {v: VARIANTS[v] for v in chosen}
    needs_teacher = [v for v in chosen if v in DISTILL]
    if needs_teacher and args.teacher is None:
        parser.error(f"the variants {needs_teacher} distil from a teacher: give its checkpoint with --teacher CKPT")
    if args.teacher is not None and not needs_teacher:
        parser.error(f"--teacher is read only by the variants {list(DISTILL)}, and none of them is chosen")
    if needs_teacher:
        args.teacher = args.teacher.expanduser().resolve()  # the fits run in the repository's folder
        if not args.teacher.is_file():
            parser.error(f"--teacher: checkpoint not found: {args.teacher}")
    for v in needs_teacher:
        variants[v] = [*variants[v], f"--model.distill_from={args.teacher}"]
    for n in args.train_ids:
        tree = make_tree(args.workdir / f"N-MNIST-train{n}", (range(1, n + 1), TEST_IDS[1]))
        variants[f"train{n}"] = [f"--data.init_args.root={tree}"]  # after the common root: this one wins
    command = "python studies/nmnist_ablation.py " + " ".join(
        shlex.quote(a) for a in sys.argv[1:] if a != "--resume")
    args.results.mkdir(parents=True, exist_ok=True)
    ab = _ablation()
    ab.run_all(CONFIG, variants, args.seeds, None, name, extra,
               args.workdir / name, args.results, args.checkpoint, args.resume, command, jobs=args.jobs,
               test_variants=test_variants)
    add_gap(args.results / f"{name}.json")
    print((args.results / f"{name}.md").read_text())


def add_gap(path: Path) -> None:
    """Store :func:`selection_gap` in the results file."""
    import json

    payload = json.loads(path.read_text())
    payload["selection_gap"] = selection_gap(payload["rows"])
    write_json(path, payload)


if __name__ == "__main__":
    main()
