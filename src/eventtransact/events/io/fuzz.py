"""Mutation fuzzing of the readers in a child process under a memory limit.

:func:`fuzz` writes mutants of one seed file per format (byte flips, cuts, insertions, deletions, biased
towards the header), reads each through both paths (:func:`~eventtransact.events.io.read_events` and
:func:`~eventtransact.events.io.iter_chunks`) in a child process limited by ``resource.setrlimit
(RLIMIT_AS)``, and counts the outcomes per format and path: ``ok``, ``EventFormatError``, any other
exception (by type), a signal (a crash), or a timeout (a hang). A crash or hang is recorded against the
file being read and the child restarted after it.
"""

from __future__ import annotations

import io
import json
import os
import random
import struct
import subprocess
import sys
import tempfile
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: Address-space limit of the child (bytes): enough for NumPy, h5py and aedat, not for a 4 GiB packet.
CHILD_MEMORY = 2 << 30

_CHILD = r"""
import json, resource, sys, time
def _hwm():  # peak RSS of this process image (ru_maxrss survives exec)
    line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
    return int(line.split()[1]) * 1024
limit = int(sys.argv[2])
resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
import numpy as np
from eventtransact.events import EventFormatError
from eventtransact.events.io import iter_chunks, read_events
jobs = json.loads(open(sys.argv[1]).read())
out = open(sys.argv[3], "a", buffering=1)
for i, fmt, path in jobs:
    for mode in ("read", "chunks"):
        out.write(json.dumps(["start", i, mode]) + "\n")
        try:
            if mode == "read":
                read_events(path, format=fmt)
            else:
                for _ in iter_chunks(path, format=fmt, chunk_events=997):
                    pass
            outcome = "ok"
        except EventFormatError as e:
            outcome = "EventFormatError" if path in str(e) else "EventFormatError without the file name"
        except MemoryError:
            outcome = "MemoryError"
        except BaseException as e:
            outcome = type(e).__name__
        out.write(json.dumps(["done", i, mode, outcome]) + "\n")
peak = _hwm()
out.write(json.dumps(["peak", peak]) + "\n")
"""


def _npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _events(n: int, w: int, h: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    dtype = np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "u1")])
    ev = np.empty(n, dtype=dtype)
    ev["x"], ev["y"] = rng.integers(0, w, n), rng.integers(0, h, n)
    ev["t"], ev["p"] = np.cumsum(rng.integers(0, 50, n)), rng.integers(0, 2, n)
    return ev


