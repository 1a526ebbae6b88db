"""Reader reliability: every reader, whole-file and chunked, over mutated recordings in a memory-limited child.

Seeds are the real recordings in ../shared/data (prefixes of the larger ones) and synthetic AEDAT 3.1,
.npy, .npz and HDF5 files; each mutant gets 1-4 byte flips, cuts, insertions or deletions (half in the
first 4 KiB). Three structure-aware families add their own rows: AEDAT 4.0 packets (sizes, stream ids, the
data table position, the compression, decompression bombs, event counts, the stream description's nesting),
EVT 3.0 vector words (runs past the address range, bursts, bases, time steps) and HDF5 links (external, soft,
dangling, cyclic, hard). Each file is read with ``read_events`` and with ``iter_chunks`` (the streaming path) in a
child process limited by ``resource.setrlimit(RLIMIT_AS)``; the outcomes are counted per format and path.
Allowed: a stream, or an ``EventFormatError`` naming the file. Anything else (another exception, a signal,
a timeout) is listed under ``unexpected``.

Writes ``benchmarks/results/fuzz_readers.json`` and ``.md``; ``python benchmarks/summarize.py`` puts the table on
the results page ``docs/results/fuzzing.md``. Usage:
``python benchmarks/fuzz_readers.py [--per-format 300] [--structured 300] [--seed 0] [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

from _support import cpu_model, time_note, write_json
from eventtransact.events.io.fuzz import CHILD_MEMORY, fuzz

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
DATA = ROOT.parent / "shared" / "data"


def markdown(result: dict) -> str:
    """The results as a Markdown table: per format, files and outcomes of both paths."""
    rep = result["report"]
    family = f", {result['structured']} per structure-aware family" if result.get("structured") else ""
    lines = [
        f"{sum(rep['files'].values()):,} mutated files ({result['per_format']} per reader{family}, "
        f"seed {result['seed']}), "
        f"each read whole (`read_events`) and in chunks (`iter_chunks`) in a child limited to "
        f"{rep['memory_limit_bytes'] / 2**30:.0f} GiB of address space; peak RSS "
        f"{rep['peak_rss_bytes'] / 2**20:.0f} MiB; {result['seconds']:.0f} s on {result['machine']['cpu']}.",
        "",
        "| reader | files | whole: stream | whole: EventFormatError | chunked: stream | chunked: EventFormatError "
        "| other exception, signal or timeout |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for fmt, n in rep["files"].items():
        o = rep["outcomes"][fmt]
        other = sum(v for mode in ("read", "chunks") for k, v in o[mode].items() if k not in ("ok", "EventFormatError"))
        lines.append(
            f"| {fmt} | {n} | {o['read'].get('ok', 0)} | {o['read'].get('EventFormatError', 0)} | "
            f"{o['chunks'].get('ok', 0)} | {o['chunks'].get('EventFormatError', 0)} | {other} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.epilog = time_note("fuzz_readers")
    parser.add_argument("--per-format", type=int, default=300, help="mutants per reader")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--memory", type=int, default=CHILD_MEMORY, help="child address-space limit (bytes)")
    parser.add_argument("--timeout", type=float, default=300.0, help="seconds a child may run (then: a hang)")
    parser.add_argument("--structured", type=int, default=None,
                        help="mutants per structure-aware family (AEDAT 4.0 packets, EVT 3.0 vectors, HDF5 links; "
                             "default: as --per-format)")
    parser.add_argument("--quick", action="store_true", help="20 mutants per reader and family, results *-quick.*")
    parser.add_argument("--out-dir", type=Path, default=RESULTS, help="folder of the results files")
    args = parser.parse_args()
    per = 20 if args.quick else args.per_format
    structured = per if args.structured is None or args.quick else args.structured
    t0 = time.perf_counter()
    report = fuzz(per, DATA if DATA.is_dir() else None, seed=args.seed, memory=args.memory, timeout=args.timeout,
                  structured=structured)
    result = {
        "machine": {"cpu": cpu_model(), "platform": platform.platform(), "python": platform.python_version()},
        "per_format": per,
        "structured": structured,
        "seed": args.seed,
        "seconds": time.perf_counter() - t0,
        "report": report.as_dict(),
        "unexpected": report.unexpected(),
    }
    stem = "fuzz_readers-quick" if args.quick else "fuzz_readers"
    write_json(args.out_dir / f"{stem}.json", result)
    md = markdown(result)
    (args.out_dir / f"{stem}.md").write_text("# Reader fuzzing\n\n" + md)
    print(md)
    if result["unexpected"]:
        print("unexpected outcomes:", json.dumps(result["unexpected"], indent=1))
    return 1 if result["unexpected"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
