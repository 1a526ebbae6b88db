"""Write the results pages from the results files (no figure is typed by hand).

``studies/manifest.yaml`` lists the studies and tools' results: for each, its question, command, data, results
files, page and the block function of this module that renders its table. Every page of ``docs/results/`` is
written here, whole; README.md's ``<!-- GLANCE-RESULT -->`` and ``<!-- DEMO-RESULT -->`` blocks (when their markers
are there) are filled from the same entries. Usage: ``python benchmarks/summarize.py``.
"""

from __future__ import annotations

import json
import re
import shutil
import statistics
from pathlib import Path

from _support import mean_sd, read_confusion, time_note

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"
SHARED_DVS128 = "../shared/data/dvs128_human_actions"


#: The results files the blocks rendered so far have looked at (present or not), by name.
READ: set[str] = set()


def _path(name: str) -> Path:
    """``benchmarks/results/<name>``, noted in :data:`READ`."""
    READ.add(name)
    return RESULTS / name


#: The pictures the blocks rendered so far show (results file names): copied beside the results pages.
IMAGES: set[str] = set()


def _image(name: str, alt: str) -> str:
    """A picture of ``benchmarks/results/`` in a results page (summarize copies it beside the pages)."""
    IMAGES.add(name)
    return f"![{alt}]({name})"


def _load(name: str) -> dict | None:
    path = _path(name)
    return json.loads(path.read_text()) if path.is_file() else None


def _machine(m: dict) -> str:
    return f"{m.get('cpu')} ({m.get('cpu_count')} cores), torch {m.get('torch', '?')}"


def _duration(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s} s" if m else f"{s} s"


def _val(d: dict) -> float:
    return d["val_score"] if "val_score" in d else d["val_acc"]  # files written before the monitor was balanced


def _monitor(d: dict) -> str:
    return "balanced accuracy" if d.get("monitor") == "val/macro_acc" else "accuracy"


def demo() -> str | None:
    d = _load("demo.json")
    if not d:
        return None
    cm_path = _path("demo_confusion_matrix.csv")
    per_class = ""
    if cm_path.is_file():
        names, counts = read_confusion(cm_path)
        per_class = " Per class (right / recordings): " + ", ".join(
            f"{name} {row[i]}/{sum(row)}" for i, (name, row) in enumerate(zip(names, counts, strict=True))) + "."
    data = "simulating the recordings included" if d.get("fresh_data") else "recordings already cached"
    return (f"Measured by `python benchmarks/demo.py` (the two commands of `make demo`) on {_machine(d['machine'])}, "
            f"{d['date']}: fit {_duration(d['fit_seconds'])} ({data}), test {_duration(d['test_seconds'])}, "
            f"**{_duration(d['total_seconds'])}** in all; best validation {_monitor(d)} {100 * _val(d):.1f} % "
            f"(epoch {d['best_epoch'] + 1}); **test accuracy {100 * d['test_acc']:.1f} %** on {d['test_recordings']} "
            f"unseen recordings (5 clips each, probabilities averaged).{per_class}")


def ablation(name: str, runs: bool = False) -> str | None:
    """The tables of a ``benchmarks/ablation.py`` results file (the per-run rows too with ``runs``)."""
    d = _load(f"{name}.json")
    md = _path(f"{name}.md")
    if not d or "summary" not in d or not md.is_file():
        return None
    table = md.read_text().split("\n\n", 2)[-1]
    table = (table if runs else table.split("\nPer run:")[0]).strip()
    load = d.get("load_average_at_end")
    load_text = f", load average {load[0]:.1f} when it ended" if load else ""
    command = d["command"].replace(SHARED_DVS128, "DVS128_ROOT")  # the developers' copy: users have their own
    note = f" Note: {d['note']}." if d.get("note") else ""
    return (f"Measured by `{command}` on {_machine(d['machine'])}, {d['date']}{load_text}; tested checkpoint: "
            f"{d.get('checkpoint', 'best')} (all runs: `benchmarks/results/{name}.md`).{note}\n\n{table}")


def nmnist_gap() -> str | None:
    d = _load("nmnist_ablation.json")
    g = (d or {}).get("selection_gap")
    if not g:
        return None
    m = g["mean"]
    rows = "\n".join(f"| {r['seed']} | {100 * r['chosen_val']:.1f} | {100 * r['last5_val']:.1f} | {100 * r['test']:.1f} |"
                     for r in g["runs"])
    return ("Where the validation/test gap comes from (balanced accuracy of the recipe's runs, from their "
            "`metrics.csv`):\n\n| seed | validation, chosen epoch % | validation, mean of the last 5 epochs % | "
            f"held-out test % |\n|---|---|---|---|\n{rows}\n| mean | {100 * m['chosen_val']:.1f} | "
            f"{100 * m['last5_val']:.1f} | {100 * m['test']:.1f} |")


def nmnist_baseline() -> str | None:
    d = _load("nmnist_baseline.json")
    if not d:
        return None
    s = d["summary"]
    lines = [f"Measured by `python studies/nmnist_baseline.py --split` on {_machine(d['machine'])}, {d['date']} "
             f"(load average {d['load_average'][0]:.1f}), {len(d['seeds'])} seeds, {d['epochs']} epochs:", "",
             "| summed-frame CNN trained on | validation acc % | held-out test acc % (ids 801-1000) | fit s |",
             "|---|---|---|---|"]
    names = {"ids_1_800": "ids 1-800 (all)", "recipe_split": "the VTN recipe's training split (val held out)"}
    for key, label in names.items():
        if key in s:
            val = s[key].get("val_acc")
            lines.append(f"| {label} | {'-' if val is None else f'{val[0]:.1f} ± {val[1]:.1f}'} | "
                         f"{s[key]['test_acc'][0]:.1f} ± {s[key]['test_acc'][1]:.1f} | {s[key]['fit_seconds']:.0f} |")
    return "\n".join(lines)


def binning() -> str | None:
    b = _load("binning.json")
    if not b:
        return None
    rows = ["| method | median ms | M events/s | x tonic |", "|---|---|---|---|"]
    for name, r in b["results"].items():
        rows.append(f"| {name} | {1e3 * r['median_s']:.1f} | {r['M_events_per_s']:.0f} | {r['speedup_vs_tonic']:.1f} |")
    load = b.get("load_average_at_start")
    load_text = f" (load average {load[0]:.2f} at the start)" if load else ""
    return (f"{b['what']}, measured by `python benchmarks/binning.py` on {_machine(b['machine'])}, {b['date']}{load_text}; "
            f"output identical to tonic: {b['exact_vs_tonic']}; peak extra memory "
            f"{b['to_frames_peak_extra_bytes'] / 1e6:.1f} MB for {b['events_bytes'] / 1e6:.0f} MB of events.\n\n"
            + "\n".join(rows))


