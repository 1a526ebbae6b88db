"""IBM DVS128 Gesture (Amir et al. 2017): 11 hand and arm gestures, 29 subjects, 5 lighting conditions.

Two on-disk layouts are read (nothing is downloaded here; ``eventtransact download dvs-gesture --root PATH`` fetches tonic's):

* tonic's ``DVSGesture``: ``ibmGestureTrain/`` and ``ibmGestureTest/`` (under ``root`` or
  ``root/DVSGesture``), one folder ``userNN_<lighting>`` per recording session holding one ``<label>.npy``
  per gesture (label 0-10; an (N, 4) array x, y, p, t in ms). tonic's own class insists on downloading
  when fewer than 100 files are present, so the layout is read here with :func:`read_events`.
  tonic stores one file per label and session, so a gesture repeated in a session keeps one copy:
  1077 train / 264 test recordings, where the IBM release cut by its labels gives 1176 / 288.
* the IBM release: ``userNN_<lighting>.aedat`` (AEDAT 3.1) with ``userNN_<lighting>_labels.csv``
  (``class,startTime_usec,endTime_usec``, classes 1-11) under ``root`` or ``root/DvsGesture``, and
  ``trials_to_train.txt`` / ``trials_to_test.txt`` when present (else subjects 1-23 train, 24-29 test).
  Each session is decoded once (through the event cache) and cut into its gestures with
  :attr:`Recording.t_range`.

Protocols: ``num_classes: 11`` (all) and ``num_classes: 10`` (class 11, "other gestures", removed from
train and test). The classes are handedness-specific (left vs right hand wave, arm rotations), so no
horizontal flips.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from eventtransact.data.base import EventDataModule
from eventtransact.data.cache import AUTO, cached_loader, fill_cache, resolve_cache_dir
from eventtransact.data.dataset import Recording
from eventtransact.data.splits import data_not_found, val_fallback
from eventtransact.events import EventStream

#: The 11 classes in IBM's label order (label file class k is index k - 1), as tonic's ``classes``.
DVS_GESTURE_CLASSES = (
    "hand_clapping",
    "right_hand_wave",
    "left_hand_wave",
    "right_arm_clockwise",
    "right_arm_counter_clockwise",
    "left_arm_clockwise",
    "left_arm_counter_clockwise",
    "arm_roll",
    "air_drums",
    "air_guitar",
    "other_gestures",
)
TRAIN_SUBJECTS = tuple(range(1, 24))
TEST_SUBJECTS = tuple(range(24, 30))
LAYOUTS = ("auto", "tonic", "ibm")
PUBLISHED = (
    "https://research.ibm.com/interactive/dvsgesture/ (IBM release, DvsGesture.tar.gz) and as tonic's "
    "DVSGesture mirror (ibmGestureTrain.tar.gz / ibmGestureTest.tar.gz, https://figshare.com/ndownloader/files/"
    "38022171 and .../38020584)"
)
EXPECTED = (
    "  tonic:  root[/DVSGesture]/ibmGestureTrain/userNN_<lighting>/<label>.npy  (and ibmGestureTest/)\n"
    "  IBM:    root[/DvsGesture]/userNN_<lighting>.aedat + userNN_<lighting>_labels.csv "
    "[+ trials_to_train.txt, trials_to_test.txt]"
)
_SESSION = re.compile(r"^user(\d+)_(.+)$")
_TONIC_FILE = re.compile(r"^(\d+)(?:[_-].*)?$")


@dataclass(frozen=True)
class Gesture:
    """One labelled gesture: its file, session, 0-based label and (IBM layout) time range in us."""

    path: str
    subject: int
    lighting: str
    label: int
    name: str
    t_range: tuple[int, int] | None = None


def first_ms(load, ms: float) -> EventStream:
    """The first ``ms`` milliseconds of what ``load()`` returns (a view; picklable with ``partial``)."""
    stream = load()
    t = stream.events["t"]
    cut = int(np.searchsorted(t, stream.t_start + ms * 1000.0, side="left")) if len(stream) else 0
    return EventStream(stream.events[:cut], stream.sensor_size, stream.source, stream.meta)


def _session(name: str, where: Path) -> tuple[int, str]:
    m = _SESSION.match(name)
    if not m:
        raise ValueError(f"{where}: {name!r} is not a DVS Gesture session name (expected userNN_<lighting>)")
    return int(m.group(1)), m.group(2)


def read_labels(path: Path) -> list[tuple[int, int, int]]:
    """``(class 1-11, start_us, end_us)`` rows of an IBM ``*_labels.csv``; errors name the file and row."""
    rows = []
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = [h.strip() for h in next(reader, [])]
        if header[:3] != ["class", "startTime_usec", "endTime_usec"]:
            raise ValueError(f"{path}: expected the header class,startTime_usec,endTime_usec, got {header}")
        for i, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip():
                continue
            try:
                c, t0, t1 = (int(float(v)) for v in row[:3])
            except ValueError as err:
                raise ValueError(f"{path}: line {i} {row} is not three integers") from err
            if not 1 <= c <= 11:
                raise ValueError(f"{path}: line {i} has class {c}, expected 1-11")
            if t1 <= t0:
                raise ValueError(f"{path}: line {i} ends ({t1} us) before it starts ({t0} us)")
            rows.append((c, t0, t1))
    return rows


def _trial_list(path: Path) -> set[str]:
    return {Path(ln.strip()).stem for ln in path.read_text().splitlines() if ln.strip()}


class DVSGestureDataModule(EventDataModule):
    """DVS128 Gesture with the paper's protocols.

    Args:
        root: the data folder (either layout; see the module docstring).
        num_classes: 11 (all) or 10 ("other gestures" removed from train and test).
        layout: ``auto``, ``tonic`` or ``ibm``.
        val_subjects: training subjects held out for validation (by subject: no session of theirs is
            trained on). ``[]``: train on all 23 subjects as the paper does; validation then runs on the
            training recordings without augmentation (see
            :func:`~eventtransact.data.folder.val_fallback`). Never test subjects.
        train_first_ms: crop training gestures to their first N ms (``None``: whole gestures, the paper).
            The authors' released code used 500 (and count frames with ``rho = 5 ms`` every 25 ms:
            ``frames: {rho_us: 5000, spacing_us: 25000, normalize: none}``), where this project's
            defaults follow the paper's text.
        cache_dir: decoded-events cache (``"auto"``: the user cache folder, ``$XDG_CACHE_HOME/eventtransact``
            or ``~/.cache/eventtransact``, never inside ``root``; a path: that folder; ``None``: off, each
            gesture then decodes its whole session file).
        (other arguments: see :class:`~eventtransact.data.base.EventDataModule`)
    """

    sensor_size = (128, 128)

    def __init__(
        self,
        root: str = "data/DVSGesture",
        num_classes: int = 11,
        layout: str = "auto",
        val_subjects: tuple[int, ...] = (21, 22, 23),
        train_first_ms: float | None = None,
        cache_dir: str | None = AUTO,
        **kwargs,
    ) -> None:
        super().__init__(root=root, **kwargs)
        if num_classes not in (10, 11):
            raise ValueError(f"num_classes must be 10 (without 'other gestures') or 11, got {num_classes}")
        if layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        bad = sorted(set(val_subjects) - set(TRAIN_SUBJECTS))
        if bad:
            raise ValueError(
                f"val_subjects must be training subjects (1-23), got {bad}; the test subjects 24-29 are never "
                "used for validation"
            )
        if train_first_ms is not None and not train_first_ms > 0:
            raise ValueError(f"train_first_ms must be > 0, got {train_first_ms}")
        self.classes = DVS_GESTURE_CLASSES[:num_classes]
        self.layout = layout
        self.val_subjects = tuple(sorted(set(int(s) for s in val_subjects)))
        self.train_first_ms = train_first_ms
        self.cache_dir = resolve_cache_dir(cache_dir, self.root)
        self._splits: dict[str, list[Gesture]] | None = None
        self.found_layout: str | None = None
        self.data_dir: Path | None = None

    # -- finding the data ----------------------------------------------------------------------
    def _locate(self) -> tuple[str, Path]:
        """(layout, folder) of the data under ``root``; the error names every place searched."""
        searched = []
        root = self.root.absolute()
        if self.layout in ("auto", "tonic"):
            for d in (root, root / "DVSGesture"):
                searched.append(f"{d}/ibmGestureTrain")
                if (d / "ibmGestureTrain").is_dir() and (d / "ibmGestureTest").is_dir():
                    return "tonic", d
        if self.layout in ("auto", "ibm"):
            for d in (root, root / "DvsGesture"):
                searched.append(f"{d}/user*_*.aedat")
                if d.is_dir() and any(d.glob("user*_*.aedat")):
                    return "ibm", d
        raise data_not_found(type(self).__name__, "any of " + ", ".join(searched), EXPECTED, PUBLISHED)

    def _tonic(self, base: Path) -> dict[str, list[Gesture]]:
        out: dict[str, list[Gesture]] = {}
        for split, folder in (("train", "ibmGestureTrain"), ("test", "ibmGestureTest")):
            gestures = []
            for sess in sorted(p for p in (base / folder).iterdir() if p.is_dir()):
                subject, lighting = _session(sess.name, base / folder)
                for f in sorted(sess.glob("*.npy")):
                    m = _TONIC_FILE.match(f.stem)
                    if not m or not 0 <= int(m.group(1)) <= 10:
                        raise ValueError(f"{f}: expected a gesture file named <label 0-10>.npy")
                    label = int(m.group(1))
                    gestures.append(Gesture(str(f), subject, lighting, label, f"{sess.name}/{f.stem}"))
            out[split] = gestures
        return out

    def _ibm(self, base: Path) -> dict[str, list[Gesture]]:
        lists = {s: base / f"trials_to_{s}.txt" for s in ("train", "test")}
        use_lists = all(p.is_file() for p in lists.values())
        listed = {s: _trial_list(p) for s, p in lists.items()} if use_lists else {}
        out: dict[str, list[Gesture]] = {"train": [], "test": []}
        for f in sorted(base.glob("user*_*.aedat")):
            subject, lighting = _session(f.stem, base)
            if use_lists:
                split = next((s for s in ("train", "test") if f.stem in listed[s]), None)
                if split is None:
                    continue  # not in either trial list
            else:
                split = "train" if subject in TRAIN_SUBJECTS else "test" if subject in TEST_SUBJECTS else None
                if split is None:
                    raise ValueError(f"{f}: subject {subject} is outside 1-29")
            labels = f.with_name(f"{f.stem}_labels.csv")
            if not labels.is_file():
                raise FileNotFoundError(f"{f}: its label file {labels} is missing")
            for i, (c, t0, t1) in enumerate(read_labels(labels)):
                name = f"{f.stem}/{i:02d}_{DVS_GESTURE_CLASSES[c - 1]}"
                out[split].append(Gesture(str(f), subject, lighting, c - 1, name, (t0, t1)))
        return out

    def _index(self) -> dict[str, list[Gesture]]:
        if self._splits is None:
            self._splits, self.found_layout, self.data_dir = self._build_index()
        return self._splits

    def _build_index(self) -> tuple[dict[str, list[Gesture]], str, Path]:
        """The gestures of the three splits, the layout found and its folder (assigns nothing)."""
        layout, base = self._locate()
        found = self._tonic(base) if layout == "tonic" else self._ibm(base)
        keep = len(self.classes)
        found = {s: [g for g in v if g.label < keep] for s, v in found.items()}
        test_in_val = sorted({g.subject for g in found["test"]} & set(self.val_subjects))
        if test_in_val:
            raise ValueError(f"val_subjects {test_in_val} are test subjects in {base}; choose training subjects")
        val = set(self.val_subjects)
        splits = {
            "train": [g for g in found["train"] if g.subject not in val],
            "val": [g for g in found["train"] if g.subject in val],
            "test": found["test"],
        }
        return splits, layout, base

    def gestures(self, split: str) -> list[Gesture]:
        """The labelled gestures of ``split`` (before cropping)."""
        return list(self._index()[split])

    def subjects(self, split: str) -> list[int]:
        """The subjects whose sessions make up ``split``."""
        return sorted({g.subject for g in self._index()[split]})

    # -- what a data set module provides -------------------------------------------------------
    def recordings(self, split: str) -> list[Recording]:
        folder = None if self.cache_dir is None else str(self.cache_dir)
        crop = self.train_first_ms if split == "train" else None
        recs = []
        for g in self._index()[split]:
            load = cached_loader(g.path, folder, sensor_size=self.sensor_size)
            t_range = g.t_range
            if crop is not None:
                if t_range is None:
                    load = partial(first_ms, load, float(crop))
                else:
                    t_range = (t_range[0], min(t_range[1], t_range[0] + int(round(crop * 1000))))
            recs.append(Recording(load, g.label, g.name, t_range))
        return val_fallback(self, split, recs)

    def prepare_data(self) -> None:
        """Check the data (the error says where it was searched and where it is published) and decode every
        session into the cache (assigns nothing: Lightning runs it on one process only)."""
        splits = self._splits if self._splits is not None else self._build_index()[0]
        if self.cache_dir is not None:
            folder = str(self.cache_dir)
            paths = sorted({g.path for s in ("train", "val", "test") for g in splits[s]})
            recs = [Recording(cached_loader(p, folder, sensor_size=self.sensor_size), 0, p) for p in paths]
            fill_cache(recs, desc=f"decoding DVS Gesture into {self.cache_dir}")
