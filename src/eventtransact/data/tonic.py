"""Any tonic data set (``tonic.datasets.*``) as a data module: tonic's own class finds and reads the samples,
this module converts each one once into the project's event array (through the decoded-events cache) and
gives it the splits, clips, augmentations and test protocol of every other module.

A class with a ``train`` argument (N-MNIST, DVS Gesture, POKER-DVS, ...) gives its test split with
``train=False`` and a stratified validation split held out of ``train=True``; a class without one
(N-Caltech101, CIFAR10-DVS, ASL-DVS, ...) gets a seeded split stratified by class into train, val and test.
Nothing is downloaded: the class is opened with its download replaced by an error naming the folder it
looked at.
"""

from __future__ import annotations

import importlib
import inspect
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from eventtransact.data.base import EventDataModule
from eventtransact.data.cache import AUTO, GeneratedSource, fill_cache, resolve_cache_dir
from eventtransact.data.dataset import Recording
from eventtransact.data.nmnist import _choose
from eventtransact.data.splits import seeded_split, val_fallback
from eventtransact.events.types import EventFormatError, EventStream, make_events, validate_events

__all__ = ["TONIC_CONVERSION_VERSION", "TonicDataModule", "TonicSample", "TonicSpec", "tonic_events"]

#: Bump when the conversion of tonic's samples changes, so old cache entries are not reused.
TONIC_CONVERSION_VERSION = 1
#: Arguments the module sets itself (or that would bypass the cache key), refused in ``dataset_args``.
_RESERVED = ("save_to", "train", "transform", "target_transform", "transforms")
_INT16 = np.iinfo(np.int16).max


def _import_class(path: str) -> type:
    """The class at the import path ``path`` (``tonic.datasets.NMNIST``)."""
    module, _, name = str(path).rpartition(".")
    if not module:
        raise ValueError(f"dataset must be a class's import path such as tonic.datasets.NMNIST, got {path!r}")
    try:
        cls = getattr(importlib.import_module(module), name)
    except ImportError as err:
        raise ImportError(f"dataset {path!r}: cannot import {module} ({err}); install tonic (pip install tonic)") from None
    except AttributeError:
        raise ValueError(f"dataset {path!r}: {module} has no {name!r}") from None
    if not isinstance(cls, type):
        raise ValueError(f"dataset {path!r} is not a class")
    return cls


def _no_download(cls: type) -> type:
    """``cls`` with its download replaced: a tree that tonic's own check finds incomplete (its archive
    deleted after extraction, fewer files than the full set) is read as it is when the folder tonic reads
    holds files; an absent one is an error naming that folder."""

    def download(self) -> None:
        folder = Path(self.location_on_system, getattr(self, "folder_name", "") or "")
        if folder.is_dir() and any(p.is_file() for p in folder.rglob("*")):
            return
        url = getattr(self, "url", None) or getattr(cls, "url", None) or getattr(cls, "base_url", None)
        raise FileNotFoundError(
            f"{cls.__name__}: no data at {folder.absolute()} (tonic reads {cls.__name__}'s files from there; "
            f"save_to is the folder that holds {cls.__name__}/). Nothing is downloaded at run time: fetch it once with "
            f"tonic (`tonic.datasets.{cls.__name__}(save_to=...)` downloads and extracts"
            f"{' ' + url if url else ''}), then point save_to at it."
        )

    return type(cls.__name__, (cls,), {"download": download, "__module__": cls.__module__,
                                       "__qualname__": cls.__qualname__})


@dataclass(frozen=True)
class TonicSpec:
    """Which tonic data set and how it is opened (picklable; opened once per process)."""

    dataset: str
    save_to: str
    args: str  # the other constructor arguments, as sorted JSON
    train: bool | None = None  # None: the class has no train argument

    def open(self):
        """The tonic data set (downloading nothing), opened once per process."""
        ds = _OPEN.get(self)
        if ds is None:
            cls = _no_download(_import_class(self.dataset))
            kwargs = json.loads(self.args)
            if self.train is not None:
                kwargs["train"] = self.train
            try:
                ds = cls(save_to=self.save_to, **kwargs)
            except TypeError as err:
                raise ValueError(f"{self.dataset}: dataset_args {json.loads(self.args)} do not fit the class: {err}") from None
            _OPEN[self] = ds
        return ds


_OPEN: dict[TonicSpec, Any] = {}


