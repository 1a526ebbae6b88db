"""TonicDataModule on tonic's own classes, reading trees laid out as tonic expects, made here from the real
recordings in ../shared/data: N-MNIST as tonic's NMNIST (and as NCALTECH101, whose .bin files have the same
ATIS layout and which has no train/test split), real DVS128 recordings as tonic's DVSGesture .npy files.
Nothing is downloaded: tonic's download is made to fail the test."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("tonic")

from eventtransact.data import FrameSpec, TonicDataModule  # noqa: E402
from eventtransact.data.tonic import tonic_events  # noqa: E402
from eventtransact.events import EventFormatError, read_events  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMALL = FrameSpec(n_frames=4, spacing_us=60_000, rho_us=50_000, img_size=16)


@pytest.fixture(autouse=True)
def _never_download(monkeypatch: pytest.MonkeyPatch) -> None:
    import tonic.dataset
    import tonic.download_utils

    def refuse(*args, **kwargs):
        raise AssertionError(f"a test tried to download {args[:1]}")

    monkeypatch.setattr(tonic.download_utils, "download_and_extract_archive", refuse)
    monkeypatch.setattr(tonic.dataset, "download_and_extract_archive", refuse)


def _labels(shared_data: Path) -> dict[int, int]:
    rows = [ln.split() for ln in (shared_data / "nmnist_small" / "train1K.txt").read_text().splitlines()[1:]]
    return {int(a): int(b) for a, b in (r for r in rows if len(r) == 2)}


def _link(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    os.symlink(src.resolve(), dst)


@pytest.fixture(scope="module")
def nmnist_save_to(tmp_path_factory, shared_data: Path) -> Path:
    """tonic's NMNIST layout: save_to/NMNIST/{Train,Test}/<digit>/<id>.bin (real N-MNIST files, linked)."""
    save_to = tmp_path_factory.mktemp("tonic_nmnist")
    seen: dict[tuple[str, int], int] = {}
    for sample, digit in sorted(_labels(shared_data).items()):
        split = "Train" if sample <= 800 else "Test"
        want = 4 if split == "Train" else 2
        if seen.get((split, digit), 0) >= want:
            continue
        seen[(split, digit)] = seen.get((split, digit), 0) + 1
        _link(shared_data / "nmnist_small" / f"{sample}.bs2", save_to / "NMNIST" / split / str(digit) / f"{sample}.bin")
    return save_to


