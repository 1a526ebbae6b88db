"""The results files, the studies' manifest and the results pages agree: every results file a doc names exists,
every results file is named by the manifest or a doc, every file records its provenance, and the manifest's
answers type no figure (figures come from the results files only)."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = ROOT / "docs" / "results"
MANIFEST = yaml.safe_load((ROOT / "studies" / "manifest.yaml").read_text())
NAMED = re.compile(r"benchmarks/results/([A-Za-z0-9_.+-]+\.(?:json|md|png|csv))")


def _docs() -> list[Path]:
    """README.md and every Markdown page of docs/ (the results pages included)."""
    return [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))] if p.is_file()]


def _summarize():
    """benchmarks/summarize.py as a module (its helpers import from its folder, as when it runs)."""
    bench = str(ROOT / "benchmarks")
    if bench not in sys.path:
        sys.path.insert(0, bench)
    if "_results_summarize" not in sys.modules:
        spec = importlib.util.spec_from_file_location("_results_summarize", ROOT / "benchmarks" / "summarize.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["_results_summarize"] = module
        spec.loader.exec_module(module)
    return sys.modules["_results_summarize"]


def test_every_results_file_a_doc_names_exists():
    missing = {f"{doc.relative_to(ROOT)}: {name}" for doc in _docs() for name in NAMED.findall(doc.read_text())
               if not (RESULTS / name).is_file()}
    assert not missing, sorted(missing)


def test_every_results_file_is_named_by_the_manifest_or_a_doc():
    named = {f for s in MANIFEST["studies"] for f in s["results"]}
    named |= {name for doc in _docs() for name in NAMED.findall(doc.read_text())}
    quick = re.compile(r"-quick\b")  # smoke runs' files (`--quick`): not results, not committed
    unnamed = sorted(p.name for p in RESULTS.iterdir() if p.name not in named and not quick.search(p.name)
                     and not p.is_dir())
    assert not unnamed, f"results files nothing names (name them in studies/manifest.yaml or git rm them): {unnamed}"


def test_the_manifest_names_only_files_that_exist():
    missing = {f"{s['name']}: {f}" for s in MANIFEST["studies"] for f in s["results"] if not (RESULTS / f).is_file()}
    assert not missing, sorted(missing)


def test_manifest_entries_are_complete_and_unique():
    summarize = _summarize()
    summarize.read_manifest()  # refuses an entry without its fields or with an unknown page
    names = [s["name"] for s in MANIFEST["studies"]]
    assert len(names) == len(set(names))
    for s in MANIFEST["studies"]:
        specs = s["render"] if isinstance(s["render"], list) else [s["render"]]
        for spec in specs:
            assert callable(getattr(summarize, spec["function"], None)), f"{s['name']}: no {spec['function']}"
        assert s.get("readme", {}).get("marker", "GLANCE") in summarize.README_MARKERS


def test_each_study_names_the_files_its_block_reads():
    summarize = _summarize()
    for s in MANIFEST["studies"]:
        summarize.READ.clear()
        assert summarize.render(s["render"]), f"{s['name']}: its block renders nothing"
        read = {n for n in summarize.READ if (RESULTS / n).is_file()}
        assert read <= set(s["results"]), f"{s['name']} reads {sorted(read - set(s['results']))}, not in its results"


FIGURE = re.compile(r"\d+(?:\.\d+)?\s*(?:%|points?\b|s\b|min\b|minutes\b|seconds\b|x\b)|\d\.\d|(?<![A-Za-z])\d{3,}")


def test_the_manifest_types_no_figure():
    """Questions may name settings; answers and page intros give no measured figure (those come from the results
    files through the blocks)."""
    texts = {f"{s['name']}: answer": s["answer"] for s in MANIFEST["studies"]}
    texts |= {f"page {k}": p.get("intro", "") for k, p in MANIFEST["pages"].items()}
    typed = {k: FIGURE.findall(re.sub(r"`[^`]*`", "", v)) for k, v in texts.items()}
    assert not {k: v for k, v in typed.items() if v}


def test_every_results_json_records_its_provenance():
    for path in sorted(RESULTS.glob("*.json")):
        if "-quick" in path.name:
            continue
        p = json.loads(path.read_text()).get("provenance")
        assert isinstance(p, dict), f"{path.name}: no provenance"
        assert {"command", "machine", "load_average"} <= set(p), path.name
        assert p.get("commit") or (p.get("recorded_after_the_fact") and p.get("committed_in")), path.name


def test_write_json_records_provenance(tmp_path):
    _summarize()
    from _support import write_json

    out = json.loads(write_json(tmp_path / "r.json", {"a": 1}).read_text())
    p = out["provenance"]
    assert p["command"].startswith("python ") and len(p["load_average"]) == 3 and p["machine"]["cpu_count"]
    assert p["commit"] is None or re.fullmatch(r"[0-9a-f]{40}", p["commit"])
    kept = json.loads(write_json(tmp_path / "s.json", out).read_text())["provenance"]
    assert kept == p  # a file read back keeps the provenance it has


@pytest.mark.parametrize("page", sorted(MANIFEST["pages"]))
def test_results_pages_are_generated_and_link_only_to_results_pages(page):
    path = PAGES / f"{page}.md"
    assert path.is_file(), f"{path} missing: run python benchmarks/summarize.py"
    text = path.read_text()
    assert text.startswith("<!-- Generated by `python benchmarks/summarize.py`")
    for target in re.findall(r"\]\(([^)#\s]+)", text):
        assert "://" not in target and "/" not in target, f"{page}.md links outside the results pages: {target}"
        assert (PAGES / target).is_file(), f"{page}.md: broken link {target}"
    for s in (s for s in MANIFEST["studies"] if s["page"] == page):
        assert f"## {s['title']}" in text, f"{page}.md lacks {s['name']}: run python benchmarks/summarize.py"