def tonic_events(data: Any, sensor_size: tuple[int, int] | None, source: str) -> EventStream:
    """One tonic sample's events as the project's :class:`~eventtransact.events.EventStream` (tonic's field names,
    any field order and integer or float widths, ``p`` as bool, 0/1 or -1/1; times in microseconds), checked and
    sorted. ``sensor_size`` None: the sample's own extent (largest x and y, plus one)."""
    if isinstance(data, (tuple, list, dict)):
        kinds = list(data) if isinstance(data, dict) else [type(d).__name__ for d in data]
        raise EventFormatError(
            f"{source}: a sample holds several recordings or streams ({kinds}), not one event array; this module "
            "takes data sets whose samples are one recording each (give the class arguments that select one stream "
            "in dataset_args, or convert the data set to one recording per sample)")
    if not isinstance(data, np.ndarray) or data.dtype.names is None:
        raise EventFormatError(f"{source}: expected a structured event array, got {type(data).__name__}")
    missing = {"x", "y", "t", "p"} - set(data.dtype.names)
    if missing:
        raise EventFormatError(
            f"{source}: events lack field(s) {sorted(missing)} (have {data.dtype.names}); this module takes camera "
            "data sets with x, y, t, p events (not audio ones such as SHD)")
    data = data.reshape(-1)
    t = data["t"]
    if np.issubdtype(t.dtype, np.floating):
        if not np.isfinite(t).all():
            raise EventFormatError(f"{source}: timestamps that are not finite numbers")
        t = np.rint(t)
    x, y = data["x"], data["y"]
    for name, v in (("x", x), ("y", y)):
        if v.shape[0] and (float(v.max()) > _INT16 or float(v.min()) < 0):
            raise EventFormatError(f"{source}: {name} from {v.min()} to {v.max()}, outside any sensor")
    p = (np.asarray(data["p"]) > 0).astype(np.int8)  # bool, 0/1 and -1/1 polarities alike
    ev = make_events(x, y, t, p)
    if sensor_size is None:
        sensor_size = (int(ev["x"].max()) + 1, int(ev["y"].max()) + 1) if ev.shape[0] else (1, 1)
    ev = validate_events(ev, sensor_size, source, sort=True, allow_empty=False)
    return EventStream(events=ev, sensor_size=(int(sensor_size[0]), int(sensor_size[1])), source=source)


@dataclass(frozen=True)
class TonicSample:
    """A picklable loader of sample ``index`` of a tonic data set as an :class:`EventStream`."""

    spec: TonicSpec
    index: int
    sensor_size: tuple[int, int] | None
    name: str

    def __call__(self) -> EventStream:
        sample = self.spec.open()[self.index]
        if not isinstance(sample, tuple) or len(sample) != 2:
            raise EventFormatError(f"{self.name}: {self.spec.dataset}[{self.index}] gives {type(sample).__name__}, "
                                   "not (events, target)")
        return tonic_events(sample[0], self.sensor_size, f"{self.spec.dataset}[{self.index}] ({self.name})")


def _class_names(cls: type) -> list[str] | None:
    """The class names a tonic class states (a list in label order, or a name -> label dict), else None."""
    names = getattr(cls, "classes", None)
    if isinstance(names, Mapping) and names:
        return [str(k) for k, _ in sorted(names.items(), key=lambda kv: int(kv[1]))]
    if isinstance(names, (list, tuple)) and names and all(isinstance(c, str) for c in names):
        return list(names)
    return None