def test_nmnist_through_tonic(nmnist_save_to: Path, tmp_path: Path) -> None:
    import tonic

    dm = TonicDataModule(dataset="tonic.datasets.NMNIST", save_to=str(nmnist_save_to), val_fraction=0.25,
                         cache_dir=str(tmp_path / "cache"), frames=SMALL, batch_size=4)
    assert dm.classes == tuple(tonic.datasets.NMNIST.classes) and dm.num_classes == 10
    assert dm.sensor_size == (34, 34)
    sizes = {s: len(dm.recordings(s)) for s in ("train", "val", "test")}
    assert sizes == {"train": 30, "val": 10, "test": 20}  # 4 per digit: 3 train, 1 val (stratified); Test: 2 per digit
    for split in ("val", "test"):
        assert sorted(r.label for r in dm.recordings(split)) == sorted(list(range(10)) * (sizes[split] // 10))
    train_names = {r.name for r in dm.recordings("train")}
    assert not train_names & {r.name for r in dm.recordings("val")}
    # the events are the file's, read by this project's own N-MNIST reader, and the label is the digit folder
    rec = dm.recordings("test")[0]
    digit, stem = rec.name.split("/")[1:]
    ours = read_events(nmnist_save_to / "NMNIST" / "Test" / digit / f"{stem}.bin", format="nmnist")
    got = rec.load()
    assert rec.label == int(digit) and got.sensor_size == (34, 34)
    np.testing.assert_array_equal(got.events, ours.events)
    # converted once: the second load maps the cache entry; the loader pickles (DataLoader workers)
    assert got.source.endswith(".npy") and rec.load().source == got.source
    assert pickle.loads(pickle.dumps(rec)).load().events.shape == got.events.shape
    again = TonicDataModule(dataset="tonic.datasets.NMNIST", save_to=str(nmnist_save_to), val_fraction=0.25,
                            cache_dir=None)
    assert [r.name for r in again.recordings("val")] == [r.name for r in dm.recordings("val")]  # seeded split
    few = TonicDataModule(dataset="tonic.datasets.NMNIST", save_to=str(nmnist_save_to), val_fraction=0.0,
                          limit_per_class=2, cache_dir=None)
    assert len(few.recordings("train")) == 20 and len(few.recordings("test")) == 20
    # the base contract: batches of clips, multi-clip test
    dm.prepare_data()
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["clip"].shape == (4, 4, 2, 16, 16) and float(batch["clip"].sum()) > 0
    dm.setup("test")
    assert dm.datasets["test"].n_clips == dm.test_clips == 5
    assert dm.state_dict()["classes"] == list(tonic.datasets.NMNIST.classes)
    # tonic's own class arguments pass through
    first = TonicDataModule(dataset="tonic.datasets.NMNIST", save_to=str(nmnist_save_to),
                            dataset_args={"first_saccade_only": True}, cache_dir=str(tmp_path / "cache"))
    short = next(r for r in first.recordings("test") if r.name == rec.name).load()
    assert len(short) < len(got) and int(short.events["t"].max()) < 100_000


def test_no_train_split_gets_a_stratified_split(nmnist_save_to: Path, tmp_path: Path) -> None:
    """NCALTECH101 (no train argument, string targets, no sensor size): classes from the folders, a seeded
    stratified train/val/test split, the sensor size from the recordings."""
    save_to = tmp_path / "caltech"
    for digit, name in ((0, "accordion"), (1, "airplanes"), (2, "anchor")):
        for f in sorted((nmnist_save_to / "NMNIST" / "Train" / str(digit)).iterdir()):
            _link(f, save_to / "NCALTECH101" / "Caltech101" / name / f"image_{f.stem}.bin")
    dm = TonicDataModule(dataset="tonic.datasets.NCALTECH101", save_to=str(save_to), val_fraction=0.25,
                         test_fraction=0.25, cache_dir=str(tmp_path / "cache"), frames=SMALL, batch_size=2)
    assert dm.classes == ("accordion", "airplanes", "anchor")
    sizes = {s: sorted(r.label for r in dm.recordings(s)) for s in ("train", "val", "test")}
    assert sizes == {"train": [0, 0, 1, 1, 2, 2], "val": [0, 1, 2], "test": [0, 1, 2]}
    names = [r.name for s in ("train", "val", "test") for r in dm.recordings(s)]
    assert len(set(names)) == 12
    w, h = dm.sensor_size  # tonic shifts each recording to start at x = y = 0: the largest extent
    assert 28 <= w <= 34 and 28 <= h <= 34
    loaded = dm.recordings("train")[0].load()
    assert loaded.events["x"].min() == 0 and loaded.events["y"].min() == 0
    dm.prepare_data()
    assert next(iter(dm.train_dataloader()))["clip"].shape == (2, 4, 2, 16, 16)


@pytest.fixture(scope="module")
def gesture_save_to(tmp_path_factory, shared_data: Path) -> Path:
    """tonic's DVSGesture layout: save_to/DVSGesture/ibmGesture{Train,Test}/user<NN>_<lighting>/<label>.npy, each an
    (N, 4) array of x, y, p, t in milliseconds, cut from real DVS128 recordings (128x128)."""
    src = read_events(shared_data / "dvs128_human_actions" / "alex_walking_for_10secs.aedat").events
    save_to = tmp_path_factory.mktemp("tonic_gesture")
    t0 = int(src["t"][0])
    piece = 0
    for split, users in (("ibmGestureTrain", ("user01_fluorescent", "user02_led", "user03_natural")),
                         ("ibmGestureTest", ("user24_fluorescent",))):
        for user in users:
            d = save_to / "DVSGesture" / split / user
            d.mkdir(parents=True)
            for label in range(11):
                lo = t0 + piece * 300_000
                ev = src[(src["t"] >= lo) & (src["t"] < lo + 300_000)]
                piece = (piece + 1) % 25  # 25 x 300 ms of the 8 s recording
                arr = np.stack([ev["x"], ev["y"], ev["p"], (ev["t"] - t0) // 1000], 1).astype(np.float64)
                np.save(d / f"{label}.npy", arr)
    return save_to


def test_dvs_gesture_npy_through_tonic(gesture_save_to: Path, tmp_path: Path) -> None:
    import tonic

    dm = TonicDataModule(dataset="tonic.datasets.DVSGesture", save_to=str(gesture_save_to), val_fraction=1 / 3,
                         cache_dir=str(tmp_path / "cache"), frames=SMALL, batch_size=4)
    assert dm.classes == tuple(tonic.datasets.DVSGesture.classes) and dm.sensor_size == (128, 128)
    counts = {s: len(dm.recordings(s)) for s in ("train", "val", "test")}
    assert counts == {"train": 22, "val": 11, "test": 11}
    assert sorted(r.label for r in dm.recordings("val")) == list(range(11))
    rec = next(r for r in dm.recordings("test") if r.label == 3)
    assert rec.name == "ibmGestureTest/user24_fluorescent/3"
    arr = np.load(gesture_save_to / "DVSGesture" / "ibmGestureTest" / "user24_fluorescent" / "3.npy")
    got = rec.load()
    np.testing.assert_array_equal(got.events["x"], arr[:, 0])
    np.testing.assert_array_equal(got.events["y"], arr[:, 1])
    np.testing.assert_array_equal(got.events["p"], arr[:, 2])
    np.testing.assert_array_equal(got.events["t"], arr[:, 3] * 1000)  # tonic's ms -> microseconds
    assert got.events.dtype.names == ("x", "y", "t", "p")
    dm.prepare_data()
    dm.setup("test")
    assert next(iter(dm.test_dataloader()))["clip"].shape[1:] == (5, 4, 2, 16, 16)  # 5 clips per recording


def test_missing_data_and_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"NMNIST: no data at .*NMNIST/Train.*Nothing is downloaded"):
        TonicDataModule(dataset="tonic.datasets.NMNIST", save_to=str(tmp_path)).prepare_data()
    with pytest.raises(ValueError, match="may not set"):
        TonicDataModule(dataset="tonic.datasets.NMNIST", dataset_args={"train": False})
    with pytest.raises(ValueError, match="not arguments of tonic.datasets.NMNIST"):
        TonicDataModule(dataset="tonic.datasets.NMNIST", dataset_args={"frist_saccade_only": True})
    with pytest.raises(ValueError, match="has no 'NOPE'"):
        TonicDataModule(dataset="tonic.datasets.NOPE")
    with pytest.raises(ValueError, match="import path"):
        TonicDataModule(dataset="NMNIST")


def test_samples_that_are_not_one_recording_are_clear_errors() -> None:
    ev = np.zeros(3, dtype=[("x", int), ("y", int), ("t", int), ("p", int)])
    ev["t"] = [1, 2, 3]
    with pytest.raises(EventFormatError, match="several recordings or streams"):
        tonic_events((ev, ev), (34, 34), "left/right")
    with pytest.raises(EventFormatError, match="several recordings or streams"):
        tonic_events({"left": ev, "right": ev}, (34, 34), "stereo")
    audio = np.zeros(3, dtype=[("x", int), ("t", int), ("p", int)])
    with pytest.raises(EventFormatError, match=r"lack field\(s\) \['y'\].*not audio"):
        tonic_events(audio, None, "SHD")
    far = ev.copy()
    far["x"][1] = 40
    with pytest.raises(EventFormatError, match="outside"):
        tonic_events(far, (34, 34), "outside")
    signed = ev.copy()
    signed["p"] = [-1, 1, -1]
    unsorted = signed[::-1]
    out = tonic_events(unsorted, (34, 34), "signed").events  # -1/1 polarity and reversed order
    assert out["p"].tolist() == [0, 1, 0] and out["t"].tolist() == [1, 2, 3]


def test_config_names_the_module() -> None:
    cfg = yaml.safe_load((ROOT / "configs" / "tonic.yaml").read_text())
    data = cfg["data"]
    assert data["class_path"] == "eventtransact.data.TonicDataModule"
    assert data["init_args"]["dataset"].startswith("tonic.datasets.")
    assert {"save_to", "dataset_args"} <= set(data["init_args"])