def _aedat3_bytes() -> bytes:
    rng = random.Random(3)
    out = [b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DVS128\r\n#!END-HEADER\r\n"]
    for k in range(6):
        evs = [(((rng.randrange(128) << 17) | (rng.randrange(128) << 2) | (rng.randrange(2) << 1) | 1), 1000 * k + i)
               for i in range(40)]
        out.append(struct.pack("<hhiiiiii", 1, 1, 8, 4, k // 3, 40, 40, 40))
        out.extend(struct.pack("<Ii", d, ts) for d, ts in evs)
        out.append(struct.pack("<hhiiiiii", 0, 1, 8, 4, 0, 1, 1, 1) + struct.pack("<Ii", rng.getrandbits(32), 0))
    return b"".join(out)


def _hdf5_bytes() -> bytes:
    import h5py

    ev = _events(300, 32, 32, 1)
    buf = io.BytesIO()
    with h5py.File(buf, "w") as h:
        g = h.create_group("events")
        for k in "xytp":
            g.create_dataset(k, data=ev[k], compression="gzip" if k == "t" else None)
        g.attrs["sensor_size"] = (32, 32)
    return buf.getvalue()


def _npz_bytes() -> bytes:
    ev = _events(300, 64, 48, 2)
    buf = io.BytesIO()
    np.savez_compressed(buf, x=ev["x"], y=ev["y"], t=ev["t"], p=ev["p"], sensor_size=np.array([64, 48]))
    return buf.getvalue()


def _prefix(data: bytes, marker: bytes, keep: int, record: int, extra: int = 0) -> bytes:
    pos = 0
    while data[pos : pos + 1] == marker:
        pos = data.index(b"\n", pos) + 1
    pos += extra
    return data[: pos + (keep // record) * record]


def seeds(data: Path | None) -> dict[str, tuple[str, bytes]]:
    """Format -> (suffix, seed bytes): prefixes of the real recordings in ``data`` where present, else
    synthetic files (the array formats and AEDAT 3.1 are always synthetic)."""
    out = {
        "aedat3": (".aedat", _aedat3_bytes()),
        "npy": (".npy", _npy_bytes(_events(300, 128, 100))),
        "npz": (".npz", _npz_bytes()),
        "hdf5": (".h5", _hdf5_bytes()),
    }
    if data is not None and data.is_dir():
        real = {
            "aedat2": (".aedat", "dvs128_human_actions/alex_walking_again.aedat", b"#", 16_000, 8, 0),
            "aedat4": (".aedat4", "davis346_aedat4/davis.aedat4", None, 0, 0, 0),
            "nmnist": (".bs2", "nmnist_small/1.bs2", None, 0, 0, 0),
            "evt2": (".raw", "prophesee_samples/evt2_test_sparklers.raw", b"%", 20_000, 4, 0),
            "evt3": (".raw", "prophesee_samples/evt3_test_pedestrians.raw", None, 0, 0, 0),
            "dat": (".dat", "prophesee_samples/NCARS_obj_004397_td.dat", None, 0, 0, 0),
        }
        for fmt, (suffix, rel, marker, keep, record, extra) in real.items():
            p = data / rel
            if p.is_file():
                b = p.read_bytes()
                out[fmt] = (suffix, _prefix(b, marker, keep, record, extra) if marker else b)
    return dict(sorted(out.items()))


def mutate(data: bytes, rng: random.Random) -> bytes:
    """1-4 random byte flips, cuts, insertions or deletions (half of them in the first 4 KiB)."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        if not b:
            break
        i = rng.randrange(min(len(b), 4096) if rng.random() < 0.5 else len(b))
        op = rng.choice(("flip", "flip", "flip", "cut", "insert", "delete"))
        if op == "flip":
            b[i] = rng.randrange(256)
        elif op == "cut":
            del b[i:]
        elif op == "insert":
            b[i:i] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 24)))
        else:
            del b[i : i + rng.randint(1, 24)]
    return bytes(b)


@dataclass
class FuzzReport:
    """Outcome counts per format and path (``read``: read_events, ``chunks``: iter_chunks)."""

    files: dict[str, int] = field(default_factory=dict)
    outcomes: dict[str, dict[str, dict[str, int]]] = field(default_factory=dict)
    peak_rss_bytes: int = 0
    memory_limit_bytes: int = CHILD_MEMORY
    timeout_s: float = 0.0

    def unexpected(self) -> dict[str, dict[str, dict[str, int]]]:
        """The outcomes other than ``ok`` and ``EventFormatError``."""
        bad: dict[str, dict[str, dict[str, int]]] = {}
        for fmt, modes in self.outcomes.items():
            for mode, counts in modes.items():
                odd = {k: v for k, v in counts.items() if k not in ("ok", "EventFormatError")}
                if odd:
                    bad.setdefault(fmt, {})[mode] = odd
        return bad

    def as_dict(self) -> dict:
        return {"files": self.files, "outcomes": self.outcomes, "peak_rss_bytes": self.peak_rss_bytes,
                "memory_limit_bytes": self.memory_limit_bytes, "timeout_s": self.timeout_s}


def _run_child(jobs: list, log: Path, memory: int, timeout: float) -> tuple[int | None, str]:
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
        json.dump(jobs, f)
    env = dict(os.environ, RUST_BACKTRACE="0", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    try:
        r = subprocess.run([sys.executable, "-c", _CHILD, f.name, str(memory), str(log)], capture_output=True,
                           text=True, timeout=timeout, env=env)
        return r.returncode, r.stderr[-500:]
    except subprocess.TimeoutExpired:
        return None, "timeout"
    finally:
        os.unlink(f.name)


def fuzz(per_format: int, data: Path | None, *, seed: int = 0, memory: int = CHILD_MEMORY,
         timeout: float = 60.0, formats: list[str] | None = None) -> FuzzReport:
    """Fuzz every reader (or ``formats``) with ``per_format`` mutants each; see the module docstring.
    ``timeout``: seconds one child may run before the file being read counts as a hang."""
    rng = random.Random(seed)
    report = FuzzReport(memory_limit_bytes=memory, timeout_s=timeout)
    with tempfile.TemporaryDirectory(prefix="fuzz_readers_") as tmp:
        tmpdir = Path(tmp)
        jobs = []
        for fmt, (suffix, base) in seeds(data).items():
            if formats is not None and fmt not in formats:
                continue
            report.files[fmt] = per_format
            report.outcomes[fmt] = {"read": {}, "chunks": {}}
            for k in range(per_format):
                p = tmpdir / f"{fmt}_{k}{suffix}"
                p.write_bytes(mutate(base, rng))
                jobs.append([len(jobs), fmt, str(p)])
        log = tmpdir / "log.jsonl"
        counts: dict[tuple[str, str], Counter] = {}
        todo = jobs
        while todo:
            log.write_text("")
            rc, err = _run_child(todo, log, memory, timeout)
            started: tuple[int, str] | None = None
            finished = -1
            for line in log.read_text().splitlines():
                rec = json.loads(line)
                if rec[0] == "start":
                    started = (rec[1], rec[2])
                elif rec[0] == "done":
                    fmt = jobs[rec[1]][1]
                    counts.setdefault((fmt, rec[2]), Counter())[rec[3]] += 1
                    started = None
                    if rec[2] == "chunks":
                        finished = rec[1]
                else:
                    report.peak_rss_bytes = max(report.peak_rss_bytes, int(rec[1]))
            if rc == 0:
                break
            # a crash or a hang: charge it to the file being read, then go on after it
            what = "timeout" if rc is None else (f"signal {-rc}" if rc < 0 else f"exit {rc}")
            if started is not None:
                i, mode = started
                counts.setdefault((jobs[i][1], mode), Counter())[what] += 1
                nxt = i + 1
            else:
                nxt = finished + 1
                if nxt < len(jobs):
                    counts.setdefault((jobs[nxt][1], "read"), Counter())[what + " (" + err.strip()[:80] + ")"] += 1
                    nxt += 1
            todo = [j for j in jobs if j[0] >= nxt]
        for (fmt, mode), c in counts.items():
            report.outcomes[fmt][mode] = dict(sorted(c.items()))
    return report
