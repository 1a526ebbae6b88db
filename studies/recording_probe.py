"""What a trained model reads in recordings: its window predictions when the events are edited.

For each recording (every ``.aedat`` of ``--data``, by default the DVS128 recordings beside the checkout), the
model predicts 2 s windows every 1 s (3 test clips each, as ``eventtransact test`` with the folder config) on
the events as recorded and on edited copies:

* ``denoised``: the background-activity filter (10 ms): isolated noise events removed;
* ``drop80``: 80 % of the events dropped at random (a sparser recording of the same scene);
* ``rotated180``: every event turned by 180 degrees about the sensor's centre (the scene upside down);
* ``zoom_out``: the scene shrunk to half its size about the centre.

If an edit that keeps the scene (denoising, dropping) changes the class, the model reads that property (noise,
density); if turning the scene upside down changes nothing, it does not read where things are. Writes
``benchmarks/results/<name>.json`` and ``.md``:

    python studies/recording_probe.py --ckpt RUN/checkpoints/last.ckpt --name dvs128_probe_f7
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import _paths  # noqa: F401  (benchmarks/ on sys.path)
import numpy as np
import torch

from _support import machine_info, write_json
from eventtransact.data.augment import drop_random, warp_events
from eventtransact.deploy.inference import predict_recording
from eventtransact.events import read_events
from eventtransact.events.filters import background_activity_filter
from eventtransact.training.checkpoint import load_trained

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
DATA = REPO.parent / "shared" / "data" / "dvs128_human_actions"
WINDOW_US, STRIDE_US, CLIPS = 2_000_000, 1_000_000, 3


def edits(events: np.ndarray, sensor: tuple[int, int], rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The recording as recorded and its edited copies (see the module docstring)."""
    w, h = sensor
    return {
        "as recorded": events,
        "denoised": background_activity_filter(events, sensor, 10_000),
        "drop80": drop_random(events, 0.8, rng),
        "rotated180": warp_events(events, sensor, (0, 0, w, h), 180.0)[0],
        "zoom_out": warp_events(events, sensor, (-w // 2, -h // 2, 2 * w, 2 * h))[0],
    }


def window_probs(trained, events: np.ndarray, sensor: tuple[int, int], t0: float, t1: float) -> np.ndarray:
    """``(windows, classes)``: the probabilities of each 2 s window (every 1 s) of ``[t0, t1)``."""
    if trained.denoise_us is not None:  # a model trained with the filter sees it here too (once, not per window)
        events = background_activity_filter(events, sensor, trained.denoise_us)
    starts = np.arange(t0, max(t0 + 1, t1 - WINDOW_US + 1), STRIDE_US)
    return np.stack([predict_recording(trained.model, events, sensor, trained.frames, CLIPS, (s, s + WINDOW_US))
                     for s in starts])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ckpt", type=Path, required=True, help="a checkpoint written by eventtransact fit")
    parser.add_argument("--data", type=Path, default=DATA, help="a folder of .aedat recordings")
    parser.add_argument("--name", default="recording_probe")
    parser.add_argument("--seed", type=int, default=0, help="seeds the event drop")
    args = parser.parse_args()
    torch.set_num_threads(1)
    trained = load_trained(args.ckpt)
    files = sorted(args.data.glob("*.aedat"))
    if not files:
        raise SystemExit(f"no .aedat recordings in {args.data}")
    rng = np.random.default_rng(args.seed)
    rows = []
    for path in files:
        stream = read_events(path)
        for edit, ev in edits(stream.events, stream.sensor_size, rng).items():
            p = window_probs(trained, ev, stream.sensor_size, stream.t_start, stream.t_end)
            votes = np.bincount(p.argmax(1), minlength=len(trained.classes))
            rows.append({"file": path.name, "edit": edit, "events": int(ev.shape[0]), "windows": int(p.shape[0]),
                         "mean_probs": p.mean(0).round(4).tolist(), "windows_per_class": votes.tolist()})
            print(f"{path.name[:36]:36s} {edit:12s} " + " ".join(
                f"{c} {v}" for c, v in zip(trained.classes, votes, strict=True)), flush=True)
    ckpt = args.ckpt.resolve()
    payload = {"benchmark": "window predictions of one model on edited recordings", "machine": machine_info(),
               "checkpoint": str(ckpt.relative_to(REPO) if ckpt.is_relative_to(REPO) else ckpt), "classes": list(trained.classes), "data": args.data.name,
               "command": f"python studies/recording_probe.py --ckpt CKPT --name {args.name}",
               "rows": rows, "measured_at": time.strftime("%Y-%m-%d %H:%M:%S")}
    write_json(RESULTS / f"{args.name}.json", payload)
    (RESULTS / f"{args.name}.md").write_text(markdown(payload))
    print(json.dumps({"written": str(RESULTS / f"{args.name}.json")}))


def markdown(payload: dict) -> str:
    """One row per (recording, edit): events, and how many windows each class wins."""
    classes = payload["classes"]
    lines = [f"| recording | edit | events | {' | '.join('windows ' + c for c in classes)} | mean probabilities "
             f"({' / '.join(classes)}) |", "|---|---|---|" + "---|" * (len(classes) + 1)]
    for r in payload["rows"]:
        cells = " | ".join(str(v) for v in r["windows_per_class"])
        probs = " / ".join(f"{v:.2f}" for v in r["mean_probs"])
        lines.append(f"| {r['file']} | {r['edit']} | {r['events']:,} | {cells} | {probs} |")
    head = (f"Measured by `{payload['command']}` on {payload['machine']['cpu']} with the checkpoint "
            f"`{payload['checkpoint']}`, {payload['measured_at']}: each recording's 2 s windows (every 1 s, "
            f"{CLIPS} clips each), as recorded and edited.\n\n")
    return head + "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
