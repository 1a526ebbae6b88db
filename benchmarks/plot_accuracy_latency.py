"""Accuracy against inference time (log scale), the paper's Fig. 4, from measured latencies.

Joins a CSV of accuracies (columns ``model, accuracy, source``; optional ``dataset, label, note``) with a
latency JSON written by ``benchmarks/latency.py`` on the model name (``vtn/vit_base_patch16_224@224``,
``swin3d_b``, ...). Latencies come only from the JSON (preprocessing + forward medians by default);
an accuracy row without a latency row (e.g. I3D: torchvision has no I3D) is left out with a printed
note. ``source`` is ``paper (reported)`` (accuracy from the paper, latency measured here) or
``measured`` (both measured with this project): drawn with different markers; colours are data sets.

Writes ``accuracy_latency-<device>[...].png`` beside the latency JSON (``latency-cpu.json`` ->
``accuracy_latency-cpu.png``). Usage:
``python benchmarks/plot_accuracy_latency.py [--latency benchmarks/results/latency-cpu.json] [--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
ACCURACY_CSV = HERE / "accuracy.csv"
SOURCES = {  # source -> (marker, filled, legend text)
    "paper (reported)": ("s", False, "paper (reported):\naccuracy from the paper,\nlatency measured here"),
    "measured": ("o", True, "measured:\naccuracy and latency\nmeasured with this project"),
}
METRICS = {"total": "total_ms", "forward": "forward_ms"}


def read_accuracy(path: Path) -> list[dict]:
    """Rows of the accuracy CSV, ``accuracy`` as a float; checks the columns and the sources."""
    with Path(path).open(newline="") as f:
        reader = csv.DictReader(f)
        missing = {"model", "accuracy", "source"} - set(reader.fieldnames or ())
        if missing:
            raise ValueError(f"{path}: missing column(s) {sorted(missing)}; expected model, accuracy, source[, dataset, label, note]")
        rows = []
        for i, row in enumerate(reader, start=2):
            row = {k: (v or "").strip() for k, v in row.items() if k is not None}
            if not row.get("model"):
                continue
            if row["source"] not in SOURCES:
                raise ValueError(f"{path}:{i}: source {row['source']!r} is not one of {sorted(SOURCES)}")
            try:
                row["accuracy"] = float(row["accuracy"])
            except ValueError as e:
                raise ValueError(f"{path}:{i}: accuracy {row['accuracy']!r} is not a number") from e
            rows.append(row)
    return rows


def join(accuracy: list[dict], latency: dict, metric: str = "total") -> tuple[list[dict], list[dict]]:
    """Accuracy rows with their ``latency_ms`` from the JSON's ``results``, and the rows left out
    (with a ``reason``)."""
    key = METRICS[metric]
    results = latency.get("results", {})
    points, skipped = [], []
    for row in accuracy:
        lat = results.get(row["model"])
        if lat is None:
            skipped.append({**row, "reason": "no latency row"})
        elif key not in lat:
            skipped.append({**row, "reason": f"latency row without {key}: {lat.get('error', 'not measured')}"})
        else:
            points.append({**row, "latency_ms": float(lat[key])})
    return points, skipped


def plot(points: list[dict], latency: dict, out: Path, metric: str = "total", skipped: list[dict] | None = None) -> Path:
    """Draw the points (accuracy % vs log latency) to ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    s, m = latency.get("settings", {}), latency.get("machine", {})
    hw = m.get("gpu") or m.get("cpu", "unknown CPU")
    datasets = list(dict.fromkeys(p.get("dataset") or "unspecified" for p in points))
    colours = {d: plt.get_cmap("tab10")(i % 10) for i, d in enumerate(datasets)}
    fig, ax = plt.subplots(figsize=(9.0, 5.2), dpi=120)
    for p in points:
        marker, filled, _ = SOURCES[p["source"]]
        c = colours[p.get("dataset") or "unspecified"]
        ax.scatter(
            p["latency_ms"], p["accuracy"], marker=marker, s=70, linewidths=1.6, zorder=3,
            facecolors=c if filled else "none", edgecolors=c,
        )
        ax.annotate(p.get("label") or p["model"], (p["latency_ms"], p["accuracy"]), xytext=(7, -3),
                    textcoords="offset points", fontsize=8)
    ax.set_xscale("log")
    if points:
        lo, hi = min(p["latency_ms"] for p in points), max(p["latency_ms"] for p in points)
        ax.set_xlim(lo / 2.0, hi * 4.0)  # room for the labels on the right
        ylo, yhi = min(p["accuracy"] for p in points), max(p["accuracy"] for p in points)
        pad = max(2.0, 0.08 * (yhi - ylo))
        ax.set_ylim(max(0.0, ylo - pad), min(100.0, yhi + pad) if yhi <= 100 else yhi + pad)
    else:
        ax.text(0.5, 0.5, "no accuracy row has a latency row", transform=ax.transAxes, ha="center", va="center")
    what = "preprocessing + forward" if metric == "total" else "forward"
    ax.set_xlabel(f"inference time per clip, {what}, batch size 1 (ms, log scale)")
    ax.set_ylabel("top-1 accuracy (%)")
    prec = (s.get("backends") or [s.get("precision", "?")])[0]
    ax.set_title(f"Accuracy vs inference time on {s.get('device', '?')} ({hw}, {prec}; {s.get('n_frames', '?')} frames)",
                 fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    present = [src for src in SOURCES if any(p["source"] == src for p in points)] or list(SOURCES)
    src_handles = [
        Line2D([], [], marker=SOURCES[src][0], linestyle="none", color="0.3", markerfacecolor="0.3" if SOURCES[src][1] else "none",
               markersize=8, label=SOURCES[src][2])
        for src in present
    ]
    legend = ax.legend(handles=src_handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7.5,
                       title="marker: source", title_fontsize=8, alignment="left")
    ax.add_artist(legend)
    if datasets:
        ds_handles = [Line2D([], [], marker="o", linestyle="none", color=colours[d], markersize=7, label=d) for d in datasets]
        ax.legend(handles=ds_handles, loc="upper left", bbox_to_anchor=(1.01, 0.62), fontsize=7.5,
                  title="colour: data set", title_fontsize=8, alignment="left")
    if skipped:
        names = sorted({r["model"] for r in skipped})
        fig.text(0.01, 0.005, f"not drawn (no latency in this file): {', '.join(names)}", fontsize=6.5, color="0.35")
    fig.tight_layout(rect=(0, 0.02, 1, 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")  # keeps the legends outside the axes
    plt.close(fig)
    return out


def default_paths(device: str, quick: bool) -> tuple[Path, Path]:
    suffix = "-quick" if quick else ""
    return RESULTS / f"latency-{device}{suffix}.json", RESULTS / f"accuracy_latency-{device}{suffix}.png"


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from _support import time_note

    parser.epilog = time_note("plot_accuracy_latency")
    parser.add_argument("--latency", type=Path, default=None, help="latency JSON (default results/latency-<device>.json)")
    parser.add_argument("--accuracy", type=Path, default=ACCURACY_CSV, help="CSV: model, accuracy, source[, dataset, label, note]")
    parser.add_argument("--device", default="cpu", help="picks the default latency file")
    parser.add_argument("--metric", default="total", choices=sorted(METRICS), help="total = preprocessing + forward")
    parser.add_argument("--quick", action="store_true", help="use latency-<device>-quick.json")
    parser.add_argument("--out", type=Path, default=None, help="PNG (default: accuracy_latency-... beside the JSON)")
    args = parser.parse_args(argv)

    default_json, default_png = default_paths(args.device, args.quick)
    lat_path = args.latency or default_json
    if not lat_path.is_file():
        parser.error(f"latency file not found: {lat_path} (run benchmarks/latency.py first)")
    latency = json.loads(lat_path.read_text())
    out = args.out or (
        lat_path.with_name(lat_path.stem.replace("latency", "accuracy_latency", 1) + ".png") if args.latency else default_png
    )
    points, skipped = join(read_accuracy(args.accuracy), latency, args.metric)
    for r in skipped:
        print(f"note: not drawn: {r['model']} ({r.get('dataset') or '-'}, {r['source']}): {r['reason']}"
              + (f" - {r['note']}" if r.get("note") else ""))
    plot(points, latency, out, args.metric, skipped)
    for p in points:
        print(f"  {p['model']:34s} {p['accuracy']:6.2f} %  {p['latency_ms']:10.1f} ms  ({p['source']}, {p.get('dataset') or '-'})")
    print(f"wrote {out} ({len(points)} points)")
    return out


if __name__ == "__main__":
    main()