def streaming() -> str | None:
    s = _load("streaming.json")
    if not s or "modes" not in s:
        return None
    cfg, modes = s["config"], s["modes"]
    load = s.get("load_average_at_start")
    first = next(iter(modes.values()))
    lines = [f"Measured by `python benchmarks/streaming.py` on {_machine(s['machine'])}, {s['measured_at']}"
             + (f" (load average {load[0]:.2f} at the start)" if load else "") + f": VTN {cfg['backbone']} at "
             f"{cfg['img_size']}x{cfg['img_size']}, n = {cfg['n_frames']}, frames every {cfg['spacing_us'] / 1e3:.0f} ms, "
             f"a decision every {cfg['hop_ms']:.0f} ms ({cfg['new_frames_per_decision']} new frames, one batch; "
             f"{cfg['weights']} weights), on the {len(s.get('files', []))} real DVS128 recordings of "
             f"`dvs128_human_actions/` ({first['stream_s']:.0f} s of events"
             + (f", the first {cfg['max_stream_s_per_file']:g} s of each" if cfg.get("max_stream_s_per_file") else "")
             + f", {first['decisions']} decisions per mode), every mode side by side:", "",
             "| mode | backend | cache | threads | median ms / decision | p95 ms (steady) | model ms / decision | "
             "other ms / decision | real-time factor | keeps up | max prob. difference from torch |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, m in modes.items():
        split = (f"{m['model_ms_per_decision']:.1f} | {m['other_ms_per_decision']:.2f}" if "model_ms_per_decision" in m
                 else "- | -")
        lines.append(f"| {name} | {m['backend']} | {'yes' if m['cache'] else 'no'} | {m['threads']} | "
                     f"{m['latency_median_ms']:.1f} | {m['latency_p95_ms_steady']:.1f} | {split} | "
                     f"{m['real_time_factor']:.1f} | {m['keeps_up_in_real_time']} | {m['max_prob_diff_vs_torch']:.1g} |")
    lines += ["", "Model ms: the mean time per decision inside the backend's calls (the spatial encoder on the new "
              "frames, the temporal part and head); other ms: the rest of the processing (packet checks, binning, "
              "bookkeeping). The real-time factor is the stream's time over the processing time."]
    lines += ["", f"The fastest mode within {cfg['exact_enough']:g} of torch's probabilities: "
              f"**{s['fastest_exact_enough']}**" + (f"; reusing embeddings is {s['cache_speedup_median_latency']:.1f}x "
              "faster per decision than recomputing the clip." if "cache_speedup_median_latency" in s else ".")]
    tol = cfg.get("bf16_rounding", 1e-3)
    bf16 = s.get("fastest_within_bf16_rounding") or _within_bf16(modes, s["machine"].get("torch_threads"), tol)
    if bf16 and _stream_default(s) == bf16:
        b = modes[bf16]
        where = ("has bfloat16 units and OpenVINO is installed (`bf16-weights` there without it)"
                 if bf16.startswith("openvino") else "has bfloat16 units")
        lines.append(f"The fastest mode within bf16 rounding ({tol:g}) without `torch.compile`: **{bf16}**, real-time "
                     f"factor {b['real_time_factor']:.1f}, {modes['torch']['latency_median_ms'] / b['latency_median_ms']:.2f}x "
                     f"faster per decision than torch (medians); `eventtransact stream` runs it by default (`--backend auto`) "
                     f"where the CPU {where}, and float32 `torch` elsewhere." if "torch" in modes else "")
    if s.get("fastest"):
        f = modes[s["fastest"]]
        lines.append(f"The fastest of all: **{s['fastest']}**, real-time factor {f['real_time_factor']:.1f}, p95 "
                     f"{f['latency_p95_ms_steady']:.1f} ms, probabilities within {f['max_prob_diff_vs_torch']:.1g} of "
                     "torch's.")
    if "target" in s:
        t = s["target"]
        lines.append(f"Target (real-time factor >= {t['real_time_factor']:g}, p95 < {t['p95_ms']:g} ms): "
                     + (f"met by {', '.join(t['met_by'])}." if t["met_by"] else "**not met** by any mode."))
        f = modes.get(s.get("fastest") or "", {})
        if not t["met_by"] and "model_ms_per_decision" in f:
            budget = cfg["hop_ms"] / t["real_time_factor"]
            lines.append(f"It needs at most {budget:.2f} ms of processing per decision; in {s['fastest']} the model "
                         f"alone takes {f['model_ms_per_decision']:.2f} ms and the rest "
                         f"{f['other_ms_per_decision']:.2f} ms.")
        per_file = [e[s["fastest"]]["real_time_factor"] for e in s.get("files", []) if s.get("fastest") in e]
        if len(per_file) > 1:
            lines.append(f"Recording by recording, {s['fastest']}'s real-time factor ranged from {min(per_file):.1f} to "
                         f"{max(per_file):.1f} in this run (the `files` of the results file): the recordings differ in "
                         "length and event rate, and this shared CPU's speed varies from minute to minute, which is why "
                         "every mode is run side by side.")
    return "\n".join(lines)


def _stream_default(s: dict) -> str | None:
    """What ``eventtransact stream --backend auto`` runs on this machine now (the code decides it, not the
    benchmark run); the results file's record where the package cannot be imported."""
    try:
        from eventtransact.streaming.backends import resolve_backend
    except ImportError:
        return s.get("stream_default")
    return resolve_backend("auto", "cpu")


def _within_bf16(modes: dict, threads: int | None, tol: float) -> str | None:
    """The fastest cached, uncompiled mode within ``tol`` of torch (files written before the benchmark named it)."""
    ok = [n for n, m in modes.items() if m["cache"] and "+compile" not in n and m["max_prob_diff_vs_torch"] <= tol
          and (threads is None or m["threads"] == threads)]
    return max(ok, key=lambda n: modes[n]["real_time_factor"]) if ok else None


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
    lat_md = _path("latency-cpu.md")
    if lat_md.is_file():
        settings = (_load("latency-cpu.json") or {}).get("settings", {})
        flag = " --compile" if "compile" in settings.get("backends", []) else ""
        parts.append(f"Latency, the paper's protocol (`python benchmarks/latency.py --device cpu{flag}`; random weights):\n\n"
                     + lat_md.read_text().strip())
    png = _path("accuracy_latency-cpu.png")
    if png.is_file() and not (_path("accuracy_latency.json")).is_file():
        parts.append(_image("accuracy_latency-cpu.png", "accuracy vs latency") + "\n\nAccuracies in this "
                     "plot are the paper's reported figures unless marked measured; latencies are this machine's.")
    return "\n\n".join(parts) if parts else None


def _against(name: str, base: str) -> tuple[str | None, dict | None, dict | None]:
    """The ablation block of ``name``, its results and those of ``base`` (None where either is missing)."""
    text = ablation(name)
    d, other = _load(f"{name}.json"), _load(f"{base}.json")
    return (text, d, other) if text is not None and other else (text, d, None)


def _difference(before: dict[int, float], after: dict[int, float]) -> str | None:
    """"d points [lo, hi] (95 % t interval, n seeds)": ``after`` minus ``before`` over the seeds in both (None
    under 2 seeds)."""
    from ablation import paired_difference

    seeds = sorted(set(before) & set(after))
    if len(seeds) < 2:
        return None
    p = paired_difference([before[k] for k in seeds], [after[k] for k in seeds])
    return (f"{100 * p['mean']:+.1f} points [{100 * p['ci95'][0]:+.1f}, {100 * p['ci95'][1]:+.1f}] "
            f"(95 % t interval, {len(seeds)} seeds)")


def _paired_by_seed(before: dict[int, float], after: dict[int, float]) -> str | None:
    """"a % -> b %, paired difference d points [lo, hi] (95 % t interval, n seeds)" over the seeds in both."""
    diff = _difference(before, after)
    if diff is None:
        return None
    seeds = sorted(set(before) & set(after))
    return (f"{100 * statistics.mean(before[k] for k in seeds):.1f} % -> {100 * statistics.mean(after[k] for k in seeds):.1f} %, "
            f"paired difference {diff}")


def lec_study(name: str, control: str = "twin_only", term: str = "paper") -> str | None:
    """An L_EC ablation (results ``name``) with, beside its tables at the chosen checkpoint, every variant against
    the baseline tested at the final epoch (no checkpoint chosen) and ``term`` against ``control`` (the twin view
    through the encoder without the term's pull) at both checkpoints."""
    text = ablation(name)
    d = _load(f"{name}.json")
    if text is None or d is None:
        return text
    base = d["summary"]["baseline"]

    def acc(variant: str, which: str) -> dict[int, float]:
        key = "test_acc"
        return {r["seed"]: (r["test_acc"] if which == d.get("checkpoint", "best") else r.get(f"also_{which}", {}).get(key))
                for r in d["rows"] if r["variant"] == variant and r.get("fold") is None}

    other = "last" if d.get("checkpoint", "best") == "best" else "best"
    lines = ["", f"Tested at the {other} checkpoint instead, paired by seed against `{base}`:", ""]
    for v in d["variants"]:
        if v != base and (p := _paired_by_seed(acc(base, other), acc(v, other))):
            lines.append(f"- `{v}`: {p}")
    if control in d["variants"] and term in d["variants"]:
        lines += ["", f"`{term}` against `{control}` (the same twin view through the encoder, the term's pull removed):"]
        for which in (d.get("checkpoint", "best"), other):
            if p := _paired_by_seed(acc(control, which), acc(term, which)):
                lines.append(f"- {which} checkpoint: {p}")
    return text + "\n" + "\n".join(lines)


def nmnist_final() -> str | None:
    """The N-MNIST recipe on ids 801-1000, and its paired difference from the earlier 25-epoch recipe (the same
    seeds, both tested at their last epoch)."""
    text, d, old = _against("nmnist_final", "nmnist_ablation")
    if old is None:
        return text
    new = {r["seed"]: r["test_acc"] for r in d["rows"]}
    before = {r["seed"]: r.get("also_last", {}).get("test_acc") for r in old["rows"] if r["variant"] == "recipe"}
    paired = _paired_by_seed({k: v for k, v in before.items() if v is not None}, new)
    if paired is None:
        return text
    return (text + f"\n\nAgainst the earlier recipe (25 epochs; `benchmarks/results/nmnist_ablation.md`, the same "
            f"seeds and split, its last epoch tested too): {paired}.")


def nmnist_held_variant(name: str) -> str | None:
    """A variant run on ids 801-1000 (results ``name``, e.g. ``nmnist_final_m``: the wider encoder ``event_cnn_m``
    at 25 epochs), paired by seed with ``nmnist_final`` (both tested at their last epoch)."""
    text, d, old = _against(name, "nmnist_final")
    if old is None:
        return text
    if d.get("checkpoint") != "last" or old.get("checkpoint") != "last":
        return text  # the comparison below is of final epochs
    paired = _paired_by_seed({r["seed"]: r["test_acc"] for r in old["rows"]}, {r["seed"]: r["test_acc"] for r in d["rows"]})
    if paired is None:
        return text
    fits = [r["fit_seconds"] for r in d["rows"]]
    threads = (d.get("jobs") or {}).get("threads_per_run") or d["machine"].get("torch_threads")
    return (text + f"\n\nPaired by seed with the 50-epoch `event_cnn_s` runs above (both tested at their last epoch): "
            f"{paired}. Fit {min(fits) / 60:.0f}-"
            f"{max(fits) / 60:.0f} min per seed ({threads} torch thread(s) per fit; load average "
            f"{d['load_average_at_end'][0]:.1f} when the run ended: other trainings shared the CPU).")


def fit_alone(name: str, variant: str, before: str, before_variant: str, budget_s: float = 900.0) -> str | None:
    """A configuration fitted again with nothing else running (results ``name``, ``variant``): each seed's fit time
    against ``budget_s`` and its test accuracy beside the same seed's run in ``before`` (``before_variant``)."""
    d = _load(f"{name}.json")
    if not d or not d.get("rows"):
        return None
    then = {r["seed"]: r for r in (_load(f"{before}.json") or {}).get("rows", []) if r["variant"] == before_variant}
    mine = sorted((r for r in d["rows"] if r["variant"] == variant), key=lambda r: r["seed"])
    runs = []
    for r in mine:
        old = then.get(r["seed"])
        was = (f"; the same seed in `{before}.json`: {100 * old['test_acc']:.1f} %, fit {old['fit_seconds']:.0f} s"
               if old else "")
        verdict = "within" if r["fit_seconds"] <= budget_s else "over"
        runs.append(f"seed {r['seed']}: fit {r['fit_seconds']:.0f} s ({r['fit_seconds'] / 60:.1f} min, {verdict} the "
                    f"{budget_s / 60:.0f}-minute budget), test accuracy {100 * r['test_acc']:.1f} %{was}")
    if not runs:
        return None
    load = d.get("load_average_at_end", [float("nan")])[0]
    text = (f"Fitted alone by `{d['command']}` on {d['machine']['cpu']} ({d['machine']['cpu_count']} cores), torch "
            f"{d['machine']['torch']}, {d['date']}, {d['machine'].get('torch_threads')} torch threads, one fit at a "
            f"time (load average {load:.1f} when it ended)" + (f"; note: {d['note']}" if d.get("note") else "")
            + ":\n\n" + "\n".join(f"- {run}." for run in runs))
    if len(mine) > 1:
        fits = [r["fit_seconds"] for r in mine]
        within = sum(f <= budget_s for f in fits)
        text += (f"\n\nOver the {len(mine)} seeds: test accuracy {_mean_sd_pct([r['test_acc'] for r in mine])} %, "
                 f"fit {min(fits):.0f}-{max(fits):.0f} s ({within} of {len(mine)} within the "
                 f"{budget_s / 60:.0f}-minute budget).")
    return text


def held_more_seeds(name: str, variant: str, first: str, against: str = "nmnist_final") -> str | None:
    """More seeds of a configuration fitted alone on ids 801-1000 (:func:`fit_alone` of ``name``), pooled with its
    first seeds in ``first`` and paired by seed with the VTN recipe's runs in ``against`` (their last epochs)."""
    text = fit_alone(name, variant, first, variant)
    if text is None:
        return None
    pooled = _accuracies(variant, first, name)  # refuses a seed in both files
    vtn = {r["seed"]: r["test_acc"] for r in (_load(f"{against}.json") or {}).get("rows", [])}
    paired = _paired_by_seed(vtn, pooled)
    seeds = ", ".join(map(str, sorted(pooled)))
    text += (f"\n\nPooled with the first seeds (`benchmarks/results/{first}.md`; seeds {seeds}): test accuracy "
             f"{_mean_sd_pct(list(pooled.values()))} %")
    if paired is not None:
        text += f"; against the VTN recipe's runs of `benchmarks/results/{against}.md`: {paired}"
    return text + "."


def _accuracies(variant: str, *names: str) -> dict[int, float]:
    """Seed -> test accuracy (at the file's tested checkpoint) of ``variant`` over the results files ``names``, which
    must not hold a seed twice."""
    found: dict[int, float] = {}
    for name in names:
        d = _load(f"{name}.json") or {}
        for r in d.get("rows", []):
            if r["variant"] == variant:
                if r["seed"] in found:
                    raise SystemExit(f"{name}.json: seed {r['seed']} of {variant!r} is in another file too")
                found[r["seed"]] = r["test_acc"]
    return found


def nmnist_dev_variant(name: str, *variants: str, base: str = "nmnist_dev",
                       recipe_also: tuple[str, ...] = ()) -> str | None:
    """Changes on the development split (results ``name``, its ``variants``), each paired by seed with the recipe of
    ``configs/nmnist.yaml`` tested at its final epoch: ``epochs50`` of ``nmnist_dev`` (earlier runs), or,
    with ``base``, the ``recipe`` runs of that file (run with the same code as the change), and of ``recipe_also``."""
    text, d, dev = _against(name, base)
    if dev is None or d.get("checkpoint") != "last":
        return text
    if base == "nmnist_dev":
        before = {r["seed"]: r["also_last"]["test_acc"] for r in dev["rows"]
                  if r["variant"] == "epochs50" and "also_last" in r}
        head = ("Paired by seed with `epochs50` of the development table above tested at its final epoch (the "
                "recipe of `configs/nmnist.yaml`: 50 epochs, the last kept; the same split and seeds)")
    else:
        if dev.get("checkpoint") != "last":
            return text
        before = _accuracies("recipe", base, *recipe_also)
        files = " and ".join(f"`benchmarks/results/{n}.md`" for n in (base, *recipe_also))
        when = "" if recipe_also else " on the same day"
        head = (f"Paired by seed with the recipe of `configs/nmnist.yaml` run with the same code{when} (`recipe` of "
                f"{files}, its final epoch; the same split and seeds)")
    lines = []
    for variant in variants:
        paired = _paired_by_seed(before, _accuracies(variant, name))
        if paired is not None:
            lines.append((f"`{variant}`: " if len(variants) > 1 else "") + paired)
    if not lines:
        return text
    if len(lines) == 1:
        return text + f"\n\n{head}: {lines[0]}."
    return text + f"\n\n{head}:\n\n" + "\n".join(f"- {line}." for line in lines)


def nmnist_dev_more_seeds(name: str, variant: str, first: str, base: str = "nmnist_dev_tta",
                          recipe_also: tuple[str, ...] = (), first_variant: str | None = None) -> str | None:
    """More seeds of a development-split change (results ``name``: ``variant``, and ``recipe`` unless ``recipe_also``
    holds its new seeds, at new seeds), pooled with the first seeds (``first_variant``, else ``variant``, in ``first``;
    ``recipe`` in ``base``) and paired by seed."""
    text = ablation(name)
    if text is None:
        return None
    line = _pooled_with_first(name, variant, first, base, recipe_also, first_variant)
    return text if line is None else text + f"\n\n{line}."


def nmnist_dev_more_seeds_of(name: str, firsts: dict[str, str], base: str = "nmnist_dev_tta",
                             recipe_also: tuple[str, ...] = ()) -> str | None:
    """:func:`nmnist_dev_more_seeds` for several variants of one results file, ``firsts``: each variant's first
    seeds' results file."""
    text = ablation(name)
    if text is None:
        return None
    lines = [_pooled_with_first(name, v, first, base, recipe_also) for v, first in firsts.items()]
    lines = [line for line in lines if line is not None]
    return text + "".join(f"\n\n{line}." for line in lines)


def _pooled_with_first(name: str, variant: str, first: str, base: str, recipe_also: tuple[str, ...],
                       first_variant: str | None = None) -> str | None:
    """The line pairing ``variant`` (its seeds in ``first`` and ``name``) by seed with the recipe."""
    before = _accuracies("recipe", base, name, *recipe_also)
    earlier, new = _accuracies(first_variant or variant, first), _accuracies(variant, name)
    if set(earlier) & set(new):
        raise SystemExit(f"{name}.json and {first}.json both hold seeds {sorted(set(earlier) & set(new))}")
    paired = _paired_by_seed(before, {**earlier, **new})
    if paired is None:
        return None
    recipes = " and ".join(f"`benchmarks/results/{n}.md`" for n in (base, *recipe_also))
    seeds = ", ".join(map(str, sorted(set(before) & (set(earlier) | set(new)))))
    return (f"Pooled with the first seeds (`recipe` of {recipes}, `{first_variant or variant}` of "
            f"`benchmarks/results/{first}.md`; seeds {seeds}), `{variant}` against the recipe: {paired}")


def nmnist_rerun(name: str, old: str = "nmnist_final", old_variant: str = "epochs50") -> str | None:
    """A results file that runs the recipe again (its ``recipe`` rows, e.g. with test variants), with each seed's
    test accuracy beside the same seed's in ``old`` (whether a seed's run repeats)."""
    text = ablation(name)
    d, before = _load(f"{name}.json"), _load(f"{old}.json")
    if text is None or not before:
        return text
    then = {r["seed"]: r["test_acc"] for r in before["rows"] if r["variant"] == old_variant}
    now = {r["seed"]: r["test_acc"] for r in d["rows"] if r["variant"] == "recipe"}
    seeds = sorted(set(then) & set(now))
    if not seeds:
        return text
    same = sum(abs(then[k] - now[k]) < 1e-9 for k in seeds)
    pairs = ", ".join(f"seed {k}: {100 * then[k]:.1f} -> {100 * now[k]:.1f} %" for k in seeds)
    return (text + f"\n\nSeed by seed against `{old_variant}` of `benchmarks/results/{old}.md` (the same config values, "
            f"an earlier run): {pairs}; {same} of {len(seeds)} seeds repeated their accuracy exactly.")


def nmnist_3d(dev_name: str = "accuracy_latency_nmnist_dev", panel: str = "accuracy_latency") -> str | None:
    """The accuracy-latency budget's 3D CNNs against the VTN recipe of ``configs/nmnist.yaml``: on the development
    split (``dev_name``: ``accuracy_latency.py --nmnist-root`` the development tree) paired by seed with
    ``epochs50`` of ``nmnist_dev`` at its final epoch, and on ids 801-1000 (the N-MNIST panel of ``panel``)
    paired by seed with ``nmnist_final``."""
    dev, old_dev = _load(f"{dev_name}.json"), _load("nmnist_dev.json")
    held, old_held = _load(f"{panel}.json"), _load("nmnist_final.json")
    if not dev or not old_dev:
        return None
    from accuracy_latency import LABELS

    recipe_dev = {r["seed"]: r["also_last"]["test_acc"] for r in old_dev["rows"]
                  if r["variant"] == "epochs50" and "also_last" in r}
    recipe_held = {r["seed"]: r["test_acc"] for r in (old_held or {}).get("rows", [])}
    command = dev["command"].replace(f"{REPO}/", "")  # the tree's path from the repository's root
    lines = [f"Measured by `{command}` on {_machine(dev['machine'])}, {dev['date']} (development split: "
             "train on ids 1-640, test on 641-800), against the VTN recipe of `configs/nmnist.yaml` on the same "
             "split and seeds (`epochs50` of `benchmarks/results/nmnist_dev.md`, its final epoch); on ids 801-1000 "
             "the same models' runs of the N-MNIST panel above, against `nmnist_final` (the recipe, 5 seeds):", "",
             "| model | split | seeds | test acc % | fit s (mean) | VTN recipe: the same seeds | paired difference |",
             "|---|---|---|---|---|---|---|"]
    for model in dict.fromkeys(r["model"] for r in dev["rows"]):
        for split, payload, recipe in (("development", dev, recipe_dev), ("ids 801-1000", held, recipe_held)):
            rows = [r for r in (payload or {}).get("rows", []) if r["model"] == model and r["dataset"] == "nmnist"]
            if not rows:
                continue
            accs = {r["seed"]: r["test_acc"] for r in rows}
            mean, sd = mean_sd(list(accs.values()))
            seeds = sorted(set(accs) & set(recipe))
            base = f"{100 * statistics.mean(recipe[k] for k in seeds):.1f} %" if seeds else "-"
            lines.append(f"| {LABELS.get(model, model)} | {split} | {len(accs)} | {100 * mean:.1f} ± {100 * sd:.1f} | "
                         f"{statistics.mean(r['fit_seconds'] for r in rows):.0f} | {base} | "
                         f"{_difference(recipe, accs) or '-'} |")
    return "\n".join(lines)


def _mean_sd_pct(values: list[float]) -> str:
    """``mean ± sd`` of fractions, in percent."""
    mean, sd = mean_sd(values)
    return f"{100 * mean:.1f} ± {100 * sd:.1f}"


def dvs128_variant(name: str, label: str, against: str = "dvs128_loro", base_label: str = "config") -> str | None:
    """A variant's LORO run (results ``name``), fold by fold against ``against`` (the same folds and seeds; its runs
    called ``base_label``)."""
    text, d, base = _against(name, against)
    if base is None:
        return text
    from ablation import paired_difference

    new = {(r["seed"], r["fold"]): r for r in d["rows"]}
    old = {(r["seed"], r["fold"]): r for r in base["rows"]}
    keys = sorted(set(new) & set(old))
    if len(keys) < 2:
        return text
    seeds = sorted({k[0] for k in keys})
    what = "the config as it is" if base_label == "config" else f"`{base_label}`"
    lines = ["", f"Fold by fold against {what} (`{against}`, the same folds and seeds):", ""]
    if len(seeds) <= 2:  # every run
        lines += [f"| seed | fold | {base_label}: window acc % | {label}: window acc % | {base_label}: recording | "
                  f"{label}: recording |",
                  "|---|---|---|---|---|---|"]
        for k in keys:
            lines.append(f"| {k[0]} | {k[1]} | {100 * old[k]['test_acc']:.1f} | {100 * new[k]['test_acc']:.1f} | "
                         f"{'right' if old[k]['rec_acc'] > 0.5 else 'wrong'} | "
                         f"{'right' if new[k]['rec_acc'] > 0.5 else 'wrong'} |")
    else:  # a fold's runs summarised over its seeds
        lines += [f"| fold | seeds | {base_label}: window acc % | {label}: window acc % | {base_label}: recording right | "
                  f"{label}: recording right |", "|---|---|---|---|---|---|"]
        for fold in sorted({k[1] for k in keys}):
            ks = [k for k in keys if k[1] == fold]
            right = [sum(runs[k]["rec_acc"] > 0.5 for k in ks) for runs in (old, new)]
            lines.append(f"| {fold} | {len(ks)} | {_mean_sd_pct([old[k]['test_acc'] for k in ks])} | "
                         f"{_mean_sd_pct([new[k]['test_acc'] for k in ks])} | {right[0]} of {len(ks)} | "
                         f"{right[1]} of {len(ks)} |")
    p = paired_difference([old[k]["test_acc"] for k in keys], [new[k]["test_acc"] for k in keys])
    lines += ["", f"Window accuracy, {label} minus {base_label}: {100 * p['mean']:+.1f} points [{100 * p['ci95'][0]:+.1f}, "
              f"{100 * p['ci95'][1]:+.1f}] (95 % t interval over {len(keys)} folds"
              + (f" of {len(seeds)} seeds, each (seed, fold) a pair" if len(seeds) > 1 else ", one seed") + ")."]
    if len(seeds) > 1:
        per_seed = [paired_difference([old[k]["test_acc"] for k in keys if k[0] == sd],
                                      [new[k]["test_acc"] for k in keys if k[0] == sd])["mean"] for sd in seeds]
        lines.append("Per seed (mean over its folds): " + ", ".join(f"seed {sd} {100 * m:+.1f}"
                                                                 for sd, m in zip(seeds, per_seed, strict=True)) + " points.")
    return text + "\n" + "\n".join(lines)


def _joined(*blocks: str | None) -> str | None:
    """The blocks that exist, one after the other (``None`` when none does)."""
    present = [b for b in blocks if b]
    return "\n\n".join(present) if present else None


#: The results files of the 5-seed L_EC study on the development split (all with the earlier config's 25 epochs
#: and checkpoint chosen on validation): the recipe and ``alpha = 0.03`` of seeds 0-2, then of seeds 3-4, then the
#: other knobs over seeds 0-4.
LEC5_FILES = ("nmnist_lec_dev", "nmnist_lec_dev_s34", "nmnist_lec_more_a", "nmnist_lec_more_b", "nmnist_lec_more_c",
              "nmnist_lec_more_d", "nmnist_lec_more_e", "nmnist_lec_more_f", "nmnist_lec_more_g")


def nmnist_lec5() -> str | None:
    """Every L_EC variant run with 5 seeds against ``alpha = 0`` (``recipe``), paired by seed: the recipe and
    ``alpha = 0.03`` from ``nmnist_lec_dev`` (seeds 0-2) and ``nmnist_lec_dev_s34`` (seeds 3-4, the earlier
    config's settings as overrides), the other knobs from ``nmnist_lec_more_*`` (the same overrides)."""
    loaded = {name: _load(f"{name}.json") for name in LEC5_FILES}
    files = {name: d for name, d in loaded.items() if d}
    if "nmnist_lec_dev" not in files or "nmnist_lec_dev_s34" not in files:
        return None
    from ablation import mean_sd, paired_difference, verdict

    rows = [r for d in files.values() for r in d["rows"]]
    acc: dict[str, dict[int, float]] = {}
    ratios: dict[str, list[float]] = {}
    for r in rows:
        acc.setdefault(r["variant"], {})[r["seed"]] = r["test_acc"]
        if r.get("grad_norms"):
            ratios.setdefault(r["variant"], []).append(r["grad_norms"]["ratio_ec_to_c"])
    base = acc.get("recipe", {})
    variants = [v for v in acc if v != "recipe" and len(set(acc[v]) & set(base)) >= 5]
    if not variants:
        return None
    seeds = sorted(base)
    commands = "; ".join(f"`{d['command']}`" for d in files.values())
    lines = [f"Paired by seed on the development split (train ids 1-640, test 641-800), seeds {seeds[0]}-{seeds[-1]}, "
             f"each run tested at the epoch chosen on validation, as the earlier config did; measured by {commands} "
             f"(the overrides restore the earlier config's 25 epochs and checkpoint chosen on validation). "
             f"The twin view's settings, weights and loss forms of each variant: `studies/nmnist_ablation.py`.", "",
             "| variant | seeds | test acc % | minus `recipe` (95 % interval) | per seed | \\|d(alpha L_EC)/dF\\| / \\|dL_C/dF\\| |",
             "|---|---|---|---|---|---|"]
    m, sd = mean_sd([100 * base[k] for k in seeds])
    lines.append(f"| recipe (alpha 0) | {len(seeds)} | {m:.1f} ± {sd:.1f} | | | |")
    verdicts, better = [], []
    for v in variants:
        common = sorted(set(acc[v]) & set(base))
        p = paired_difference([base[k] for k in common], [acc[v][k] for k in common])
        m, sd = mean_sd([100 * acc[v][k] for k in common])
        ratio = f"{statistics.median(ratios[v]):.2g}" if ratios.get(v) else ""
        lines.append(f"| {v} | {len(common)} | {m:.1f} ± {sd:.1f} | {100 * p['mean']:+.1f} [{100 * p['ci95'][0]:+.1f}, "
                     f"{100 * p['ci95'][1]:+.1f}] | " + ", ".join(f"{100 * (acc[v][k] - base[k]):+.1f}" for k in common)
                     + f" | {ratio} |")
        verdicts.append(f"- `{v}` against `recipe`: {verdict(p)} (test acc, {len(common)} paired seeds).")
        if p["ci95"][0] > 0:
            better.append(v)
    lines += ["", *verdicts, "",
              ("Variants better than `alpha = 0` by more than their interval: " + ", ".join(f"`{v}`" for v in better) + "."
               if better else "No variant beats `alpha = 0` by more than its interval.")]
    return "\n".join(lines)


def vit_memorise() -> str | None:
    d = _load("vit_memorise.json")
    if not d:
        return None
    lines = [f"Measured by `python studies/vit_memorise.py` on {_machine(d['machine'])}, {d['date']}: one batch of "
             f"{d['clips']} synthetic training clips, {d['steps']} AdamW steps from random weights (seed {d['seed']}); "
             f"the best constant prediction's loss is {d['prior_loss']:.3f}.", "",
             "| encoder | learning rate | final loss | lowest loss | under 0.9 x the constant prediction's | "
             "frame-dependent share of the embeddings at init |", "|---|---|---|---|---|---|"]
    for r in d["rows"]:
        name = r["variant"].split(" lr ")[0]
        share = f"{100 * r['input_share_at_init']:.2f} %" if "input_share_at_init" in r else ""
        lines.append(f"| {name} | {r['lr']:g} | {r['final_loss']:.3f} | {r['min_loss']:.3f} | "
                     f"{'yes' if r['below_prior'] else 'no'} | {share} |")
    return "\n".join(lines)


def nmnist_curve() -> str | None:
    """The learning curve's tables and its held-out error by number of training ids (800: the recipe's runs)."""
    text, d = ablation("nmnist_curve"), _load("nmnist_curve.json")
    if text is None or d is None:
        return None
    size = {v: int(v.removeprefix("train")) if v.startswith("train") else 800 for v in d["summary"]["variants"]}
    errors = ", ".join(f"{size[v]} ids {100 - 100 * e['test_acc'][0]:.1f} %"
                       for v, e in sorted(d["summary"]["variants"].items(), key=lambda kv: size[kv[0]]))
    return text + f"\n\nHeld-out error (100 % minus the mean test accuracy) by training ids: {errors}."


def markdown_file(name: str) -> str | None:
    """A results file's Markdown as it is (a script that writes its own table)."""
    md = _path(f"{name}.md")
    return md.read_text().strip().replace(SHARED_DVS128, "DVS128_ROOT") if md.is_file() else None


def accuracy_latency() -> str | None:
    md = _path("accuracy_latency.md")
    if not md.is_file():
        return None
    png = _path("accuracy_latency_measured-cpu.png")
    return md.read_text().split("\n", 2)[-1].strip() + (
        "\n\n" + _image(png.name, "accuracy vs latency, measured") if png.is_file() else "")


#: The accuracy rows of the overview: (label, protocol, results file, variant, goal as a fraction or None, fit
#: budget in seconds or None). ``results file`` is an ablation results file; ``demo`` and ``nmnist_baseline`` have
#: their own rows.
GLANCE_ROWS = (
    ("`configs/folder.yaml` (VTN, event CNN-S)", "DVS128, 8 recordings, leave-one-recording-out (windows)",
     "dvs128_loro", "config", 0.90, 900),
    ("`configs/folder_r3d.yaml` (R3D-18 at 32x32)", "DVS128, 8 recordings, leave-one-recording-out (windows)",
     "dvs128_loro_r3d", "r3d_32", 0.90, 900),
    ("`configs/folder.yaml` started from `configs/pretrain_synthetic.yaml` (`--model.init_from`)",
     "DVS128, 8 recordings, leave-one-recording-out (windows)", "dvs128_loro_init", "synthetic_init", 0.90, 900),
    ("`configs/folder_r3d.yaml` + 16 walking recordings simulated from a video (`extra_train_root`)",
     "DVS128, 8 recordings, leave-one-recording-out (windows)", "dvs128_loro_r3d_sim", "r3d_32_sim", 0.90, 900),
    ("`configs/folder_r3d.yaml` + 16 walking recordings simulated at the recordings' median rate + "
     "`frames.max_events: 300`", "DVS128, 8 recordings, leave-one-recording-out (windows)", "dvs128_loro_r3d_cap",
     "r3d_32_simrate_cap300", 0.90, 900),
    ("`configs/nmnist.yaml` until 11d8ead (VTN, event CNN-S, 50 epochs, a validation tenth)",
     "N-MNIST ids 801-1000 (trained on 1-800)", "nmnist_final", "epochs50", 0.97, 900),
    ("`configs/nmnist.yaml` (VTN, event CNN-S, 100 epochs on every Train recording), two fits sharing the CPU",
     "N-MNIST ids 801-1000 (trained on 1-800)", "nmnist_held_long_all", "long_all", 0.97, 900),
    ("R3D-18 at the same recipe, two fits sharing the CPU", "N-MNIST ids 801-1000 (trained on 1-800)",
     "nmnist_held_r3d", "r3d", 0.97, 900),
    ("`configs/nmnist.yaml` + `configs/nmnist_r3d.yaml` (R3D-18, fused AdamW), fitted alone",
     "N-MNIST ids 801-1000 (trained on 1-800)",
     "nmnist_held_r3d_fused+nmnist_held_r3d_fused_s34", "nmnist_r3d", 0.97, 900),
)

#: The L_EC rows: (data set, results file, variant, baseline file, baseline variant): Eq. 2 against alpha = 0.
GLANCE_LEC = (
    ("synthetic gestures (`configs/synthetic.yaml`)", "synthetic_lec", "paper", "synthetic_lec", "no_lec"),
    ("N-MNIST (the 25-epoch recipe, ids 801-1000)", "nmnist_ablation", "lec_paper", "nmnist_ablation", "recipe"),
    ("DVS128 leave-one-recording-out (`configs/folder.yaml`)", "dvs128_lec", "paper", "dvs128_loro", "config"),
)


def _runs(d: dict, variant: str) -> dict[tuple, float]:
    """``(seed, fold) -> test accuracy`` of a variant's runs."""
    return {(r["seed"], r.get("fold")): r["test_acc"] for r in d["rows"] if r["variant"] == variant}


def at_a_glance(only: list[str] | None = None) -> str | None:
    """One table of where the recipes stand against the goals set for them, and one of what Eq. 2 does, each
    figure from its results file (the blocks below give the details). ``only``: the rows of those results names
    of :data:`GLANCE_ROWS` (the demo's and the baseline's rows stay)."""
    lines = ["| model | tested on | runs | accuracy % (mean ± sd over seeds) | goal | fit s per model (mean, slowest) | "
             "goal met | results |", "|---|---|---|---|---|---|---|---|"]
    demo_d = _load("demo.json")
    if demo_d:
        lines.append(f"| `configs/synthetic.yaml` (VTN, ResNet-10-T, L_EC) | synthetic gestures, "
                     f"{demo_d['test_recordings']} unseen recordings | 1 (`make demo`) | {100 * demo_d['test_acc']:.1f} "
                     f"| - | {demo_d['fit_seconds']:.0f} | - | `demo.json` |")
    for label, protocol, name, variant, goal, budget in GLANCE_ROWS:
        if only is not None and name not in only:
            continue
        if "+" in name:  # seeds of one configuration in several results files: those present, pooled
            parts = {n: [r for r in (_load(f"{n}.json") or {}).get("rows", []) if r["variant"] == variant]
                     for n in name.split("+")}
            parts = {n: rows for n, rows in parts.items() if rows}
            rows = [r for part in parts.values() for r in part]
            if not rows:
                continue
            if len({r["seed"] for r in rows}) < len(rows):
                raise SystemExit(f"{' and '.join(parts)} repeat seeds of {variant}: pooled files must hold other seeds")
            from ablation import summarize as summarize_rows

            d = {"rows": rows}
            v = summarize_rows(rows, [variant], variant, None)["variants"][variant]
            name = ".json`, `".join(parts)
        else:
            d = _load(f"{name}.json")
            v = (d or {}).get("summary", {}).get("variants", {}).get(variant)
        if not v:
            continue
        folds = f" x {d['folds']} folds" if d.get("folds") else ""
        (m, sd), fit = v["test_acc"], v["fit_seconds"]
        slowest = max(r["fit_seconds"] for r in d["rows"] if r["variant"] == variant)
        met = "yes" if m >= goal and slowest <= budget else "no"  # every fit within the budget, not their mean
        rec = f"; recordings {100 * v['rec_acc'][0]:.1f} ± {100 * v['rec_acc'][1]:.1f}" if "rec_acc" in v and d.get("folds") else ""
        lines.append(f"| {label} | {protocol} | {len(v['seeds'])} seeds{folds} | {100 * m:.1f} ± {100 * sd:.1f}{rec} | "
                     f">= {100 * goal:.0f} %, fit <= {budget // 60} min | {fit:.0f} (slowest {slowest:.0f}) | {met} | "
                     f"`{name}.json` |")
    base = _load("nmnist_baseline.json")
    if base and "ids_1_800" in base["summary"]:
        b = base["summary"]["ids_1_800"]
        lines.append(f"| summed-frame CNN (`studies/nmnist_baseline.py`) | N-MNIST ids 801-1000 (trained on 1-800) | "
                     f"{len(base['seeds'])} seeds | {b['test_acc'][0]:.1f} ± {b['test_acc'][1]:.1f} | the baseline the "
                     f"VTN must beat | {b['fit_seconds']:.0f} | - | `nmnist_baseline.json` |")
    if len(lines) == 2:
        return None
    from ablation import paired_difference

    lec = ["| data set | runs (pairs) | Eq. 2, alpha = 1 % | alpha = 0 % | difference, points (95 % interval) | "
           "tested checkpoint | results |", "|---|---|---|---|---|---|---|"]
    for label, name, variant, base_name, base_variant in GLANCE_LEC:
        d, b = _load(f"{name}.json"), _load(f"{base_name}.json")
        if not d or not b:
            continue
        new, old = _runs(d, variant), _runs(b, base_variant)
        keys = sorted(set(new) & set(old), key=str)
        if len(keys) < 2:
            continue
        p = paired_difference([old[k] for k in keys], [new[k] for k in keys])
        seeds = len({k[0] for k in keys})
        pairs = f"{seeds} seeds" + (f" x {len(keys) // seeds} folds" if keys[0][1] is not None else "")
        files = f"`{name}.json`" + (f", `{base_name}.json`" if base_name != name else "")
        lec.append(f"| {label} | {pairs} | {100 * statistics.mean(new[k] for k in keys):.1f} | "
                   f"{100 * statistics.mean(old[k] for k in keys):.1f} | {100 * p['mean']:+.1f} "
                   f"[{100 * p['ci95'][0]:+.1f}, {100 * p['ci95'][1]:+.1f}] | {d['checkpoint']} | {files} |")
    text = "\n".join(lines)
    if len(lec) > 2:
        text += ("\n\nThe event-contrastive term as the paper writes it (Eq. 2, `alpha = 1`) against cross-entropy alone, "
                 "paired by seed (and fold):\n\n" + "\n".join(lec))
    return text


def protocols() -> str | None:
    """The paper's protocols (``benchmarks/reproduce.py``), each with the figure the paper reports and what of it
    is measured here (``reproduce-<protocol>.json``, written by ``make reproduce-<protocol>``)."""
    from reproduce import PROTOCOLS

    lines = ["| protocol | config | top-1 % reported by the paper | measured here | results |", "|---|---|---|---|---|"]
    for protocol, rows in PROTOCOLS.items():
        d = _load(f"reproduce-{protocol}.json") or {}
        measured = {r["protocol"]: r for r in d.get("rows", [])}
        for name, config, reported in rows:
            r = measured.get(name)
            got = (f"{r['measured_top1']:.2f} (balanced {r['measured_macro']:.2f})" if r
                   else f"failed: {d['failed'][name].splitlines()[0][:80]}" if name in d.get("failed", {})
                   else "not measured (the data set is not on this machine)")
            where = f"`reproduce-{protocol}.json`" if r else f"`make reproduce-{protocol} ROOT=PATH`"
            lines.append(f"| {name} | `{config}` | {reported:.2f} (reported) | {got} | {where} |")
    return "\n".join(lines)


def tool_times() -> str | None:
    """How long each tool's quick and full modes took (``benchmarks/time_tools.py``), one tool at a time."""
    d = _load("tool_times.json")
    if not d:
        return None

    def cell(r: dict | None) -> str:
        if r is None:
            return "not timed"
        if r["exit_status"] is None:
            return f"over {r['seconds']:.0f} (stopped)"
        cpu = f" ({r['cpu_seconds']:.0f} CPU s)" if "cpu_seconds" in r else ""
        return f"{r['seconds']:.0f}{cpu}" + ("" if r["exit_status"] == 0 else f" (exit status {r['exit_status']})")

    lines = [f"Measured by `python benchmarks/time_tools.py` on {_machine(d['machine'])}; the load average at each "
             "run's start says how much else shared the CPU (wall time under load is longer than on an idle machine):",
             "",
             "| tool | quick s | load at the start | full s | load at the start |", "|---|---|---|---|---|"]
    for tool, modes in d["times"].items():
        q, f = modes.get("quick"), modes.get("full")
        lines.append(f"| `{tool}` | {cell(q)} | {q['load_average_before'][0]:.1f} | " if q else f"| `{tool}` | - | - | ")
        lines[-1] += f"{cell(f)} | {f['load_average_before'][0]:.1f} |" if f else "- | - |"
    return "\n".join(lines)


MANIFEST = REPO / "studies" / "manifest.yaml"
PAGES = REPO / "docs" / "results"
HEADER = ("<!-- Generated by `python benchmarks/summarize.py` from studies/manifest.yaml and benchmarks/results/: "
          "do not edit by hand. -->")
#: The README's blocks that summarize fills (the rest of the results live in the results pages).
README_MARKERS = ("GLANCE", "DEMO")


def read_manifest(path: Path = MANIFEST) -> dict:
    """``studies/manifest.yaml``: the results pages and one entry per study (see the file's head)."""
    import yaml

    manifest = yaml.safe_load(path.read_text())
    for entry in manifest["studies"]:
        missing = {"name", "title", "page", "question", "command", "data", "results", "render", "answer"} - set(entry)
        if missing:
            raise SystemExit(f"{path}: study {entry.get('name')!r} lacks {', '.join(sorted(missing))}")
        if entry["page"] not in manifest["pages"]:
            raise SystemExit(f"{path}: study {entry['name']!r}: no page {entry['page']!r} in pages")
    return manifest


def render(spec: dict | list) -> str | None:
    """The block a manifest entry's ``render`` names: ``{function, args, kwargs}`` of this module, or a list of
    them joined."""
    if isinstance(spec, list):
        return _joined(*(render(s) for s in spec))
    return globals()[spec["function"]](*spec.get("args", []), **spec.get("kwargs", {}))


def commits(files: list[str]) -> str:
    """Which commit made the JSON results files ``files``: what each file records (``provenance``)."""
    seen: dict[str, str] = {}
    for name in files:
        if not name.endswith(".json"):
            continue
        p = (_load(name) or {}).get("provenance") or {}
        if p.get("commit"):
            seen.setdefault(p["commit"][:7], "written by the run" + (", uncommitted changes" if p.get("dirty") else ""))
        elif p.get("committed_in"):
            seen.setdefault(p["committed_in"][:7], "the commit that added the file; recorded after the fact")
    return "; ".join(f"`{c}` ({how})" for c, how in seen.items()) or "not recorded"


def _demote(block: str) -> str:
    """A block's own headings below the page's study headings."""
    return re.sub(r"^#{1,3} ", "#### ", block, flags=re.M)


def page(key: str, info: dict, studies: list[dict]) -> str:
    """One results page: its title, then per study the question, the command, the table and the answer."""
    parts = [HEADER, f"# {info['title']}", "",
             "*Written by `python benchmarks/summarize.py` from the results files; do not edit this page by hand.*"]
    if info.get("intro"):
        parts += ["", info["intro"].strip()]
    for s in studies:
        block = render(s["render"])
        commands = s["command"] if isinstance(s["command"], list) else [s["command"]]
        parts += ["", f"## {s['title'].strip()}", "", f"**Question.** {s['question'].strip()}", "",
                  f"**Command** (data: {s['data'].strip()}):", "", "```bash", *commands, "```", "",
                  ("**Results** (in `benchmarks/results/`): " + ", ".join(f"`{f}`" for f in s["results"])
                   + f"; commit {commits(s['results'])}." if s["results"] else "**Results:** none yet."),
                  "", _demote(block) if block else "*No results file yet: run the command.*", "",
                  f"**Answer.** {s['answer'].strip()}"]
    return "\n".join(parts).rstrip() + "\n"


def fill_readme(text: str, name: str, block: str) -> str:
    """``text`` with the block between ``<!-- NAME-RESULT -->`` and ``<!-- /NAME-RESULT -->`` replaced (unchanged
    without both markers)."""
    start, end = f"<!-- {name}-RESULT -->", f"<!-- /{name}-RESULT -->"
    if start not in text or end not in text:
        return text
    pattern = re.compile(rf"{re.escape(start)}.*?{re.escape(end)}", re.S)
    return pattern.sub(lambda _m: f"{start}\n{block}\n{end}", text, count=1)


def main(argv: list[str] | None = None) -> None:
    import argparse

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.epilog = time_note("summarize")
    parser.add_argument("--pages-only", action="store_true", help="write docs/results/ and leave README.md as it is")
    parser.add_argument("--quick", action="store_true", help="the same as --pages-only (the whole run takes seconds)")
    args = parser.parse_args(argv)
    args.pages_only = args.pages_only or args.quick
    manifest = read_manifest()
    PAGES.mkdir(parents=True, exist_ok=True)
    IMAGES.clear()
    for key, info in manifest["pages"].items():
        studies = [s for s in manifest["studies"] if s["page"] == key]
        out = PAGES / f"{key}.md"
        out.write_text(page(key, info, studies))
        print(f"wrote {out.relative_to(REPO)} ({len(studies)} studies)")
    for name in sorted(IMAGES):
        if (RESULTS / name).is_file():
            shutil.copyfile(RESULTS / name, PAGES / name)
    readme = REPO / "README.md"
    if readme.is_file() and not args.pages_only:
        text = old = readme.read_text()
        for s in manifest["studies"]:
            marker = s.get("readme")
            if marker and marker["marker"] in README_MARKERS:
                block = render({**s["render"], "kwargs": {**s["render"].get("kwargs", {}), **marker.get("kwargs", {})}})
                if block:
                    text = fill_readme(text, marker["marker"], block)
        if text != old:
            readme.write_text(text)
            print(f"updated {readme.relative_to(REPO)}")


if __name__ == "__main__":
    main()
