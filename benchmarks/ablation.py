"""Variants of a config over seeds (and folds), with paired differences: the accuracy tables of the README.

Each variant is a name and CLI overrides; every (variant, seed[, fold]) is one ``eventtransact fit`` then
``eventtransact test`` in child processes. With ``--folds K`` the data module's k-fold by recording is
run (``data.folds``/``data.fold``, the folder data module) and a seed's figure is the mean over its folds
(every recording tested once). Variants are compared with the first (``--baseline``) paired by seed: the
mean difference with a 95 % t interval.

    python benchmarks/ablation.py --config configs/nmnist.yaml --seeds 0 1 2 3 4 \\
        --variant recipe= --variant no_lec=--model.alpha=0 --name nmnist_lec -- --data.init_args.root=DIR
    python benchmarks/ablation.py --config configs/folder.yaml --folds 8 --name dvs128_loro \\
        -- --data.init_args.root=../shared/data/dvs128_human_actions

Writes ``benchmarks/results/<name>.json`` and ``.md``; ``--resume`` keeps finished runs of the same
command; ``--merge A B --name C`` joins the results files of one study run in parts (e.g. seeds added later). Overrides of a variant are separated by spaces (``NAME="--a=1 --b=2"``).
``--test-variant NAME=OVERRIDES`` tests every run's checkpoint again under a test protocol (e.g. test-time
augmentation, ``--model.test_shifts=...``), paired by run with the protocol as it is.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import shlex
import statistics
import threading
import time
from pathlib import Path

from _support import (
    evaluate_checkpoint,
    fit_then_test,
    machine_info,
    mean_sd,
    quick_synthetic,
    time_note,
    write_json,
)
from eventtransact.training.checkpoint import read_checkpoint

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results"

#: two-sided 95 % quantiles of Student's t for 1..30 degrees of freedom
_T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]

#: the figures a run reports (from the test's test_report.json), in table order
METRICS = {"test_acc": "test acc", "test_macro_acc": "balanced", "rec_acc": "recording acc",
           "rec_macro_acc": "recording balanced"}


def paired_difference(a: list[float], b: list[float]) -> dict:
    """Mean of ``b - a`` (paired), its standard deviation and a 95 % t interval (``nan`` for one pair)."""
    d = [y - x for x, y in zip(a, b, strict=True)]
    m, sd = mean_sd(d)
    if len(d) < 2:
        return {"mean": m, "sd": sd, "ci95": [math.nan, math.nan], "n": len(d)}
    half = _T95[min(len(d) - 1, len(_T95)) - 1] * sd / math.sqrt(len(d))
    return {"mean": m, "sd": sd, "ci95": [m - half, m + half], "n": len(d)}


def grad_norms(run_dir: str | Path) -> dict | None:
    """Medians over training of the logged gradient norms of ``L_C`` and ``alpha * L_EC`` at the spatial
    encoder (``grad_norm_every``), from the run's ``metrics.csv``; ``None`` when they were not logged."""
    import csv

    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        return None
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("train/grad_norm_c") and r.get("train/grad_norm_ec")]
    if not rows:
        return None
    c = [float(r["train/grad_norm_c"]) for r in rows]
    ec = [float(r["train/grad_norm_ec"]) for r in rows]
    return {"c": statistics.median(c), "ec": statistics.median(ec),
            "ratio_ec_to_c": statistics.median(e / max(x, 1e-12) for x, e in zip(c, ec, strict=True)), "steps": len(c)}


def parse_variant(text: str) -> tuple[str, list[str]]:
    """``NAME=--a=1 --b=2`` -> (``NAME``, [``--a=1``, ``--b=2``]); ``NAME=`` is the config as it is."""
    name, sep, rest = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--variant takes NAME=OVERRIDES, got {text!r}")
    return name, shlex.split(rest)


def per_seed(rows: list[dict], variant: str, key: str) -> dict[int, float]:
    """A variant's figure per seed: the mean over that seed's folds (or its one run)."""
    out: dict[int, list[float]] = {}
    for r in rows:
        if r["variant"] == variant and r.get(key) is not None:
            out.setdefault(r["seed"], []).append(r[key])
    return {s: statistics.mean(v) for s, v in sorted(out.items())}