class TonicDataModule(EventDataModule):
    """A tonic data set: ``dataset`` (the class's import path, e.g. ``tonic.datasets.NCALTECH101``) read
    from ``save_to`` (the folder that holds tonic's ``<ClassName>/`` folder), one sample per recording.

    Args:
        dataset: the tonic class (``tonic.datasets.NMNIST``, ``tonic.datasets.DVSGesture``, ...).
        save_to: tonic's ``save_to`` (default: ``root``, so ``--data.root PATH`` works as for every module).
        dataset_args: the class's other arguments (e.g. ``{first_saccade_only: true}``); ``train`` and the
            transforms are set by this module (``event_transform`` of the base module transforms events).
        classes: class names in label order (default: the class's own ``classes``; else the sorted string
            targets, or ``"0"`` ... for integer ones).
        sensor_size: (width, height) (default: the class's ``sensor_size``; a class without one, whose
            recordings differ in size, takes the largest extent of its recordings, found at setup).
        val_fraction: share of each class's training samples held out for validation (seeded by
            ``split_seed``); 0: validation on the training samples (:func:`val_fallback`).
        test_fraction: share of each class for the test split, for classes without a ``train`` argument.
        limit_per_class: at most this many samples per class in each of tonic's splits (a seeded choice), for
            quick runs.
        cache_dir: decoded-events cache (see :class:`~eventtransact.data.folder.EventFolderDataModule`): each
            sample is converted once.
        (other arguments: see :class:`~eventtransact.data.base.EventDataModule`)
    """

    def __init__(
        self,
        dataset: str = "tonic.datasets.NMNIST",
        save_to: str | None = None,
        dataset_args: dict[str, Any] | None = None,
        classes: list[str] | None = None,
        sensor_size: tuple[int, int] | None = None,
        val_fraction: float = 0.1,
        test_fraction: float = 0.2,
        split_seed: int = 0,
        limit_per_class: int | None = None,
        cache_dir: str | None = AUTO,
        **kwargs,
    ) -> None:
        root = kwargs.pop("root", None)
        super().__init__(root=str(save_to or root or "data"), **kwargs)
        for name, v in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {v}")
        if val_fraction + test_fraction >= 1.0:
            raise ValueError(f"val_fraction + test_fraction must be < 1, got {val_fraction} + {test_fraction}")
        if limit_per_class is not None and limit_per_class < 1:
            raise ValueError(f"limit_per_class must be >= 1, got {limit_per_class}")
        args = dict(dataset_args or {})
        reserved = sorted(set(args) & set(_RESERVED))
        if reserved:
            raise ValueError(f"dataset_args may not set {reserved}: the module sets save_to and train itself, and "
                             "transforms go in event_transform (applied after the cache)")
        try:
            args_json = json.dumps(args, sort_keys=True)
        except TypeError as err:
            raise ValueError(f"dataset_args must be plain values (numbers, strings, lists), got {args}: {err}") from None
        self.dataset_cls = _import_class(dataset)
        self.dataset = dataset
        params = inspect.signature(self.dataset_cls.__init__).parameters
        unknown = [k for k in args if k not in params and not any(
            p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())]
        if unknown:
            raise ValueError(f"dataset_args {unknown} are not arguments of {dataset} "
                             f"(it takes {[p for p in params if p not in ('self', *_RESERVED)]})")
        self.has_train = "train" in params
        self.save_to = str(Path(self.root).expanduser().absolute())
        self.dataset_args = args
        self._args_json = args_json
        self._classes = list(classes) if classes else _class_names(self.dataset_cls)
        stated = getattr(self.dataset_cls, "sensor_size", None)
        if sensor_size is not None:
            self._sensor = (int(sensor_size[0]), int(sensor_size[1]))
        elif isinstance(stated, (tuple, list)) and len(stated) >= 2 and min(stated[:2]) > 0:
            self._sensor = (int(stated[0]), int(stated[1]))
        else:
            self._sensor = None
        self._sample_size = self._sensor  # the size each sample is converted at (None: its own extent)
        self.val_fraction = val_fraction
        self.test_fraction = test_fraction
        self.split_seed = split_seed
        self.limit_per_class = limit_per_class
        self.cache_dir = resolve_cache_dir(cache_dir, self.root)
        self._splits: dict[str, list[tuple[bool | None, int, int]]] | None = None

    # -- facts ---------------------------------------------------------------------------------
    @property
    def classes(self) -> tuple[str, ...]:  # type: ignore[override]
        if self._classes is None:  # from the targets: opens the data set (nothing else reads it in __init__)
            targets = self._targets(self._spec(True if self.has_train else None))
            if all(isinstance(t, str) for t in targets):
                self._classes = sorted(set(targets))
            else:
                self._classes = [str(i) for i in range(int(max(int(t) for t in targets)) + 1)]
        return tuple(self._classes)

    @property
    def sensor_size(self) -> tuple[int, int]:  # type: ignore[override]
        if self._sensor is None:  # the largest extent of the samples: one pass, each sample converted once
            recs = [r for s in ("train", "val", "test") for r in self._recordings_of(self._index()[s])]
            sizes = np.array([r.load().sensor_size for r in recs], dtype=np.int64)
            self._sensor = (int(sizes[:, 0].max()), int(sizes[:, 1].max()))
        return self._sensor

    # -- index ---------------------------------------------------------------------------------
    def _spec(self, train: bool | None) -> TonicSpec:
        return TonicSpec(self.dataset, self.save_to, self._args_json, train)

    def _targets(self, spec: TonicSpec) -> list:
        ds = spec.open()
        targets = list(getattr(ds, "targets", None) or [])
        if len(targets) != len(ds):
            raise ValueError(f"{self.dataset}: the data set lists {len(targets)} targets for {len(ds)} samples "
                             "(this module reads the labels from tonic's .targets)")
        if not targets:
            raise FileNotFoundError(f"{self.dataset}: no samples found under {Path(ds.location_on_system).absolute()}")
        return targets

    def _groups(self, spec: TonicSpec) -> dict[int, list[tuple[bool | None, int, int]]]:
        """label -> [(train flag, index, label)] of one of tonic's splits."""
        names = list(self.classes)
        groups: dict[int, list] = {}
        for i, target in enumerate(self._targets(spec)):
            label = self._label(target, names, spec, i)
            groups.setdefault(label, []).append((spec.train, i, label))
        if self.limit_per_class is not None:
            groups = {k: _choose(v, self.limit_per_class, self.split_seed, k) for k, v in sorted(groups.items())}
        return groups

    def _label(self, target: Any, names: list[str], spec: TonicSpec, i: int) -> int:
        if isinstance(target, str):
            if target not in names:
                raise ValueError(f"{self.dataset}[{i}]: target {target!r} is not one of the classes {names}")
            return names.index(target)
        if isinstance(target, (bool, np.bool_)) or not isinstance(target, (int, np.integer)):
            raise ValueError(f"{self.dataset}[{i}]: target {target!r} ({type(target).__name__}) is not one class "
                             "index (this module takes one label per sample)")
        if not 0 <= int(target) < len(names):
            raise ValueError(f"{self.dataset}[{i}]: target {int(target)} outside the {len(names)} classes {names}")
        return int(target)

    def _build_index(self) -> dict[str, list[tuple[bool | None, int, int]]]:
        if self.has_train:
            train = seeded_split({str(k): v for k, v in self._groups(self._spec(True)).items()},
                                 self.val_fraction, 0.0, self.split_seed)
            test = sorted(x for v in self._groups(self._spec(False)).values() for x in v)
            return {"train": train["train"], "val": train["val"], "test": test}
        out = seeded_split({str(k): v for k, v in self._groups(self._spec(None)).items()},
                           self.val_fraction, self.test_fraction, self.split_seed)
        return {s: out[s] for s in ("train", "val", "test")}

    def _index(self) -> dict[str, list[tuple[bool | None, int, int]]]:
        if self._splits is None:
            self._splits = self._build_index()
        return self._splits

    # -- recordings ----------------------------------------------------------------------------
    def _name(self, ds, index: int, label: int) -> str:
        data = getattr(ds, "data", None)
        path = data[index] if isinstance(data, list) and index < len(data) else None
        if isinstance(path, (str, os.PathLike)):
            try:
                return Path(os.path.relpath(path, ds.location_on_system)).with_suffix("").as_posix()
            except ValueError:
                pass
        return f"{self.classes[label]}/{index}"

    def _key(self, ds, spec: TonicSpec, index: int, name: str) -> str:
        data = getattr(ds, "data", None)
        path = data[index] if isinstance(data, list) and index < len(data) else None
        stat = None
        if isinstance(path, (str, os.PathLike)) and os.path.isfile(path):
            st = os.stat(path)
            stat = [os.path.abspath(path), st.st_size, st.st_mtime_ns]
        return json.dumps([TONIC_CONVERSION_VERSION, spec.dataset, spec.save_to, spec.args, spec.train, index, name,
                           stat, self._sample_size])

    def _recordings_of(self, items: list[tuple[bool | None, int, int]]) -> list[Recording]:
        out = []
        for train, index, label in items:
            spec = self._spec(train)
            ds = spec.open()
            name = self._name(ds, index, label)
            load = TonicSample(spec, index, self._sample_size, name)
            if self.cache_dir is not None:
                load = GeneratedSource(load, self._key(ds, spec, index, name), f"{type(ds).__name__}_{name}",
                                       str(self.cache_dir))
            out.append(Recording(load, label, name))
        return out

    def recordings(self, split: str) -> list[Recording]:
        return val_fallback(self, split, self._recordings_of(self._index()[split]))

    def prepare_data(self) -> None:
        """Check that tonic finds the data set and convert every sample into the cache (assigns nothing:
        Lightning runs it on one process only; ``setup`` builds the index)."""
        splits = self._splits if self._splits is not None else self._build_index()
        if self.cache_dir is not None:
            recs = [r for s in ("train", "val", "test") for r in self._recordings_of(splits[s])]
            fill_cache(recs, desc=f"converting {self.dataset_cls.__name__} into {self.cache_dir}")
