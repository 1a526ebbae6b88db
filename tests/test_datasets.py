"""The real-data set modules (DVS Gesture, N-EPIC Kitchens, N-MNIST, any folder) and the decoded-events cache.

Fake DVS Gesture trees (tonic's layout and IBM's AEDAT 3.1 + labels CSV) and a fake N-EPIC voxel tree
(from the real MM-SADA label pickles) are written here; N-MNIST and the folder module run on the real
recordings in ../shared/data.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import shutil
import struct
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from eventtransact.commands import main as cli_main
from eventtransact.data import (
    DVSGestureDataModule,
    EventFolderDataModule,
    FrameSpec,
    NEPICKitchensDataModule,
    NMNISTDataModule,
    Recording,
)
from eventtransact.data import cache as cache_mod
from eventtransact.data.cache import (
    CACHE_DIRNAME,
    cached_loader,
    ensure_cached,
    fill_cache,
    is_cached,
    load_source,
    resolve_cache_dir,
)
from eventtransact.data.dvs_gesture import DVS_GESTURE_CLASSES, read_labels
from eventtransact.data.folder import seeded_split, split_counts, windows
from eventtransact.data.nepic_kitchens import (
    AUTHORS_CLASS_ORDER,
    NEPIC_CLASSES,
    VoxelClipDataset,
    parse_protocol,
    segment_voxels,
    window_indices,
)
from eventtransact.data.nmnist import nmnist_tree_from_list
from eventtransact.events import read_events

SMALL = FrameSpec(n_frames=4, spacing_us=100_000, rho_us=50_000, img_size=16)
HUMAN_CLASSES = ["walking", "standing_up", "clamp"]


def batch_of(dm, split: str = "train") -> dict:
    dm.setup("fit" if split != "test" else "test")
    loader = dm.train_dataloader() if split == "train" else dm.test_dataloader()
    return next(iter(loader))


# -- writers of fake data ----------------------------------------------------------------------


def write_aedat3(path: Path, x, y, t, p, chunk: int = 1000) -> Path:
    """A small AEDAT 3.1 file of polarity packets (the layout readers.read_aedat3 decodes)."""
    head = b"#!AER-DAT3.1\r\n#Format: RAW\r\n#Source 1: DVS128\r\n#!END-HEADER\r\n"
    body = bytearray()
    for a in range(0, len(t), chunk):
        sl = slice(a, a + chunk)
        n = len(t[sl])
        words = np.empty((n, 2), dtype="<u4")
        words[:, 0] = (np.asarray(x[sl], np.uint32) << 17) | (np.asarray(y[sl], np.uint32) << 2) | (
            np.asarray(p[sl], np.uint32) << 1) | 1
        words[:, 1] = np.asarray(t[sl], np.uint32)
        body += struct.pack("<hhiiiiii", 1, 1, 8, 4, 0, n, n, n) + words.tobytes()
    path.write_bytes(head + bytes(body))
    return path


def gesture_rows(rng: np.random.Generator) -> list[tuple[int, int, int]]:
    """12 labelled gestures like a real session: classes 1-11, class 8 twice, 1.5 s each."""
    classes = [1, 2, 3, 5, 4, 6, 7, 8, 8, 9, 10, 11]
    t = 1_000_000
    rows = []
    for c in classes:
        rows.append((c, t, t + 1_500_000))
        t += 1_500_000 + int(rng.integers(100_000, 400_000))
    return rows


def write_ibm_session(folder: Path, name: str, rows, rng: np.random.Generator, per: int = 200) -> None:
    ts = np.sort(np.concatenate([rng.integers(t0, t1, per) for _, t0, t1 in rows]))
    n = ts.shape[0]
    write_aedat3(folder / f"{name}.aedat", rng.integers(0, 128, n), rng.integers(0, 128, n), ts, rng.integers(0, 2, n))
    lines = ["class,startTime_usec,endTime_usec"] + [f"{c},{t0},{t1}" for c, t0, t1 in rows]
    (folder / f"{name}_labels.csv").write_text("\n".join(lines) + "\n")


SESSIONS = ["user01_natural", "user02_lab", "user21_led", "user24_natural", "user29_fluorescent_led"]


@pytest.fixture(scope="module")
def ibm_tree(tmp_path_factory, shared_data: Path) -> Path:
    root = tmp_path_factory.mktemp("ibm")
    folder = root / "DvsGesture"
    folder.mkdir()
    rng = np.random.default_rng(0)
    real = read_labels(shared_data / "dvs_gesture_labels" / "user01_natural_labels.csv")  # the real file's rows
    for name in SESSIONS:
        write_ibm_session(folder, name, real if name == "user01_natural" else gesture_rows(rng), rng)
    return root


@pytest.fixture(scope="module")
def tonic_tree(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tonic") / "DVSGesture"
    rng = np.random.default_rng(1)
    for split, sessions in (("ibmGestureTrain", SESSIONS[:3]), ("ibmGestureTest", SESSIONS[3:])):
        for sess in sessions:
            d = root / split / sess
            d.mkdir(parents=True)
            for label in range(11):
                n = 400
                t_ms = np.sort(rng.integers(5_000, 7_000, n)).astype(np.float32)  # ms, not starting at 0
                arr = np.stack([rng.integers(0, 128, n), rng.integers(0, 128, n), rng.integers(0, 2, n), t_ms], 1)
                np.save(d / f"{label}.npy", arr.astype(np.float32))
    return root.parent


# -- DVS Gesture -------------------------------------------------------------------------------


def test_dvs_ibm_layout_protocols_and_subject_split(ibm_tree: Path, tmp_path: Path) -> None:
    dm11 = DVSGestureDataModule(root=str(ibm_tree), num_classes=11, cache_dir=str(tmp_path), frames=SMALL)
    dm10 = DVSGestureDataModule(root=str(ibm_tree), num_classes=10, cache_dir=str(tmp_path), frames=SMALL)
    assert dm11.classes == DVS_GESTURE_CLASSES and dm10.classes == DVS_GESTURE_CLASSES[:10]
    assert dm11.classes[0] == "hand_clapping" and dm11.classes[-1] == "other_gestures"
    counts = {s: len(dm11.recordings(s)) for s in ("train", "val", "test")}
    assert counts == {"train": 24, "val": 12, "test": 24}  # 12 gestures per session (class 8 twice)
    assert {s: len(dm10.recordings(s)) for s in counts} == {"train": 22, "val": 11, "test": 22}
    assert 10 not in {r.label for s in counts for r in dm10.recordings(s)}
    assert {r.label for r in dm11.recordings("test")} == set(range(11))
    assert dm11.subjects("train") == [1, 2] and dm11.subjects("val") == [21] and dm11.subjects("test") == [24, 29]
    assert dm11.found_layout == "ibm"
    # each gesture is its labelled time range of one decode of the session
    real = read_labels(ibm_tree / "DvsGesture" / "user01_natural_labels.csv")
    user01 = [r for r in dm11.recordings("train") if r.name.startswith("user01_natural/")]
    assert [r.t_range for r in user01] == [(t0, t1) for _, t0, t1 in real]
    assert [r.label for r in user01] == [c - 1 for c, _, _ in real]
    report = fill_cache([r for s in counts for r in dm11.recordings(s)], progress=False)
    assert report.sources == len(SESSIONS) and report.not_cacheable == 0
    b = batch_of(dm11)
    assert b["clip"].shape == (8, 4, 2, 16, 16) and torch.isfinite(b["clip"]).all()
    lo, hi = user01[0].t_range
    assert all(lo <= c < hi for c in dm11.datasets["train"][(0, 0)]["centers_us"].tolist())


def test_dvs_first_ms_crop_and_trial_lists(ibm_tree: Path, tmp_path: Path) -> None:
    dm = DVSGestureDataModule(root=str(ibm_tree), train_first_ms=500, val_subjects=(), cache_dir=str(tmp_path))
    train = dm.recordings("train")
    assert all(r.t_range[1] - r.t_range[0] == 500_000 for r in train)
    with pytest.warns(UserWarning, match="no validation split"):
        val = dm.recordings("val")
    assert [r.name for r in val] == [r.name for r in train]  # validation on training subjects, never test
    assert all(r.t_range[1] - r.t_range[0] == 1_500_000 for r in dm.recordings("test"))  # test not cropped
    lists = tmp_path / "lists" / "DvsGesture"
    shutil.copytree(ibm_tree / "DvsGesture", lists)
    (lists / "trials_to_train.txt").write_text("user01_natural.aedat\nuser24_natural.aedat\n")
    (lists / "trials_to_test.txt").write_text("user02_lab.aedat\n")
    dm = DVSGestureDataModule(root=str(lists.parent), val_subjects=(), cache_dir=None)
    assert dm.subjects("train") == [1, 24] and dm.subjects("test") == [2]


def test_dvs_tonic_layout(tonic_tree: Path, tmp_path: Path) -> None:
    dm = DVSGestureDataModule(root=str(tonic_tree), num_classes=10, train_first_ms=300, val_subjects=(2,),
                              cache_dir=str(tmp_path), frames=SMALL)
    assert dm.subjects("train") == [1, 21] and dm.subjects("val") == [2] and dm.subjects("test") == [24, 29]
    assert len(dm.recordings("train")) == 20 and len(dm.recordings("test")) == 20  # 10 classes x 2 sessions
    assert dm.found_layout == "tonic" and dm.data_dir == tonic_tree / "DVSGesture"
    rec = dm.recordings("train")[0]
    s = rec.load()
    assert s.duration_us <= 300_000 and s.t_start >= 5_000_000  # first 300 ms of a gesture at 5 s (ms -> us)
    assert len(dm.recordings("test")[0].load()) == 400  # test not cropped
    assert fill_cache(dm.recordings("train"), progress=False).not_cacheable == 0  # the crop wraps a cached loader
    assert pickle.loads(pickle.dumps(rec)).load().events.shape == s.events.shape
    dm.prepare_data()
    assert next(iter(dm.train_dataloader()))["clip"].shape[1:] == (4, 2, 16, 16)


def test_dvs_missing_data_and_bad_options(tmp_path: Path) -> None:
    dm = DVSGestureDataModule(root=str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError) as err:
        dm.prepare_data()
    msg = str(err.value)
    assert str(tmp_path / "nowhere") in msg and "ibmGestureTrain" in msg and ".aedat" in msg
    assert "research.ibm.com/interactive/dvsgesture" in msg and "tonic" in msg
    with pytest.raises(ValueError, match="training subjects"):
        DVSGestureDataModule(val_subjects=(23, 24))
    with pytest.raises(ValueError, match="num_classes"):
        DVSGestureDataModule(num_classes=12)


# -- N-EPIC Kitchens ---------------------------------------------------------------------------


def voxel(i: int, shape=(3, 16, 16)) -> np.ndarray:
    """Voxel file ``i``: bin 0 holds i + 1, bin 1 holds -(i + 1), bin 2 is empty."""
    g = np.zeros(shape, np.float32)
    g[0], g[1] = i + 1, -(i + 1)
    return g


@pytest.fixture(scope="module")
def nepic_tree(tmp_path_factory, shared_data: Path) -> Path:
    ann = shared_data / "n_epic_kitchens_annotations"
    root = tmp_path_factory.mktemp("nepic")
    picked = {}
    for name in ("D1_train", "D1_test", "D2_test", "D3_test"):
        df = pd.read_pickle(ann / f"{name}.pkl")
        df = df[df["stop_frame"] < 1500]
        n = 8 if name == "D1_train" else 3
        df = df.groupby("video_id").head(3).head(n) if name == "D1_train" else df.head(n)
        df.to_pickle(root / f"{name}.pkl")
        picked[name] = df
    for df in picked.values():
        for video, g in df.groupby("video_id"):
            d = root / "voxels_xy_3" / video
            d.mkdir(parents=True, exist_ok=True)
            for i in range(int(g["stop_frame"].max()) // 6 + 3):
                np.save(d / f"event_{i:010d}.npy", voxel(i))
    return root


def test_nepic_mapping_protocols_and_classes(nepic_tree: Path, shared_data: Path) -> None:
    assert segment_voxels(245, 350, 6) == (40, 59) and segment_voxels(1, 6, 6) == (0, 1)
    assert parse_protocol("D1") == ("D1", "D1") and parse_protocol("D1->D3") == ("D1", "D3")
    # the class order is MM-SADA's verb_class: each class's name is among the verbs it labels
    verbs: dict[int, set] = {}
    for f in (shared_data / "n_epic_kitchens_annotations").glob("D*_*.pkl"):
        for c, v in pd.read_pickle(f)[["verb_class", "verb"]].itertuples(index=False):
            verbs.setdefault(int(c), set()).add(v)
    assert all(NEPIC_CLASSES[c] in verbs[c] for c in range(8))
    assert set(AUTHORS_CLASS_ORDER) == set(NEPIC_CLASSES) and AUTHORS_CLASS_ORDER != NEPIC_CLASSES
    train = pd.read_pickle(nepic_tree / "D1_train.pkl")
    for protocol, target in (("D1", "D1"), ("D1->D2", "D2"), ("D1->D3", "D3")):
        dm = NEPICKitchensDataModule(root=str(nepic_tree), protocol=protocol, val_fraction=0.34)
        dm.prepare_data()
        test = pd.read_pickle(nepic_tree / f"{target}_test.pkl")
        segs = dm.segments("test")
        assert [int(s.name.split("/")[-1].split("_")[0]) for s in segs] == test["uid"].tolist()
        for seg, row in zip(segs, test.itertuples(), strict=True):
            assert (seg.first, seg.stop) == segment_voxels(row.start_frame, row.stop_frame, 6)
            assert Path(seg.folder).name == row.video_id and seg.label == row.verb_class
        vids = {s: {Path(g.folder).name for g in dm.segments(s)} for s in ("train", "val")}
        assert vids["train"] and vids["val"] and not vids["train"] & vids["val"]  # validation by video
        assert vids["train"] | vids["val"] == set(train["video_id"])
    dm.setup("test")  # the voxel grids' size is read in setup (prepare_data assigns nothing)
    assert dm.sensor_size == (16, 16) and dm.in_chans == 3 and dm.num_classes == 8
    with pytest.raises(ValueError, match="in_chans"):
        NEPICKitchensDataModule(root=str(nepic_tree), frames=FrameSpec(in_chans=2))
    with pytest.raises(FileNotFoundError, match="voxels_xy_3"):
        NEPICKitchensDataModule(root=str(nepic_tree / "missing")).prepare_data()


def test_signed_active_mean_normalisation() -> None:
    from eventtransact.data.nepic_kitchens import normalize_voxels

    v = np.zeros((2, 3, 4, 4), dtype=np.float32)
    v[0, 0, 1, 1], v[0, 2, 2, 2] = 2.0, -4.0  # mean non-zero |v| is 3
    v[1] = 5 * v[0]
    out = normalize_voxels(v.copy(), "active_mean")
    assert out[0, 0, 1, 1] == pytest.approx(np.log1p(2 / 3)) and out[0, 2, 2, 2] == pytest.approx(-np.log1p(4 / 3))
    np.testing.assert_allclose(out[1], out[0], atol=1e-6)


def test_nepic_refuses_event_count_options() -> None:
    from dataclasses import replace as dc_replace

    from eventtransact.data.nepic_kitchens import VOXEL_FRAMES, voxel_steps

    for bad in (dc_replace(VOXEL_FRAMES, max_events=100), dc_replace(VOXEL_FRAMES, time_bins=2, in_chans=2)):
        with pytest.raises(ValueError, match="N-EPIC frames are sums of voxel grids"):
            voxel_steps(bad, 100_000.0, None, None)
        with pytest.raises(ValueError, match="N-EPIC frames are sums of voxel grids"):
            VoxelClipDataset([], (1, 8, 8), bad, train=False)


def test_nepic_voxel_clips(nepic_tree: Path) -> None:
    spec = FrameSpec(n_frames=4, img_size=16, in_chans=3, normalize="none")
    dm = NEPICKitchensDataModule(root=str(nepic_tree), frames=spec, batch_size=2, test_clips=2, val_fraction=0.34)
    seg = max(dm.segments("test"), key=lambda s: s.stop - s.first)
    ds = VoxelClipDataset([seg], dm.grid_shape, spec, train=False, n_clips=2)
    item = ds[0]
    clip = item["clip"]  # (2, 4, 3, 16, 16): frame = the one voxel file at its centre
    assert clip.shape == (2, 4, 3, 16, 16)
    idx = window_indices(item["centers"].numpy(), 1)[..., 0]
    assert (idx >= seg.first).all() and (idx < seg.stop).all()
    torch.testing.assert_close(clip[:, :, 0, 0, 0], torch.from_numpy(idx + 1.0).float())
    assert (clip[:, :, 2] == 0).all()
    # the twin: sums of k consecutive grids at the same centres, some active voxels dropped
    from eventtransact.data.transforms import EventAugment

    twin = EventAugment(rho_prob=1.0, rho_scale=(3.0, 3.0), drop_prob=1.0, drop_fraction=(0.3, 0.3))
    ds = VoxelClipDataset([seg], dm.grid_shape, spec, train=True, rho=1, twin=twin, voxel_us=dm.voxel_us)
    item = ds[(0, 0)]
    c = window_indices(item["centers"].numpy(), 3)  # (4, 3)
    kept = item["twin"][:, 0]  # (4, 16, 16)
    full = torch.from_numpy((c + 1.0).sum(1)).float()
    assert (kept.amax((1, 2)) <= full + 1e-4).all() and 0.2 < item["twin_dropped"] < 0.4
    assert item["twin_rho_us"] == pytest.approx(3 * dm.voxel_us) and item["clip_rho_us"] == pytest.approx(dm.voxel_us)
    assert item["clip_dropped"] == 0.0
    b = batch_of(dm)
    assert b["clip"].shape == (2, 4, 3, 16, 16) and b["twin"].shape == b["clip"].shape
    assert batch_of(dm, "test")["clip"].shape == (2, 2, 4, 3, 16, 16)


def test_nepic_honours_the_data_module_contract(nepic_tree: Path) -> None:
    from eventtransact.data.splits import SplitWarning

    spec = FrameSpec(n_frames=4, img_size=16, in_chans=3)
    dm = NEPICKitchensDataModule(root=str(nepic_tree), frames=spec, val_fraction=0.0, batch_size=2, balanced=True)
    assert (dm.frames.spacing_us, dm.frames.rho_us) == (dm.voxel_us, dm.voxel_us)  # the frames state what is used
    test = dm.recordings("test")
    assert [(r.name, r.label) for r in test] == [(s.name, s.label) for s in dm.segments("test")]
    assert test[0].load().segment == dm.segments("test")[0]
    with pytest.warns(SplitWarning, match="validating on the training recordings"):
        val = dm.recordings("val")  # no validation videos: the training segments, never the test set
    assert [r.name for r in val] == [r.name for r in dm.recordings("train")]
    report = fill_cache(test, progress=False)  # the cache command's path: counted, not decoded
    assert report.not_cacheable == len(test) and report.sources == 0
    dm.setup("test")
    assert [r.name for r in dm.datasets["test"].recordings] == [r.name for r in test]
    assert batch_of(dm)["clip"].shape == (2, 4, 3, 16, 16)  # balanced sampling reads the labels of ds.recordings
    # spacing and window from the frames when the voxel counts are left out
    two = FrameSpec(n_frames=4, img_size=16, in_chans=3, spacing_us=2 * dm.voxel_us, rho_us=3 * dm.voxel_us)
    dm2 = NEPICKitchensDataModule(root=str(nepic_tree), frames=two, spacing_voxels=None, rho_voxels=None)
    assert (dm2.spacing_voxels, dm2.rho_voxels) == (2, 3)
    with pytest.raises(ValueError, match="whole number of voxel files"):
        NEPICKitchensDataModule(root=str(nepic_tree), frames=replace(two, rho_us=1.5 * dm.voxel_us), rho_voxels=None)


# -- N-MNIST -----------------------------------------------------------------------------------


def test_nmnist_tree_laid_out_again_in_place(tmp_path: Path) -> None:
    """A second layout of the same tree (two studies starting at once) keeps every link and leaves no temporary files;
    a link to another file is replaced, copies overwrite."""
    src = tmp_path / "flat"
    src.mkdir()
    for i in (1, 2, 3):
        (src / f"{i}.bs2").write_bytes(bytes([i]) * 5)
    (src / "labels.txt").write_text("# id digit\n1 0\n2 1\n3 1\n")
    dest = tmp_path / "tree"
    for _ in range(2):
        nmnist_tree_from_list(src, src / "labels.txt", dest, "Train")
    links = sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file() or p.is_symlink())
    assert links == ["Train/0/1.bin", "Train/1/2.bin", "Train/1/3.bin"]
    assert (dest / "Train/1/3.bin").resolve() == (src / "3.bs2").resolve()
    (dest / "Train/1/3.bin").unlink()
    (dest / "Train/1/3.bin").symlink_to(src / "1.bs2")  # a stale link from another layout
    nmnist_tree_from_list(src, src / "labels.txt", dest, "Train")
    assert (dest / "Train/1/3.bin").resolve() == (src / "3.bs2").resolve()
    nmnist_tree_from_list(src, src / "labels.txt", dest, "Train", symlink=False)
    assert not (dest / "Train/1/3.bin").is_symlink() and (dest / "Train/1/3.bin").read_bytes() == bytes([3]) * 5


def test_nmnist_tree_split_and_batch(shared_data: Path, tmp_path: Path) -> None:
    src = shared_data / "nmnist_small"
    root = nmnist_tree_from_list(src, src / "train1K.txt", tmp_path / "N-MNIST", "Train", ids=list(range(1, 61)))
    nmnist_tree_from_list(src, src / "train1K.txt", root, "Test", ids=list(range(901, 931)))
    dm = NMNISTDataModule(root=str(root), val_fraction=0.2, cache_dir=str(tmp_path / "cache"), frames=SMALL,
                          batch_size=4)
    files = {s: dm.split_files(s) for s in ("train", "val", "test")}
    assert len(files["train"]) + len(files["val"]) == 60 and len(files["test"]) == 30
    assert not set(files["train"]) & set(files["val"])
    labels = dict(ln.split() for ln in (src / "train1K.txt").read_text().splitlines()[1:])
    for r in dm.recordings("train"):
        digit, sample = r.name.split("/")
        assert labels[sample] == digit == dm.classes[r.label]
    again = NMNISTDataModule(root=str(root), val_fraction=0.2, cache_dir=None)
    assert again.split_files("val") == files["val"]  # the split is seeded
    few = NMNISTDataModule(root=str(root), val_fraction=0.0, limit_per_class=2, cache_dir=None)
    assert len(few.split_files("train")) <= 20 and set(few.split_files("train")) <= set(files["train"] + files["val"])
    dm.prepare_data()
    b = batch_of(dm)
    assert b["clip"].shape == (4, 4, 2, 16, 16) and float(b["clip"].sum()) > 0 and dm.sensor_size == (34, 34)
    with pytest.raises(FileNotFoundError) as err:
        NMNISTDataModule(root=str(tmp_path / "none")).prepare_data()
    assert str(tmp_path / "none" / "Train") in str(err.value) and "garrickorchard.com" in str(err.value)


# -- any folder --------------------------------------------------------------------------------


def human(shared_data: Path, tmp_path: Path, **kw) -> EventFolderDataModule:
    kw.setdefault("classes", HUMAN_CLASSES)
    return EventFolderDataModule(root=str(shared_data / "dvs128_human_actions"), class_from="filename",
                                 cache_dir=str(tmp_path / "cache"), frames=SMALL, **kw)


def test_folder_by_filename_windows_split_by_recording(shared_data: Path, tmp_path: Path) -> None:
    dm = human(shared_data, tmp_path, sample_length_ms=2000, sample_stride_ms=1000, val_fraction=0.25,
               test_fraction=0.25)
    files = {s: dm.split_files(s) for s in ("train", "val", "test")}
    assert sorted(sum(files.values(), [])) == sorted(p.name for p in (shared_data / "dvs128_human_actions").glob("*.aedat"))
    assert len(set(sum(files.values(), []))) == 8  # no recording in two splits
    for split in ("train", "val", "test"):
        recs = dm.recordings(split)
        assert {r.name.split("@")[0] for r in recs} == set(files[split])  # windows stay in their recording's split
        assert all(r.t_range[1] - r.t_range[0] == 2_000_000 for r in recs)
    walk = [r for r in dm.recordings("train") + dm.recordings("test") if r.name.startswith("alex_walking_again")]
    assert len(walk) == 5 and walk[1].t_range[0] - walk[0].t_range[0] == 1_000_000  # 6.89 s -> 5 windows of 2 s
    assert {dm.classes[r.label] for r in dm.recordings("train")} == set(HUMAN_CLASSES)
    assert dm.sensor_size == (128, 128)
    b = batch_of(dm)
    assert b["clip"].shape == (8, 4, 2, 16, 16) and b["twin"].shape == b["clip"].shape


def test_folder_test_all_class_folders_and_checkpoint_names(shared_data: Path, tmp_path: Path) -> None:
    dm = human(shared_data, tmp_path, test_all=True)
    assert dm.split_files("train") == [] and len(dm.recordings("test")) == 8
    tree = tmp_path / "tree"
    for f in (shared_data / "dvs128_human_actions").glob("*.aedat"):
        cls = next(c for c in HUMAN_CLASSES if c in f.name)
        (tree / cls).mkdir(parents=True, exist_ok=True)
        (tree / cls / f.name).symlink_to(f)
    (tree / CACHE_DIRNAME).mkdir()
    np.save(tree / CACHE_DIRNAME / "ignored.npy", np.zeros(3))  # the cache folder is never scanned
    by_folder = EventFolderDataModule(root=str(tree), cache_dir="auto", test_all=True)
    assert by_folder.classes == ("clamp", "standing_up", "walking")  # sorted folder names
    assert tree not in by_folder.cache_dir.parents  # auto: the user cache folder, never inside the data set
    # a checkpoint trained with the classes in another order: labels follow the checkpoint's names
    by_folder.load_state_dict({"classes": HUMAN_CLASSES})
    recs = by_folder.recordings("test")
    assert all(HUMAN_CLASSES[r.label] in r.name for r in recs)
    with pytest.raises(ValueError, match="trained on classes"):
        by_folder.load_state_dict({"classes": ["walking", "running", "clamp"]})
    with pytest.raises(ValueError, match=r"\['walking'\]"):
        EventFolderDataModule(root=str(tree), classes=["clamp", "standing_up"], cache_dir=None).recordings("test")
    # explicit split lists, by relative path
    dm = EventFolderDataModule(root=str(tree), cache_dir=str(tmp_path / "cache"),
                               test_list=["walking/alex_walking_again.aedat"], val_list=[])
    assert dm.split_files("test") == ["walking/alex_walking_again.aedat"] and len(dm.split_files("train")) == 7
    with pytest.raises(ValueError, match="both"):
        EventFolderDataModule(root=str(tree), train_list=["walking/alex_walking_again.aedat"],
                              test_list=["walking/alex_walking_again.aedat"]).split_files("train")


def test_folder_sensor_mismatch_and_missing(shared_data: Path, tmp_path: Path) -> None:
    root = tmp_path / "mixed"
    (root / "a").mkdir(parents=True)
    (root / "b").mkdir()
    dvs = shared_data / "dvs128_human_actions" / "alex_walking_again.aedat"
    (root / "a" / "dvs.aedat").symlink_to(dvs)
    (root / "b" / "atis.bin").symlink_to(shared_data / "nmnist_small" / "1.bs2")
    dm = EventFolderDataModule(root=str(root), cache_dir=str(tmp_path / "cache"))
    with pytest.raises(ValueError, match="sensor size mismatch") as err:
        dm.recordings("train")
    assert "dvs.aedat" in str(err.value) and "atis.bin" in str(err.value)
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "gone")):
        EventFolderDataModule(root=str(tmp_path / "gone")).prepare_data()


def test_split_helpers() -> None:
    # training first, then validation (every class with 2 recordings reaches it), then test
    assert split_counts(2, 0.25, 0.25) == (1, 1, 0) and split_counts(4, 0.25, 0.25) == (2, 1, 1)
    assert split_counts(3, 0.1, 0.1) == (1, 1, 1) and split_counts(20, 0.1, 0.0) == (18, 2, 0)
    assert split_counts(1, 0.5, 0.5) == (1, 0, 0)
    s = seeded_split({"a": list(range(10)), "b": list(range(10, 15))}, 0.2, 0.2, 0)
    assert sorted(s["train"] + s["val"] + s["test"]) == list(range(15)) and len(s["val"]) == 3
    assert windows(0, 6_890_000, 2_000_000, 1_000_000)[-1] == (4_000_000, 6_000_000)
    assert windows(10, 500, 2_000_000, 1_000_000) == [(10, 500)]


# -- the decoded-events cache ------------------------------------------------------------------


def test_cache_hit_invalidation_and_pickling(shared_data: Path, tmp_path: Path, monkeypatch) -> None:
    src = tmp_path / "rec.bin"
    shutil.copyfile(shared_data / "nmnist_small" / "7.bs2", src)
    folder = tmp_path / "cache"
    first = ensure_cached(src, folder)
    assert first.decoded and is_cached(src, folder)
    again = ensure_cached(src, folder)
    assert not again.decoded and again.events_path == first.events_path
    stream = load_source(str(src), str(folder))
    assert not stream.events.flags.writeable and stream.sensor_size == (34, 34)  # read, checked, read-only
    np.testing.assert_array_equal(stream.events, read_events(src).events)
    # a new modification time, then a new size: new entries, the stale one removed
    st = src.stat()
    os.utime(src, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert not is_cached(src, folder)
    touched = ensure_cached(src, folder)
    assert touched.decoded and touched.events_path != first.events_path and not first.events_path.exists()
    with open(src, "ab") as f:
        f.write(bytes([1, 2, 0xFF, 0xFF, 0xFF]))  # one more event (x=1, y=2, ON, t = 2**23 - 1 us)
    grown = ensure_cached(src, folder)
    assert grown.decoded and grown.info["n_events"] == touched.info["n_events"] + 1
    monkeypatch.setattr(cache_mod, "READER_VERSION", cache_mod.READER_VERSION + 1)
    assert not is_cached(src, folder)  # a new reader version invalidates
    monkeypatch.undo()
    assert sorted(p.suffix for p in folder.iterdir()) == [".json", ".npy"]  # no temporary files left
    # a Recording with a cached loader pickles (DataLoader workers) and loads the same events
    rec = Recording(cached_loader(src, folder), 3, "rec")
    back = pickle.loads(pickle.dumps(rec))
    np.testing.assert_array_equal(back.load().events, read_events(src).events)
    assert len(load_source(str(src), None)) == grown.info["n_events"]  # cache off: decoded directly


def _fill(paths: list[str], folder: str) -> None:
    for p in paths:
        ensure_cached(p, folder)


def test_synthetic_recordings_are_cache_entries(tmp_path: Path) -> None:
    from eventtransact.data import SyntheticGesturesDataModule
    from eventtransact.data.cache import CacheWarning, cache_activity

    dm = SyntheticGesturesDataModule(root=str(tmp_path), train_per_class=1, val_per_class=1, test_per_class=1,
                                     sensor_size=(32, 32), duration_us=300_000)
    with cache_activity(progress=False) as activity:
        dm.prepare_data()
        again = fill_cache(dm.recordings("train"), progress=False)
    assert activity.decoded == 21  # counted in the block
    assert not any(isinstance(v, list) for k, v in vars(cache_mod).items() if k.startswith("_") and k.isupper())
    assert (again.decoded, again.cached, again.not_cacheable) == (0, 7, 0)
    rec = dm.recordings("test")[2]
    stream = rec.load()
    assert Path(stream.source).parent == dm.cache_dir and Path(stream.source).with_suffix(".json").is_file()
    assert stream.events.base is not None or isinstance(stream.events, np.memmap)  # memory-mapped
    Path(stream.source).write_bytes(b"")  # damaged: generated again, the same events
    with pytest.warns(CacheWarning, match="damaged cache entry"):
        regenerated = rec.load()
    np.testing.assert_array_equal(regenerated.events, pickle.loads(pickle.dumps(rec.load))().events)
    assert len(regenerated) == stream.meta["n_events"]


def test_cache_concurrent_fillers(shared_data: Path, tmp_path: Path) -> None:
    paths = [str(shared_data / "nmnist_small" / f"{i}.bs2") for i in range(1, 7)]
    folder = str(tmp_path / "cache")
    ctx = multiprocessing.get_context("fork")
    procs = [ctx.Process(target=_fill, args=(paths[::step], folder)) for step in (1, -1)]
    threads = [threading.Thread(target=_fill, args=(paths, folder)) for _ in range(2)]
    for w in procs + threads:
        w.start()
    for w in procs + threads:
        w.join(60)
    assert all(p.exitcode == 0 for p in procs)
    names = sorted(os.listdir(folder))
    assert len(names) == 2 * len(paths) and not [n for n in names if n.endswith(".tmp")]
    for p in paths:
        np.testing.assert_array_equal(load_source(p, folder).events, read_events(p).events)


def test_cache_dir_resolution_and_command(shared_data: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert resolve_cache_dir(None, tmp_path) is None
    assert resolve_cache_dir("auto", tmp_path) == tmp_path / "xdg" / "eventtransact" / "events"  # even if writable
    ro = shared_data / "dvs128_human_actions"
    assert resolve_cache_dir("auto", ro) == tmp_path / "xdg" / "eventtransact" / "events"
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(
        "trainer: {max_epochs: 1}\nmodel: {alpha: 1.0}\n"
        "data:\n  class_path: eventtransact.data.EventFolderDataModule\n  init_args:\n"
        f"    root: {tmp_path / 'elsewhere'}\n    class_from: filename\n    classes: [walking, standing_up, clamp]\n"
        "    cache_dir: auto\n"
    )
    rc = cli_main(["cache", "--config", str(cfg), "--data.root", str(ro), "--data.cache_dir", str(tmp_path / "c"),
                   "--no-progress"])
    out = capsys.readouterr().out
    assert rc == 0 and f"cache folder: {tmp_path / 'c'}" in out and "8 files decoded now" in out
    assert "EventFolderDataModule train:" in out and "EventFolderDataModule test:" in out
    assert cli_main(["cache", "--config", str(cfg)]) == 2  # the configured root does not exist: a user error
    assert "no data at" in capsys.readouterr().err


# -- Lightning's rule: prepare_data assigns no state -------------------------------------------


def _state(dm) -> dict[str, str]:
    return {k: repr(v) for k, v in vars(dm).items() if k != "_hparams_initial"}


def _check_prepare_assigns_nothing(dm) -> None:
    before = _state(dm)
    dm.prepare_data()
    assert _state(dm) == before  # Lightning runs prepare_data on one process only
    dm.setup("fit")  # setup builds what prepare_data checked
    assert dm.datasets["train"] is not None


def test_prepare_data_assigns_nothing_folder_nmnist_synthetic(shared_data: Path, tmp_path: Path) -> None:
    from eventtransact.data import EventFolderDataModule, SyntheticGesturesDataModule

    src = shared_data / "nmnist_small"
    root = nmnist_tree_from_list(src, src / "train1K.txt", tmp_path / "N-MNIST", "Train", ids=list(range(1, 41)))
    nmnist_tree_from_list(src, src / "train1K.txt", root, "Test", ids=list(range(901, 921)))
    _check_prepare_assigns_nothing(NMNISTDataModule(root=str(root), val_fraction=0.3, frames=SMALL,
                                                    cache_dir=str(tmp_path / "c1")))
    _check_prepare_assigns_nothing(EventFolderDataModule(root=str(root / "Train"), val_fraction=0.3, frames=SMALL,
                                                         sensor_size=(34, 34), cache_dir=str(tmp_path / "c2")))
    _check_prepare_assigns_nothing(EventFolderDataModule(root=str(root / "Train"), val_fraction=0.3, frames=SMALL,
                                                         cache_dir=str(tmp_path / "c2")))
    _check_prepare_assigns_nothing(SyntheticGesturesDataModule(root=str(tmp_path / "syn"), train_per_class=1,
                                                               val_per_class=1, test_per_class=1, sensor_size=(32, 32),
                                                               duration_us=300_000, frames=SMALL))


def test_prepare_data_assigns_nothing_dvs_gesture_nepic(ibm_tree: Path, nepic_tree: Path, tmp_path: Path) -> None:
    _check_prepare_assigns_nothing(DVSGestureDataModule(root=str(ibm_tree), cache_dir=str(tmp_path), frames=SMALL))
    _check_prepare_assigns_nothing(NEPICKitchensDataModule(root=str(nepic_tree), val_fraction=0.34))
