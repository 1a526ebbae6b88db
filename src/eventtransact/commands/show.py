"""``eventtransact show``, ``show-clip`` and ``show-errors``: pictures of recordings, clips and errors.

Heavy imports (Lightning, the model) happen only in the commands that need them, so ``show FILE`` starts
fast. Pictures are PNG (or any format matplotlib writes, from the suffix of ``--out``) or, for ``.gif``, an
animation. Counts are checked before any work: ``--frames`` 1..500, ``--dpi`` 10..1200, ``--ncols`` >= 1.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from eventtransact.commands import checks
from eventtransact.commands.config import load_data_module, split_data_args
from eventtransact.commands.errors import UserError
from eventtransact.viz.windows import DEFAULT_FRAMES, DEFAULT_GIF_FRAMES, render_events

#: The most frames a picture may have (each is a panel of the grid or a GIF frame).
MAX_FRAMES = 500


def _out_path(out: str | None, default: str) -> Path:
    path = Path(out if out else default)
    if not path.suffix:
        raise UserError(f"--out {path}: give a file name ending in .png or .gif (or .pdf, .svg)")
    return checks.output_path(path, "--out")


def _written(path: Path, what: str) -> None:
    print(f"wrote {what}: {path}")


def _check_picture(args: argparse.Namespace) -> None:
    """The picture options shared by the commands (None: the default)."""
    checks.in_range("--frames", getattr(args, "frames", None), 1, MAX_FRAMES)
    checks.in_range("--dpi", getattr(args, "dpi", None), 10, 1200)
    checks.in_range("--ncols", getattr(args, "ncols", None), 1, MAX_FRAMES)
    checks.in_range("--fps", getattr(args, "fps", None), 0, 100, exclusive_low=True)


def _show_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eventtransact show",
        description="Render a recording (any format read_events reads), or a sample of a data module, as a "
        "grid of event frames (ON light orange, OFF blue, on grey; each frame's time window under it) "
        "or as an animated GIF.",
        epilog="Data settings of --config can be overridden with --data.KEY=VALUE, e.g. --data.root PATH.",
    )
    p.add_argument("file", nargs="?", help="a recording (omit with --config)")
    p.add_argument("--out", help="output .png / .gif (default: <file stem>.png in the current folder)")
    p.add_argument("--frames", type=int, help=f"number of frames (default {DEFAULT_FRAMES}; {DEFAULT_GIF_FRAMES} for a GIF)")
    p.add_argument("--window-ms", type=float, help="window of each frame (default: the frames tile the recording)")
    p.add_argument("--spacing-ms", type=float, help="time from one frame to the next (default: the window)")
    p.add_argument("--start-ms", type=float, default=0.0, help="start, after the first event (default 0)")
    p.add_argument("--ncols", type=int, help="columns of the grid (default up to 6)")
    p.add_argument("--fps", type=float, default=10.0, help="GIF frames per second (default 10)")
    p.add_argument("--dpi", type=int, help="resolution of a PNG (default 150)")
    p.add_argument("--format", dest="fmt", help="recording format (default: detected)")
    p.add_argument("--sensor-size", type=int, nargs=2, metavar=("W", "H"), help="sensor width and height")
    p.add_argument("--sort", action="store_true", help="sort unsorted timestamps instead of failing")
    p.add_argument("--config", help="a YAML config; renders sample --index of its data module")
    p.add_argument("--index", type=int, help="sample index (with --config)")
    p.add_argument("--split", default="train", choices=("train", "val", "test"), help="split (with --config)")
    return p


def show(argv: list[str]) -> int:
    """``eventtransact show FILE | --config CFG --index I``."""
    own, rest = split_data_args(argv)
    args = _show_parser().parse_args(own)
    _check_picture(args)
    checks.in_range("--window-ms", args.window_ms, 0, exclusive_low=True)
    checks.in_range("--spacing-ms", args.spacing_ms, 0, exclusive_low=True)
    checks.in_range("--start-ms", args.start_ms, 0)
    common = dict(frames=args.frames, window_ms=args.window_ms, spacing_ms=args.spacing_ms, start_ms=args.start_ms,
                  ncols=args.ncols, fps=args.fps, dpi=args.dpi)
    if args.config:
        if args.file:
            raise UserError("give either FILE or --config CFG --index I, not both")
        if args.index is None:
            raise UserError("--config needs --index I (the sample to show)")
        dm = load_data_module(args.config, rest)
        dm.prepare_data()
        recs = dm.recordings(args.split)
        if not 0 <= args.index < len(recs):
            raise UserError(f"--index {args.index} is outside the {args.split} split (0..{len(recs) - 1})")
        rec = recs[args.index]
        stream = rec.load()
        t_range = rec.t_range or (stream.t_start, stream.t_end)
        cls = dm.classes[rec.label] if 0 <= rec.label < len(dm.classes) else str(rec.label)
        title = f"{type(dm).__name__} {args.split}[{args.index}] {rec.name}: class {cls}, " \
                f"{stream.width} x {stream.height}"
        out = _out_path(args.out, f"{args.split}_{args.index}.png")
        path = render_events(stream.events, stream.sensor_size, t_range, out, title=title, **common)
        _written(path, "sample")
        return 0
    if rest:
        raise UserError(f"{' '.join(rest)}: --data.* settings need --config")
    if not args.file:
        raise UserError("give a recording FILE, or --config CFG --index I")
    from eventtransact.events import read_events

    stream = read_events(args.file, format=args.fmt, sensor_size=tuple(args.sensor_size) if args.sensor_size else None,
                         sort=args.sort, allow_empty=True)
    out = _out_path(args.out, Path(args.file).stem + ".png")
    title = f"{Path(args.file).name}: {len(stream):,} events, {stream.width} x {stream.height}, " \
            f"{stream.duration_us / 1e6:.2f} s"
    path = render_events(stream.events, stream.sensor_size, (stream.t_start, stream.t_end), out, title=title, **common)
    _written(path, "recording")
    return 0


def _view_label(name: str, rho_us: float, base_rho_us: float, dropped: float) -> str:
    from eventtransact.viz.render import format_ms

    scale = rho_us / base_rho_us
    rel = "" if abs(scale - 1.0) < 1e-6 else f" (×{scale:.2f})"
    return f"{name}\nρ = {format_ms(rho_us)} ms{rel}\n{100 * dropped:.0f} % events dropped"


def show_clip(argv: list[str]) -> int:
    """``eventtransact show-clip --config CFG --index I [--epoch E] [--out OUT]``."""
    p = argparse.ArgumentParser(
        prog="eventtransact show-clip",
        description="The training clip the model sees for sample I and its twin view (the L_EC view), frame by "
        "frame, with each view's window rho and the fraction of events dropped.",
        epilog="Data settings can be overridden with --data.KEY=VALUE, e.g. --data.root PATH.",
    )
    p.add_argument("--config", required=True, help="a YAML config with a data section")
    p.add_argument("--index", type=int, required=True, help="training sample index")
    p.add_argument("--epoch", type=int, default=0, help="epoch (the augmentation draw depends on it; default 0)")
    p.add_argument("--out", help="output .png / .gif (default: clip_<index>_epoch<epoch>.png)")
    p.add_argument("--ncols", type=int, help="frames per row (default up to 8)")
    p.add_argument("--fps", type=float, default=4.0, help="GIF frames per second (default 4)")
    p.add_argument("--dpi", type=int, help="resolution of a PNG (default 150)")
    own, rest = split_data_args(argv)
    args = p.parse_args(own)
    _check_picture(args)
    checks.in_range("--epoch", args.epoch, 0)
    out = _out_path(args.out, f"clip_{args.index}_epoch{args.epoch}.png")
    dm = load_data_module(args.config, rest)
    dm.prepare_data()
    ds = dm.make_dataset("train")
    if not 0 <= args.index < len(ds):
        raise UserError(f"--index {args.index} is outside the train split (0..{len(ds) - 1})")
    item = ds[(args.epoch, args.index)]
    rec = ds.recordings[args.index]
    t0 = rec.t_range[0] if rec.t_range else rec.load().t_start
    base = dm.frames.rho_us
    views = [item["clip"].numpy()]
    names = [_view_label("view" + (" (augmented)" if dm.view_aug else ""), item["clip_rho_us"], base,
                         item["clip_dropped"])]
    if "twin" in item:
        views.append(item["twin"].numpy())
        names.append(_view_label("twin (L_EC view)", item["twin_rho_us"], base, item["twin_dropped"]))
    from eventtransact.viz import render

    centers = item["centers_us"].numpy()
    cls = dm.classes[rec.label] if 0 <= rec.label < len(dm.classes) else str(rec.label)
    if out.suffix.lower() == ".gif":
        shown = [render.polarity_frames(v) for v in views]
        vmax = render.auto_vmax(np.stack(shown))
        rgbs = [render.frames_to_rgb(v, vmax, log=False) for v in shown]
        gap = np.full((rgbs[0].shape[1], 2, 3), 255, dtype=np.uint8)
        images = []
        for k in range(len(centers)):
            row = [rgbs[0][k]]
            for r in rgbs[1:]:
                row += [gap, r[k]]
            images.append(np.concatenate(row, axis=1))
        rhos = " | ".join(
            f"ρ {render.format_ms(item[f'{key}_rho_us'])} ms"
            + (f", {100 * item[f'{key}_dropped']:.0f} % dropped" if item[f"{key}_dropped"] else "")
            for key in ("clip", "twin") if key in item
        )
        labels = [f"t = {render.format_ms(c - t0)} ms   {rhos}" for c in centers]
        path = render.write_gif(render.gif_frames(images, labels, min_side=256 * len(views)), out, fps=args.fps)
    else:
        title = (f"{rec.name} (class {cls}), train sample {args.index}, epoch {args.epoch}\n"
                 f"the view and its twin share the frame centres: {len(centers)} frames, "
                 f"every {render.format_ms(dm.frames.spacing_us)} ms")
        labels = [f"t = {render.format_ms(c - t0)} ms" for c in centers]
        fig = render.twin_figure(views, names, labels, title=title, ncols=args.ncols, dpi=args.dpi or render.DPI)
        path = render.save_figure(fig, out)
    _written(path, "clip")
    return 0


def show_errors(argv: list[str]) -> int:
    """``eventtransact show-errors --ckpt_path CKPT --config CFG [--max-clips 8] [--out OUT]``."""
    p = argparse.ArgumentParser(
        prog="eventtransact show-errors",
        description="Run a trained model on the test split: the confusion matrix beside the misclassified clips "
        "(most confident first) with their true and predicted classes; the errors are listed in a CSV too.",
        epilog="Data settings can be overridden with --data.KEY=VALUE, e.g. --data.root PATH. Clips are made "
        "with the checkpoint's frame settings.",
    )
    p.add_argument("--ckpt_path", "--ckpt-path", dest="ckpt", required=True, help="a checkpoint written by fit")
    p.add_argument("--config", required=True, help="the YAML config whose data module holds the test split")
    p.add_argument("--max-clips", type=int, default=8, help="misclassified clips to show (default 8)")
    p.add_argument("--frames-per-clip", type=int, default=6, help="frames shown per clip (default 6)")
    p.add_argument("--out", help="output .png (default errors.png); the list goes to the same name .csv")
    p.add_argument("--batch-size", type=int, default=8, help="recordings per forward pass (default 8)")
    p.add_argument("--limit", type=int, help="use only the first N test recordings")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--dpi", type=int, help="resolution (default 150)")
    own, rest = split_data_args(argv)
    args = p.parse_args(own)
    _check_picture(args)
    checks.in_range("--max-clips", args.max_clips, 0, MAX_FRAMES)
    checks.in_range("--frames-per-clip", args.frames_per_clip, 1, MAX_FRAMES)
    checks.in_range("--batch-size", args.batch_size, 1, 4096)
    checks.in_range("--limit", args.limit, 1)
    out = _out_path(args.out, "errors.png")
    if out.suffix.lower() == ".gif":
        raise UserError("show-errors writes a still picture: use .png (or .pdf, .svg)")

    import torch
    from torch.utils.data import DataLoader, Subset

    from eventtransact.data.dataset import collate
    from eventtransact.deploy.inference import average_clip_probabilities
    from eventtransact.viz import render

    trained = checks.load_checkpoint(args.ckpt)
    dm = load_data_module(args.config, rest)
    if dm.frames != trained.frames:
        print(f"note: making clips with the checkpoint's frame settings {trained.frames}, not the config's {dm.frames}")
        dm.frames = trained.frames
    classes = list(trained.classes)
    if len(dm.classes) != len(classes):
        raise UserError(f"the checkpoint knows {len(classes)} classes, the data module {len(dm.classes)}")
    if tuple(dm.classes) != tuple(classes):
        print(f"note: class names differ; using the checkpoint's {classes}")
    dm.prepare_data()
    ds = dm.make_dataset("test")
    subset = ds if args.limit is None else Subset(ds, range(min(args.limit, len(ds))))
    loader = DataLoader(subset, batch_size=args.batch_size, shuffle=False, collate_fn=collate, num_workers=0)
    model = trained.model.to(args.device).eval()
    nc = len(classes)
    cm = np.zeros((nc, nc), dtype=np.int64)
    errors = []  # (p_pred, index, true, pred, p_true, clip frames)
    from tqdm.auto import tqdm

    unit = "windows" if any(getattr(r, "group", None) for r in ds.recordings) else "recordings"
    with torch.inference_mode():
        for batch in tqdm(loader, desc=f"testing {len(subset)} {unit}", unit="batch", file=sys.stderr,
                          disable=args.no_progress):
            clips = batch["clip"].to(args.device)  # (B, k, n, C, H, W)
            B, k = clips.shape[:2]
            logits = model(clips.flatten(0, 1)).logits.float().view(B, k, nc)  # (B, k, classes)
            per_clip = logits.softmax(-1)  # which clip argued most for a class
            probs = average_clip_probabilities(logits)
            pred = probs.argmax(-1).cpu()
            for b in range(B):
                y, yh = int(batch["label"][b]), int(pred[b])
                cm[y, yh] += 1
                if y != yh:
                    j = int(per_clip[b, :, yh].argmax())  # the clip that argued most for the wrong class
                    errors.append((float(probs[b, yh]), int(batch["index"][b]), y, yh, float(probs[b, y]),
                                   clips[b, j].cpu().numpy(), j, k))
    errors.sort(key=lambda e: (-e[0], e[1]))
    csv_path = out.with_suffix(".csv")
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "name", "true", "predicted", "p_predicted", "p_true"])
        for p_pred, i, y, yh, p_true, *_ in errors:
            w.writerow([i, ds.recordings[i].name, classes[y], classes[yh], f"{p_pred:.4f}", f"{p_true:.4f}"])
    examples = [
        render.ErrorExample(frames=fr, true=classes[y], pred=classes[yh], prob=p_pred,
                            name=f"{ds.recordings[i].name} (clip {j + 1}/{k})")
        for p_pred, i, y, yh, p_true, fr, j, k in errors[: args.max_clips]
    ]
    title = f"{Path(args.ckpt).name} ({len(classes)} classes, {trained.frames.n_frames}-frame clips)"
    fig = render.errors_figure(cm, classes, examples, title=title, frames_per_clip=args.frames_per_clip,
                               n_errors=len(errors), unit=unit, dpi=args.dpi or render.DPI)
    path = render.save_figure(fig, out)
    acc = np.trace(cm) / max(cm.sum(), 1)
    print(f"test accuracy {100 * acc:.2f} % on {int(cm.sum())} {unit}, {len(errors)} misclassified")
    _written(path, "errors figure")
    _written(csv_path, "errors list")
    return 0
