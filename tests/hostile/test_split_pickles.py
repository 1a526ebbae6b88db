"""Hostile N-EPIC split pickles: tiny files that would build huge tables through the allow-listed callables,
results of the wrong type, damaged copies of a real split file. Every one is a ValueError naming the file, built
nothing large, and never another exception type."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

pd = pytest.importorskip("pandas")

from pandas.core.indexes.base import _new_Index  # noqa: E402
from pandas.core.indexes.range import RangeIndex  # noqa: E402

from eventtransact.data.nepic_kitchens import SPLIT_MAX_ROWS, read_split_pickle  # noqa: E402

_reconstruct = np._core.multiarray._reconstruct


class Call:
    """Pickles as ``func(*args)``: what a crafted file can ask of the allow-listed globals."""

    def __init__(self, func, *args) -> None:
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def _write(tmp_path: Path, obj, name: str = "D1_test.pkl") -> Path:
    path = tmp_path / name
    path.write_bytes(pickle.dumps(obj, protocol=4))
    return path


def _refused(path: Path, *parts: str) -> str:
    with pytest.raises(ValueError) as err:
        read_split_pickle(path)
    text = str(err.value)
    assert str(path) in text and all(p in text for p in parts), text
    return text


LIMIT_PRELUDE = """
import resource
import pandas as pd
from eventtransact.data.nepic_kitchens import read_split_pickle
def _vm():
    line = next(x for x in open("/proc/self/status") if x.startswith("VmSize:"))
    return int(line.split()[1]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (_vm() + (1 << 30), _vm() + (1 << 30)))  # 1 GiB beyond the imports
def _hwm():
    line = next(x for x in open("/proc/self/status") if x.startswith("VmHWM:"))
    return int(line.split()[1]) // 1024
BASE = _hwm()
"""


def _in_child(path: Path) -> str:
    """``read_split_pickle(path)`` in a child allowed 1 GiB of address space beyond its imports: its one line of
    outcome and how many MiB its peak resident memory grew by."""
    code = LIMIT_PRELUDE + textwrap.dedent(f"""
        try:
            df = read_split_pickle({str(path)!r})
            print("ok", type(df).__name__, getattr(df, "shape", None))
        except ValueError as e:
            print("ValueError", e)
        except BaseException as e:
            print("other", type(e).__name__, e)
        print("grew", _hwm() - BASE)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1"))
    assert r.returncode == 0, r.stderr[-1500:]
    return r.stdout


def test_a_tiny_pickle_calling_dataframe_on_a_huge_index_builds_nothing(tmp_path):
    index = Call(_new_Index, RangeIndex, {"start": 0, "stop": 300_000_000})
    path = _write(tmp_path, Call(pd.DataFrame, 0.0, index, ["a", "b", "c"]))
    assert path.stat().st_size < 300
    out = _in_child(path)
    first, grew = out.splitlines()[0], int(out.splitlines()[-1].split()[1])
    assert first.startswith("ValueError") and str(path) in first and "calls DataFrame" in first, out
    assert grew < 100, out


@pytest.mark.parametrize("obj, named", [
    (Call(_new_Index, RangeIndex, {"start": 0, "stop": 10**12}), "1,000,000,000,000 rows"),
    (Call(_reconstruct, np.ndarray, (10**9,), b"b"), "shape (1000000000,)"),
    (Call(np.dtype, ("f8", (10**8,))), "800000000 bytes per item"),
    (Call(np.ndarray, (10**9,)), "calls ndarray"),
    (Call(RangeIndex, 0, 10**12), "calls RangeIndex"),
    (Call(pd.Index, list(range(10))), "calls Index"),
])
def test_the_allow_listed_callables_are_bounded(tmp_path, obj, named):
    _refused(_write(tmp_path, obj), "refused to unpickle", named)


def test_an_index_just_over_the_row_limit_is_refused(tmp_path):
    path = _write(tmp_path, Call(_new_Index, RangeIndex, {"start": 0, "stop": SPLIT_MAX_ROWS + 1}))
    _refused(path, f"{SPLIT_MAX_ROWS + 1:,} rows")


@pytest.mark.parametrize("obj, found", [("a string", "str"), ([1, 2], "list"), (Call(slice, 1, 2), "slice"),
                                        (None, "NoneType")])
def test_a_result_that_is_not_a_dataframe_is_refused(tmp_path, obj, found):
    _refused(_write(tmp_path, obj), f"expected a pandas DataFrame, found {found}")


def test_a_table_beyond_the_row_limit_is_refused(tmp_path):
    df = pd.DataFrame({"video_id": np.zeros(SPLIT_MAX_ROWS + 1, dtype=np.int8)})
    df.to_pickle(tmp_path / "D1_test.pkl")
    _refused(tmp_path / "D1_test.pkl", f"{SPLIT_MAX_ROWS + 1:,} rows")


def test_a_file_larger_than_any_split_pickle_is_not_read(tmp_path):
    path = tmp_path / "D1_test.pkl"
    with open(path, "wb") as f:
        f.truncate(1 << 30)  # sparse: nothing is written
    _refused(path, "more than a split pickle's limit")


def test_an_empty_or_garbage_file_names_the_file(tmp_path):
    (tmp_path / "empty.pkl").write_bytes(b"")
    _refused(tmp_path / "empty.pkl", "not a readable split pickle")
    (tmp_path / "junk.pkl").write_bytes(os.urandom(64))
    with pytest.raises(ValueError, match="junk.pkl"):
        read_split_pickle(tmp_path / "junk.pkl")


def test_damaged_copies_of_a_real_split_file_fail_naming_it(shared_data, tmp_path):
    """20 copies of D1_test.pkl with 3 random bytes changed each: a DataFrame or a ValueError naming the file,
    never another exception, never another type, within a memory limit."""
    real = (shared_data / "n_epic_kitchens_annotations" / "D1_test.pkl").read_bytes()
    rng = np.random.default_rng(40)
    paths = []
    for i in range(20):
        data = bytearray(real)
        for pos in rng.integers(0, len(data), 3):
            data[pos] = int(rng.integers(0, 256))
        paths.append(tmp_path / f"flip{i:02d}.pkl")
        paths[-1].write_bytes(bytes(data))
    code = LIMIT_PRELUDE + textwrap.dedent(f"""
        for p in {[str(p) for p in paths]!r}:
            try:
                df = read_split_pickle(p)
                print("ok" if isinstance(df, pd.DataFrame) else "TYPE " + type(df).__name__, p)
            except ValueError as e:
                print("ValueError" if p in str(e) else "UNNAMED " + str(e), p)
            except BaseException as e:
                print("OTHER", type(e).__name__, str(e)[:200], p)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-1500:]
    lines = r.stdout.splitlines()
    assert len(lines) == 20, r.stdout
    bad = [ln for ln in lines if not ln.startswith(("ok ", "ValueError "))]
    assert not bad, bad