def summarize(rows: list[dict], variants: list[str], baseline: str, folds: int | None) -> dict:
    """Mean ± sd over seeds of every figure, and each variant's paired difference against ``baseline``."""
    windows = any(r.get("windows") for r in rows)
    keys = list(METRICS) if windows else ["test_acc", "test_macro_acc"]
    table = {}
    for v in variants:
        rs = [r for r in rows if r["variant"] == v]
        if not rs:
            continue
        entry = {"runs": len(rs), "seeds": sorted({r["seed"] for r in rs}),
                 "fit_seconds": statistics.mean(r["fit_seconds"] for r in rs)}
        for k in keys:
            entry[k] = mean_sd(list(per_seed(rows, v, k).values()))
        if folds:  # spread over folds, pooled over seeds
            entry["fold_sd"] = {k: mean_sd([r[k] for r in rs])[1] for k in keys}
        base, mine = per_seed(rows, baseline, keys[0]), per_seed(rows, v, keys[0])
        common = sorted(set(base) & set(mine))
        if v != baseline and common:
            entry["paired"] = {k: paired_difference([per_seed(rows, baseline, k)[s] for s in common],
                                                    [per_seed(rows, v, k)[s] for s in common]) for k in keys}
        table[v] = entry
    return {"metrics": keys, "variants": table, "baseline": baseline}


def checkpoint_table(payload: dict, other: str) -> list[str]:
    """Markdown lines: each variant's test accuracy with the ``other`` checkpoint of the same runs, and the
    paired difference (other minus tested) - what choosing the checkpoint on validation buys."""
    rows = [r for r in payload["rows"] if f"also_{other}" in r]
    if not rows:
        return []
    tested = payload.get("checkpoint", "best")
    lines = ["", f"The same runs tested with their `{other}` checkpoint (paired by run: `{other}` minus `{tested}`):", "",
             f"| variant | runs | {tested} test acc % | {other} test acc % | {other} - {tested} (95 % interval) |",
             "|---|---|---|---|---|"]
    for v in payload["variants"]:
        rs = [r for r in rows if r["variant"] == v]
        if not rs:
            continue
        lines.append(_paired_row(v, [r["test_acc"] for r in rs], [r[f"also_{other}"]["test_acc"] for r in rs]))
    return lines


def _paired_row(variant: str, a: list[float], b: list[float]) -> str:
    """A table row: the runs, ``a`` and ``b`` (mean ± sd, %), and ``b - a`` paired by run with its 95 % interval."""
    p = paired_difference(a, b)
    (ma, sa), (mb, sb) = mean_sd(a), mean_sd(b)
    return (f"| {variant} | {len(a)} | {100 * ma:.1f} ± {100 * sa:.1f} | {100 * mb:.1f} ± {100 * sb:.1f} | "
            f"{100 * p['mean']:+.1f} [{100 * p['ci95'][0]:+.1f}, {100 * p['ci95'][1]:+.1f}] |")


def verdict(p: dict) -> str:
    """Words for a paired difference: which side its 95 % interval lies on."""
    lo, hi = p["ci95"]
    if math.isnan(lo):
        return f"{100 * p['mean']:+.1f} points, one seed: no interval"
    if lo > 0:
        return f"better by {100 * p['mean']:.1f} points, the 95 % interval [{100 * lo:+.1f}, {100 * hi:+.1f}] above 0"
    if hi < 0:
        return f"worse by {-100 * p['mean']:.1f} points, the 95 % interval [{100 * lo:+.1f}, {100 * hi:+.1f}] below 0"
    return (f"{100 * p['mean']:+.1f} points, the 95 % interval [{100 * lo:+.1f}, {100 * hi:+.1f}] contains 0: "
            "no difference shown")


