"""Test figures of a trained model: accuracy and balanced accuracy per sample and per recording, the
confusion matrices with per-class accuracy, and the files a test run writes (pure functions)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import torch


def class_accuracies(cm: torch.Tensor) -> list[float | None]:
    """Per-class accuracy (recall) from a confusion matrix (rows = true); ``None`` for an absent class."""
    support = cm.sum(1)
    return [None if int(support[i]) == 0 else float(cm[i, i] / support[i]) for i in range(cm.shape[0])]


def balanced_accuracy(cm: torch.Tensor) -> float:
    """The mean of the per-class accuracies over the classes present (a constant prediction: 1 / classes)."""
    accs = [a for a in class_accuracies(cm) if a is not None]
    return float(sum(accs) / len(accs)) if accs else float("nan")


def first_of_each(index: torch.Tensor) -> torch.Tensor:
    """Positions of the first row of each sample ``index``, in the order of the indices: rows that a
    distributed sampler repeated to give every process as many samples are kept once."""
    order = torch.sort(index, stable=True).indices
    ordered = index[order]
    new = torch.ones(len(ordered), dtype=torch.bool)
    new[1:] = ordered[1:] != ordered[:-1]
    return order[new]


def confusion(labels: torch.Tensor, preds: torch.Tensor, n: int) -> torch.Tensor:
    """Counts ``(n, n)``: rows = true class, columns = predicted."""
    return torch.bincount(labels.long() * n + preds.long(), minlength=n * n).view(n, n)


def evaluation_report(
    probs: torch.Tensor, labels: torch.Tensor, names: list[str], groups: list[str], class_names: list[str],
) -> dict:
    """Accuracy, balanced accuracy and confusion of the test samples, and of their recordings.

    ``groups[i]`` names the recording sample ``i`` was cut from; a recording's prediction averages the
    probabilities of its samples (windows). ``windows`` is true when some recording has several samples.
    """
    n = probs.shape[1]
    preds = probs.argmax(1)
    cm = confusion(labels, preds, n)
    report = {
        "classes": list(class_names), "samples": len(names), "windows": len(set(groups)) < len(groups),
        "sample": {"acc": float(cm.diag().sum() / cm.sum().clamp_min(1)), "macro_acc": balanced_accuracy(cm),
                   "per_class": class_accuracies(cm), "confusion": cm.tolist()},
        "predictions": [
            {"name": nm, "recording": g, "true": class_names[int(t)], "predicted": class_names[int(p)],
             "probs": [round(float(v), 6) for v in pr]}
            for nm, g, t, p, pr in zip(names, groups, labels.tolist(), preds.tolist(), probs, strict=True)
        ],
    }
    keys = sorted(set(groups))
    at = {g: i for i, g in enumerate(keys)}
    gid = torch.tensor([at[g] for g in groups])
    rec_probs = torch.zeros(len(keys), n).index_add_(0, gid, probs) / torch.bincount(gid, minlength=len(keys))[:, None]
    rec_labels = torch.zeros(len(keys), dtype=torch.long).index_copy_(0, gid, labels.long())
    rcm = confusion(rec_labels, rec_probs.argmax(1), n)
    report["recordings"] = len(keys)
    report["recording"] = {"acc": float(rcm.diag().sum() / rcm.sum().clamp_min(1)), "macro_acc": balanced_accuracy(rcm),
                           "per_class": class_accuracies(rcm), "confusion": rcm.tolist()}
    return report


def capped_report(batches: list[tuple[int, int]], max_events: int | None) -> dict:
    """What ``frames.max_events`` left out of the test clips: ``batches`` of (events in the frames' windows, events
    the capped frames counted), summed, with a one-line ``summary``."""
    events = sum(e for e, _ in batches)
    counted = sum(c for _, c in batches)
    share = counted / events if events else 1.0
    summary = (f"frames.max_events={max_events}: the test frames counted {counted:,} of the {events:,} events in "
               f"their windows ({100 * share:.1f} %; {events - counted:,} left out by the cap)")
    return {"cap": max_events, "window_events": events, "counted_events": counted, "counted_share": share,
            "summary": summary}


def write_report(report: dict, folder: Path) -> tuple[Path, ...]:
    """``confusion_matrix.csv/.png`` (samples), ``recording_confusion_matrix.csv/.png`` when samples are
    windows of longer recordings, ``predictions.csv`` and ``test_report.json``; returns their paths,
    the sample confusion matrix first and the JSON last."""
    folder.mkdir(parents=True, exist_ok=True)
    names = report["classes"]
    what = (f"{report['samples']} windows of {report['recordings']} recordings" if report["windows"]
            else f"{report['samples']} recordings")
    s = report["sample"]
    title = f"{'window' if report['windows'] else 'test'} accuracy {100 * s['acc']:.1f} %, balanced {100 * s['macro_acc']:.1f} % ({what})"
    paths = list(save_confusion_matrix(torch.tensor(s["confusion"]), names, folder, title=title))
    if report["windows"]:
        r = report["recording"]
        title = (f"recording accuracy {100 * r['acc']:.1f} %, balanced {100 * r['macro_acc']:.1f} % "
                 f"({report['recordings']} recordings, window probabilities averaged)")
        paths += save_confusion_matrix(torch.tensor(r["confusion"]), names, folder, title=title,
                                       stem="recording_confusion_matrix")
    pred_csv = folder / "predictions.csv"
    with pred_csv.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["name", "recording", "true", "predicted", *(f"p_{c}" for c in names)])
        for row in report["predictions"]:
            w.writerow([row["name"], row["recording"], row["true"], row["predicted"], *row["probs"]])
    out = folder / "test_report.json"
    out.write_text(json.dumps({k: v for k, v in report.items() if k != "predictions"}, indent=2) + "\n")
    return (*paths, pred_csv, out)


def save_confusion_matrix(
    cm: torch.Tensor, class_names: list[str], folder: Path, *, title: str | None = None, stem: str = "confusion_matrix",
) -> tuple[Path, Path]:
    """Write ``<stem>.csv`` (rows = true, columns = predicted, then each class's accuracy) and ``<stem>.png``."""
    folder.mkdir(parents=True, exist_ok=True)
    csv_path, png_path = folder / f"{stem}.csv", folder / f"{stem}.png"
    accs = class_accuracies(cm)
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["true \\ predicted", *class_names, "class accuracy"])
        for name, row, acc in zip(class_names, cm.tolist(), accs, strict=True):
            w.writerow([name, *row, "" if acc is None else f"{acc:.4f}"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eventtransact.viz.render import draw_confusion

    n = len(class_names)
    fig, ax = plt.subplots(figsize=(1.2 + 0.55 * n, 1.0 + 0.5 * n), dpi=120)
    draw_confusion(ax, cm.numpy(), class_names)
    if title is None:
        acc = float(cm.diag().sum() / cm.sum().clamp_min(1))
        title = f"test accuracy {100 * acc:.1f} %, balanced {100 * balanced_accuracy(cm):.1f} % ({int(cm.sum())} recordings)"
    ax.set_title(title, fontsize=8, wrap=True)
    fig.tight_layout()
    fig.savefig(png_path)
    plt.close(fig)
    return csv_path, png_path
