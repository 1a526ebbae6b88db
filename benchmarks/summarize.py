"""Write the measured figures into the README from the results files (no figure is typed by hand).

Each block lies between ``<!-- NAME-RESULT -->`` and ``<!-- /NAME-RESULT -->`` in README.md and is
rewritten from ``benchmarks/results/*.json``. Usage: ``python benchmarks/summarize.py``.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from eventtransact.benchmarking import mean_sd, read_confusion

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"


def _load(name: str) -> dict | None:
    path = RESULTS / name
    return json.loads(path.read_text()) if path.is_file() else None


def _machine(m: dict) -> str:
    return f"{m.get('cpu')} ({m.get('cpu_count')} cores), torch {m.get('torch', '?')}"


def _duration(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s} s" if m else f"{s} s"


def demo() -> str | None:
    d = _load("demo.json")
    if not d:
        return None
    cm_path = RESULTS / "demo_confusion_matrix.csv"
    per_class = ""
    if cm_path.is_file():
        names, counts = read_confusion(cm_path)
        per_class = " Per class (right / recordings): " + ", ".join(
            f"{name} {row[i]}/{sum(row)}" for i, (name, row) in enumerate(zip(names, counts, strict=True))) + "."
    data = "simulating the recordings included" if d.get("fresh_data") else "recordings already cached"
    return (f"Measured by `python benchmarks/demo.py` (the two commands of `make demo`) on {_machine(d['machine'])}, "
            f"{d['date']}: fit {_duration(d['fit_seconds'])} ({data}), test {_duration(d['test_seconds'])}, "
            f"**{_duration(d['total_seconds'])}** in all; best validation accuracy {100 * d['val_acc']:.1f} % "
            f"(epoch {d['best_epoch'] + 1}); **test accuracy {100 * d['test_acc']:.1f} %** on {d['test_recordings']} "
            f"unseen recordings (5 clips each, probabilities averaged).{per_class}")


def nmnist() -> str | None:
    d = _load("nmnist_ablation.json")
    md = RESULTS / "nmnist_ablation.md"
    if not d or not md.is_file():
        return None
    def stats(variant: str) -> tuple[float, float, int] | None:
        xs = [100 * r["test_acc"] for r in d["rows"] if r["variant"] == variant]
        return (*mean_sd(xs), len(xs)) if xs else None

    base = stats("paper")
    if base is None:
        return None
    table = md.read_text().split("\n\n", 2)[-1].split("\n\nPer run:")[0].strip()
    fit = [r["fit_seconds"] for r in d["rows"] if r["variant"] == "paper"]
    lines = [f"Measured by `python benchmarks/nmnist_ablation.py` on {_machine(d['machine'])}, {d['date']} "
             f"(all runs: `benchmarks/results/nmnist_ablation.md`). The recipe (`paper` row: `L_C + L_EC`, "
             f"event augmentations on) fits in {sum(fit) / len(fit) / 60:.1f} min on average and reaches "
             f"**{base[0]:.1f} % ± {base[1]:.1f}** held-out test accuracy over {base[2]} seed(s):", "", table, ""]
    names = {"no_lec": "without `L_EC` (alpha = 0)", "no_event_aug": "without the event augmentations of the twin",
             "released_loss": "with the released code's loss (NT-Xent)"}
    for variant, text in names.items():
        st = stats(variant)
        if st is None:
            continue
        diff = st[0] - base[0]
        spread = max(st[1], base[1])
        verdict = ("within the seed-to-seed spread, so no effect is shown at this size" if abs(diff) <= spread
                   else f"{'better' if diff > 0 else 'worse'} by more than the larger standard deviation of the "
                        f"two rows ({spread:.1f}; with {min(st[2], base[2])} seeds a hint, not a significance test)")
        lines.append(f"- {text}: {st[0]:.1f} % ({diff:+.1f} points against `paper`), {verdict}.")
    return "\n".join(lines)


def binning() -> str | None:
    b = _load("binning.json")
    if not b:
        return None
    rows = ["| method | median ms | M events/s | x tonic |", "|---|---|---|---|"]
    for name, r in b["results"].items():
        rows.append(f"| {name} | {1e3 * r['median_s']:.1f} | {r['M_events_per_s']:.0f} | {r['speedup_vs_tonic']:.1f} |")
    return (f"{b['what']}, measured by `python benchmarks/binning.py` on {_machine(b['machine'])}, {b['date']}; "
            f"output identical to tonic: {b['exact_vs_tonic']}; peak extra memory "
            f"{b['to_frames_peak_extra_bytes'] / 1e6:.1f} MB for {b['events_bytes'] / 1e6:.0f} MB of events.\n\n"
            + "\n".join(rows))


def streaming() -> str | None:
    s = _load("streaming.json")
    if not s:
        return None
    c, r, cfg = s["cache"], s["recompute"], s["config"]
    return (f"Measured by `python benchmarks/streaming.py` on {_machine(s['machine'])}: VTN "
            f"{cfg['backbone']} at {cfg['img_size']}x{cfg['img_size']}, n = {cfg['n_frames']}, frames every "
            f"{cfg['spacing_us'] / 1e3:.0f} ms, a decision every {cfg['hop_ms']:.0f} ms ({cfg['weights']} weights), on "
            f"the 8 real DVS128 recordings of `dvs128_human_actions/` ({c['stream_s']:.0f} s of events, "
            f"{c['decisions']} decisions):\n\n"
            "| | median ms / decision | p95 ms | real-time factor | keeps up |\n|---|---|---|---|---|\n"
            f"| embeddings reused | {c['latency_median_ms']:.1f} | {c['latency_p95_ms']:.1f} | {c['real_time_factor']:.2f} | {c['keeps_up_in_real_time']} |\n"
            f"| whole clip recomputed | {r['latency_median_ms']:.1f} | {r['latency_p95_ms']:.1f} | {r['real_time_factor']:.2f} | {r['keeps_up_in_real_time']} |\n\n"
            f"Reuse is {s['speedup_median_latency']:.2f}x faster per decision; the largest probability difference "
            f"between the two is {s['max_prob_diff_cache_vs_recompute']:.1g}.")


def bench() -> str | None:
    parts = []
    d = _load("dataloader.json")
    if d:
        lines = [f"Data path (`python benchmarks/dataloader.py`, {_machine(d['machine'])}), clips/s with both views:",
                 "", "| config | 0 workers | 1 worker | 2 workers | step, config's VTN | step, ViT-Ti VTN | "
                 "1 worker keeps up with both |", "|---|---|---|---|---|---|---|"]
        for name, r in d["results"].items():
            vit = r.get("vit_tiny_step_clips_per_s")
            both = r["one_worker_keeps_up"] and r.get("one_worker_keeps_up_vit_tiny", True)
            lines.append(f"| {name} ({r['backbone']}) | {r['loader_clips_per_s_0_workers']:.0f} | "
                         f"{r['loader_clips_per_s_1_workers']:.0f} | {r['loader_clips_per_s_2_workers']:.0f} | "
                         f"{r['train_step_clips_per_s']:.1f} | {'-' if vit is None else f'{vit:.1f}'} | {both} |")
        lines += ["", "Steps are full training steps (both views, `L_C + L_EC`, backward, optimiser) at the "
                  "config's batch size; the ViT-Ti VTN cuts each frame into a grid of 8x8 patches (the token count and cost of ViT-Ti/16 at 128x128)."]
        parts.append("\n".join(lines))
    lat_md = RESULTS / "latency-cpu.md"
    if lat_md.is_file():
        parts.append("Latency, the paper's protocol (`python benchmarks/latency.py --device cpu`; random weights):\n\n"
                     + lat_md.read_text().strip())
    png = RESULTS / "accuracy_latency-cpu.png"
    if png.is_file():
        parts.append("![accuracy vs latency](benchmarks/results/accuracy_latency-cpu.png)\n\nAccuracies in this "
                     "plot are the paper's reported figures unless marked measured; latencies are this machine's.")
    return "\n\n".join(parts) if parts else None


def main() -> None:
    readme = REPO / "README.md"
    text = readme.read_text()
    for name, make in (("DEMO", demo), ("NMNIST", nmnist), ("BINNING", binning), ("STREAMING", streaming), ("BENCH", bench)):
        block = make()
        if block is None:
            continue
        pattern = re.compile(rf"<!-- {name}-RESULT -->.*?(<!-- /{name}-RESULT -->|$)", re.S) \
            if f"<!-- /{name}-RESULT -->" in text else re.compile(rf"<!-- {name}-RESULT -->")
        text = pattern.sub(lambda _m, b=block, n=name: f"<!-- {n}-RESULT -->\n{b}\n<!-- /{n}-RESULT -->", text, count=1)
    readme.write_text(text)
    print(f"updated {readme}")


if __name__ == "__main__":
    main()