def markdown(payload: dict) -> str:
    """The tables: one row per variant (mean ± sd over seeds, in %), then the paired differences."""
    s, keys = payload["summary"], payload["summary"]["metrics"]
    unit = "mean over folds, then " if payload.get("folds") else ""
    if payload.get("only_folds"):
        unit = (f"mean over folds {', '.join(map(str, payload['only_folds']))} of {payload['folds']} only "
                "(not every recording is tested), then ")
    lines = [f"| variant | seeds | {' | '.join(METRICS[k] + ' %' for k in keys)} | fit s (mean) |",
             "|---|---|" + "---|" * len(keys) + "---|"]
    for v, e in s["variants"].items():
        cells = " | ".join(f"{100 * e[k][0]:.1f} ± {100 * e[k][1]:.1f}" for k in keys)
        lines.append(f"| {v} | {len(e['seeds'])} | {cells} | {e['fit_seconds']:.0f} |")
    lines += ["", f"Figures: {unit}mean ± sd over seeds.", ""]
    diffs = [(v, e["paired"]) for v, e in s["variants"].items() if "paired" in e]
    if diffs:
        lines += [f"Paired by seed against `{s['baseline']}` (difference in points, 95 % t interval):", "",
                  f"| variant | {' | '.join(METRICS[k] for k in keys)} |", "|---|" + "---|" * len(keys)]
        for v, p in diffs:
            lines.append(f"| {v} | " + " | ".join(
                f"{100 * p[k]['mean']:+.1f} [{100 * p[k]['ci95'][0]:+.1f}, {100 * p[k]['ci95'][1]:+.1f}]" for k in keys)
                + " |")
        lines.append("")
        for v, p in diffs:
            lines.append(f"- `{v}` against `{s['baseline']}`: {verdict(p[keys[0]])} ({METRICS[keys[0]]}, "
                         f"{p[keys[0]]['n']} paired seeds).")
    norms = [(r["variant"], r["grad_norms"]) for r in payload["rows"] if r.get("grad_norms")]
    if norms:
        lines += ["", "Gradient norms at the spatial encoder (median over the logged training steps, then over runs):", "",
                  "| variant | runs | \\|dL_C/dF\\| | \\|d(alpha L_EC)/dF\\| | ratio |", "|---|---|---|---|---|"]
        for v in dict(norms):
            g = [n for name, n in norms if name == v]
            lines.append(f"| {v} | {len(g)} | {statistics.median(n['c'] for n in g):.3g} | "
                         f"{statistics.median(n['ec'] for n in g):.3g} | "
                         f"{statistics.median(n['ratio_ec_to_c'] for n in g):.3g} |")
    other = "last" if payload.get("checkpoint", "best") == "best" else "best"
    lines += checkpoint_table(payload, other)
    lines += test_variant_tables(payload)
    lines += ["", "Per run:", "", f"| variant | seed | fold | tested epoch | test acc % | recording acc % | "
              f"{other} epoch | {other} test acc % | fit s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in payload["rows"]:
        o = r.get(f"also_{other}")
        o_epoch, o_acc = ("", "") if o is None else (str(o["tested_epoch"] + 1), f"{100 * o['test_acc']:.1f}")
        fold = "" if r.get("fold") is None else r["fold"]
        lines.append(f"| {r['variant']} | {r['seed']} | {fold} | {r['tested_epoch'] + 1} | "
                     f"{100 * r['test_acc']:.1f} | {100 * r['rec_acc']:.1f} | {o_epoch} | {o_acc} | "
                     f"{r['fit_seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def run_tag(variant: str, seed: int, fold: int | None) -> str:
    return f"{variant}_s{seed}" + (f"_f{fold}" if fold is not None else "")


def run_args(config: Path, workdir: Path, tag: str, seed: int, extra: list[str], overrides: list[str],
             folds: int | None, fold: int | None) -> list[str]:
    """The ``fit``/``test`` arguments of one run (its logger folder ``workdir/tag``)."""
    args = ["--config", str(config), f"--trainer.logger.init_args.save_dir={workdir}",
            f"--trainer.logger.init_args.name={tag}", "--trainer.enable_progress_bar=false",
            f"--seed_everything={seed}", f"--data.init_args.seed={seed}", *extra, *overrides]
    if fold is not None:
        args += [f"--data.init_args.folds={folds}", f"--data.init_args.fold={fold}"]
    return args


def test_with(args: list[str], overrides: list[str], run_dir: Path, ckpt: str) -> dict:
    """The run's ``ckpt`` checkpoint tested again with the test ``overrides`` (a test variant)."""
    return {**evaluate_checkpoint([*args, *overrides], run_dir / "checkpoints" / f"{ckpt}.ckpt", cwd=REPO),
            "overrides": overrides}


def test_variant_tables(payload: dict) -> list[str]:
    """Markdown lines: per test variant, each variant's runs as tested and tested with it, paired by run."""
    tested = payload.get("checkpoint", "best")
    lines: list[str] = []
    for tv, overrides in (payload.get("test_variants") or {}).items():
        rows = [r for r in payload["rows"] if tv in r.get("test_variants", {})]
        if not rows:
            continue
        lines += ["", f"The same runs' `{tested}` checkpoints tested again with `{tv}` (`{' '.join(overrides)}`; paired "
                  f"by run: `{tv}` minus as tested):", "",
                  f"| variant | runs | as tested % | {tv} % | {tv} - as tested (95 % interval) |", "|---|---|---|---|---|"]
        for v in payload["variants"]:
            rs = [r for r in rows if r["variant"] == v]
            if not rs:
                continue
            lines.append(_paired_row(v, [r["test_acc"] for r in rs], [r["test_variants"][tv]["test_acc"] for r in rs]))
    return lines


def retest(results: Path, name: str, test_variants: dict[str, list[str]] | None = None) -> Path:
    """Test the other checkpoint (``last`` when ``best`` was tested, and the reverse) of every run of
    ``<name>.json`` that lacks it, store it under ``also_<ckpt>``, test the tested checkpoint with every test
    variant (the file's and ``test_variants``, added to it) the run lacks, and rewrite the tables."""
    path = results / f"{name}.json"
    payload = json.loads(path.read_text())
    for tv, overrides in (test_variants or {}).items():
        known = payload.setdefault("test_variants", {}).setdefault(tv, overrides)
        if known != overrides:
            raise SystemExit(f"--test-variant {tv!r}: {path} has it with other overrides ({known})")
    other = "last" if payload["checkpoint"] == "best" else "best"
    config = Path(payload["config"])
    config = config if config.is_absolute() else REPO / config
    for r in payload["rows"]:
        run = Path(r["run_dir"])
        args = run_args(config, run.parents[1], run.parent.name, r["seed"], payload["overrides"],
                        payload["variants"][r["variant"]], payload.get("folds"), r.get("fold"))
        for tv, overrides in (payload.get("test_variants") or {}).items():
            if tv not in r.get("test_variants", {}):
                r.setdefault("test_variants", {})[tv] = test_with(args, overrides, run, payload["checkpoint"])
                print(f"{run.parent.name}: {tv} {100 * r['test_variants'][tv]['test_acc']:.1f} % "
                      f"(as tested: {100 * r['test_acc']:.1f} %)", flush=True)
                write_json(path, payload)
        if f"also_{other}" in r:
            continue
        ckpt = run / "checkpoints" / f"{other}.ckpt"
        r[f"also_{other}"] = {**evaluate_checkpoint(args, ckpt, cwd=REPO),
                              "tested_epoch": int(read_checkpoint(ckpt)["epoch"])}
        print(f"{run.parent.name}: {other} checkpoint {100 * r[f'also_{other}']['test_acc']:.1f} % "
              f"({payload['checkpoint']}: {100 * r['test_acc']:.1f} %)", flush=True)
        write_json(path, payload)
    return render(results, name)


def _run_at_once(one, record, keys: list[tuple], jobs: int, threads: int | None) -> None:
    """``record(key, one(key))`` for every key, ``jobs`` at a time (``threads``: ``OMP_NUM_THREADS`` for the runs'
    child processes while they run). A failure cancels the queued keys, records those under way, then is raised."""
    if threads is not None:
        os.environ["OMP_NUM_THREADS"] = str(threads)
    try:
        failure: BaseException | None = None
        with concurrent.futures.ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(one, key): key for key in keys}
            try:
                for future in concurrent.futures.as_completed(futures):
                    if future.cancelled():
                        continue
                    error = future.exception()
                    if error is None:
                        record(futures[future], future.result())  # also a run that ends after a failure
                    elif failure is None:
                        failure = error
                        for f in futures:  # the queued runs never start; those under way end and are kept
                            f.cancel()
            except BaseException:  # interrupted: the same, then stop
                for f in futures:
                    f.cancel()
                raise
        if failure is not None:
            raise failure
    finally:
        if threads is not None:
            del os.environ["OMP_NUM_THREADS"]


def run_all(config: Path, variants: dict[str, list[str]], seeds: list[int], folds: int | None, name: str,
            extra: list[str], workdir: Path, results: Path, ckpt: str, resume: bool, command: str,
            baseline: str | None = None, only_folds: list[int] | None = None, jobs: int = 1,
            test_variants: dict[str, list[str]] | None = None) -> dict:
    """Every (variant, seed, fold); the JSON is rewritten after each run so an interruption keeps them.
    ``only_folds``: run these folds of the ``folds`` only (a study of the folds where a recipe fails); the
    figures are then means over those folds, which the tables say. ``jobs``: runs at once (each in its own
    child processes; without ``OMP_NUM_THREADS`` set, each gets the CPU's cores divided among the jobs, recorded
    in the results file with the fit times it explains). ``test_variants``: test protocols (name: ``test``
    overrides, e.g. test-time augmentation) each run's tested checkpoint is also tested with, paired by run in the
    tables. A failed run stops the study once the runs under way end; ``--resume`` continues it."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
    out_json = results / f"{name}.json"
    rows: list[dict] = []
    if resume and out_json.is_file():
        old = json.loads(out_json.read_text())
        if old.get("command") != command:
            raise SystemExit(f"--resume: {out_json} was made by `{old.get('command')}`, not `{command}`")
        rows = old["rows"]
    done = {(r["variant"], r["seed"], r.get("fold")) for r in rows}
    fold_list = (sorted(set(only_folds or [])) or list(range(folds))) if folds else [None]
    order = {(v, seed, fold): i for i, (seed, fold, v) in
             enumerate((seed, fold, v) for seed in seeds for fold in fold_list for v in variants)}
    pending = [key for key in order if key not in done]
    threads = max(1, (os.cpu_count() or 1) // jobs) if jobs > 1 and "OMP_NUM_THREADS" not in os.environ else None
    payload: dict = {}
    lock = threading.Lock()

    def one(key: tuple) -> dict:
        variant, seed, fold = key
        tag = run_tag(variant, seed, fold)
        args = run_args(config, workdir, tag, seed, extra, variants[variant], folds, fold)
        other = [c for c in ("best", "last") if c != ckpt]
        r = {"variant": variant, "seed": seed, "fold": fold, **fit_then_test(args, cwd=REPO, ckpt=ckpt, also=other)}
        r["grad_norms"] = grad_norms(r["run_dir"])
        for tv, overrides in (test_variants or {}).items():
            r.setdefault("test_variants", {})[tv] = test_with(args, overrides, Path(r["run_dir"]), ckpt)
        return r

    def record(key: tuple, r: dict) -> None:
        nonlocal payload
        with lock:
            rows.append(r)
            rows.sort(key=lambda row: order.get((row["variant"], row["seed"], row.get("fold")), len(order)))
            print(f"{run_tag(*key)}: test {100 * r['test_acc']:.1f} % (balanced {100 * r['test_macro_acc']:.1f}, "
                  f"recordings {100 * r['rec_acc']:.1f}), fit {r['fit_seconds']:.0f} s", flush=True)
            payload = {"command": command, "machine": machine_info(), "date": time.strftime("%Y-%m-%d"),
                       "load_average_at_end": list(os.getloadavg()), "config": str(config.relative_to(REPO))
                       if config.is_relative_to(REPO) else str(config), "variants": variants, "seeds": seeds,
                       "folds": folds, "checkpoint": ckpt, "overrides": extra, "rows": rows}
            if test_variants:
                payload["test_variants"] = test_variants
            if jobs > 1:
                payload["jobs"] = {"at_once": jobs, "threads_per_run": threads or os.environ.get("OMP_NUM_THREADS")}
            if only_folds:
                payload["only_folds"] = sorted(only_folds)
            payload["summary"] = summarize(rows, list(variants), baseline or next(iter(variants)), folds)
            write_json(out_json, payload)

    if jobs == 1:
        for key in pending:
            record(key, one(key))
    else:
        _run_at_once(one, record, pending, jobs, threads)
    render(results, name)
    return payload if payload else json.loads(out_json.read_text())


def merge(results: Path, name: str, sources: list[str]) -> Path:
    """Join the results files ``<source>.json`` (one study split over processes or sessions, e.g. more seeds
    added later) into ``<name>.json`` and render it. They must share the config, the tested checkpoint, the
    number of folds and the overrides, and agree on every variant they share; a (variant, seed, fold) run may
    appear once. Parts that ran other folds (``--only-folds``) are joined into their union, provided every variant
    and seed then holds the same folds (each mean, and each paired difference, is over the same recordings)."""
    payloads = [json.loads((results / f"{src}.json").read_text()) for src in sources]
    for key in ("config", "checkpoint", "folds", "overrides", "test_variants"):
        found = {json.dumps(p.get(key)) for p in payloads}
        if len(found) > 1:
            raise SystemExit(f"--merge: the files differ in {key!r} ({', '.join(sorted(found))}): not one study")
    variants: dict[str, list[str]] = {}
    for src, p in zip(sources, payloads, strict=True):
        for v, overrides in p["variants"].items():
            if variants.setdefault(v, overrides) != overrides:
                raise SystemExit(f"--merge: variant {v!r} has other overrides in {src}.json ({overrides}) than before "
                                 f"({variants[v]})")
    rows, seen = [], {}
    for src, p in zip(sources, payloads, strict=True):
        for r in p["rows"]:
            key = (r["variant"], r["seed"], r.get("fold"))
            if key in seen:
                raise SystemExit(f"--merge: run {key} is in both {seen[key]}.json and {src}.json")
            seen[key] = src
            rows.append(r)
    first = payloads[0]
    fold_sets: dict[tuple[str, int], set] = {}
    for r in rows:
        fold_sets.setdefault((r["variant"], r["seed"]), set()).add(r.get("fold"))
    distinct = {frozenset(f) for f in fold_sets.values()}
    if len(distinct) > 1:  # every mean, and every pair of variants, must be over the same recordings
        raise SystemExit("--merge: the runs do not cover the same folds for every variant and seed ("
                         + "; ".join(f"{v} seed {sd}: {sorted(f, key=str)}" for (v, sd), f in sorted(fold_sets.items()))
                         + "): add the missing runs first")
    ran = sorted({r.get("fold") for r in rows if r.get("fold") is not None})
    notes = list(dict.fromkeys(p["note"] for p in payloads if p.get("note")))
    payload = {"command": " + ".join(p["command"] for p in payloads), "machine": first["machine"],
               "date": max(p["date"] for p in payloads), "load_average_at_end": payloads[-1].get("load_average_at_end"),
               "config": first["config"], "variants": variants, "seeds": sorted({r["seed"] for r in rows}),
               "folds": first.get("folds"), "checkpoint": first["checkpoint"], "overrides": first.get("overrides", []),
               "rows": rows, "merged_from": [f"{src}.json" for src in sources],
               "summary": {"baseline": first["summary"]["baseline"]}}
    if notes:
        payload["note"] = "; ".join(notes)
    if any(p.get("only_folds") for p in payloads) and first.get("folds") and ran != list(range(first["folds"])):
        payload["only_folds"] = ran
    if first.get("test_variants"):
        payload["test_variants"] = first["test_variants"]
    write_json(results / f"{name}.json", payload)
    return render(results, name)


def render(results: Path, name: str) -> Path:
    """Write ``<name>.md`` from ``<name>.json`` (the summary is recomputed from the rows)."""
    payload = json.loads((results / f"{name}.json").read_text())
    for r in payload["rows"]:  # runs written before the norms were collected
        if "grad_norms" not in r:
            r["grad_norms"] = grad_norms(r["run_dir"])
    payload["summary"] = summarize(payload["rows"], list(payload["variants"]), payload["summary"]["baseline"],
                                   payload.get("folds"))
    write_json(results / f"{name}.json", payload)
    m = payload["machine"]
    out = results / f"{name}.md"
    out.write_text(f"# {name}\n\nMeasured by `{payload['command']}` on {m['cpu']} ({m['cpu_count']} cores), torch "
                   f"{m.get('torch')}, {payload['date']}; tested checkpoint: {payload['checkpoint']}."
                   + (f" Note: {payload['note']}." if payload.get("note") else "") + "\n\n" + markdown(payload))
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.epilog = time_note("ablation")
    parser.add_argument("--config", type=Path, default=None, help="the config (required unless --merge)")
    parser.add_argument("--variant", type=parse_variant, action="append", default=None,
                        help="NAME=OVERRIDES (repeatable; default: the config as it is, named 'config')")
    parser.add_argument("--baseline", default=None, help="the variant the others are paired with (default: the first)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--folds", type=int, default=None, help="k-fold cross-validation by recording")
    parser.add_argument("--only-folds", type=int, nargs="+", default=None, metavar="F",
                        help="with --folds: run only these folds (0-based), e.g. where a recipe fails")
    parser.add_argument("--checkpoint", choices=["best", "last"], default="best",
                        help="test the checkpoint chosen on validation (best) or the final epoch (last)")
    parser.add_argument("--name", default=None, help="results file name (default: the config's stem)")
    parser.add_argument("--workdir", type=Path, default=REPO / "runs" / "ablation")
    parser.add_argument("--results", type=Path, default=RESULTS)
    parser.add_argument("--resume", action="store_true", help="keep the finished runs of the same command")
    parser.add_argument("--render", action="store_true", help="only rewrite <name>.md from <name>.json")
    parser.add_argument("--merge", nargs="+", default=None, metavar="SOURCE",
                        help="train nothing: join the results files SOURCE.json (one study run in parts) into --name's")
    parser.add_argument("--retest", action="store_true",
                        help="test the other checkpoint (best/last) of every run of <name>.json that lacks it")
    parser.add_argument("--jobs", type=int, default=1,
                        help="runs at once (default 1); each gets the cores divided among the jobs unless "
                        "OMP_NUM_THREADS is set")
    parser.add_argument("--test-variant", type=parse_variant, action="append", default=None,
                        help="NAME=TEST_OVERRIDES (repeatable): every run's tested checkpoint is also tested with "
                        "these overrides (e.g. test-time augmentation), paired by run; with --retest, added to a study")
    parser.add_argument("--quick", action="store_true", help="a smoke run: configs/synthetic.yaml (unless --config) "
                        "shrunk to one epoch on tiny recordings, seed 0, results <name>-quick.*")
    parser.add_argument("extra", nargs="*", help="overrides for every run (after --)")
    args = parser.parse_args(argv)
    if args.quick and not args.merge:
        args.config = args.config or REPO / "configs" / "synthetic.yaml"
        args.seeds = args.seeds[:1]
        args.name = f"{args.name or args.config.stem}-quick"
        args.extra = [*quick_synthetic(args.workdir / "quick-data"), *args.extra] \
            if args.config.stem == "synthetic" else [*args.extra, "--trainer.max_epochs=1",
                                                     "--trainer.limit_train_batches=2", "--trainer.limit_val_batches=2"]
        if args.folds:
            args.only_folds = args.only_folds or [0]
    test_variants = dict(args.test_variant or [])
    if args.merge:
        if not args.name:
            parser.error("--merge needs --name (the joined file's name)")
        print(merge(args.results, args.name, args.merge).read_text())
        return
    if args.config is None:
        parser.error("--config is required")
    if args.render or args.retest:
        name = args.name or args.config.stem
        if args.test_variant and not args.retest:
            parser.error("--test-variant with --render: add it with --retest")
        print((retest(args.results, name, test_variants) if args.retest else render(args.results, name)).read_text())
        return
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    if args.only_folds and (not args.folds or any(not 0 <= f < args.folds for f in args.only_folds)):
        parser.error(f"--only-folds needs --folds K and folds in 0..K-1, got {args.only_folds} with --folds {args.folds}")
    variants = dict(args.variant or [("config", [])])
    if args.baseline is not None and args.baseline not in variants:
        parser.error(f"--baseline {args.baseline!r} is not one of the variants {list(variants)}")
    name = args.name or args.config.stem
    command = "python benchmarks/ablation.py " + " ".join(shlex.quote(a) for a in (argv if argv is not None else
                                                                                   __import__("sys").argv[1:]))
    command = command.replace(" --resume", "")
    payload = run_all(args.config.resolve(), variants, args.seeds, args.folds, name, args.extra,
                      args.workdir / name, args.results, args.checkpoint, args.resume, command, args.baseline,
                      args.only_folds, args.jobs, test_variants)
    print((args.results / f"{name}.md").read_text())
    del payload


if __name__ == "__main__":
    main()
