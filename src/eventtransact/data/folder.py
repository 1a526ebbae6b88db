"""Any folder of labelled recordings: ``root/<class_name>/<recording>`` in any format ``read_events`` reads."""

from __future__ import annotations

import re
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from eventtransact.data.base import EventDataModule
from eventtransact.data.cache import AUTO, cached_loader, fill_cache, resolve_cache_dir, source_info
from eventtransact.data.dataset import Recording
from eventtransact.data.splits import (
    class_counts,
    data_not_found,
    seeded_split,
    split_counts,
    stratified_folds,
    val_fallback,
    windows,
)
from eventtransact.events.io import SUFFIXES

__all__ = ["EventFolderDataModule", "EVENT_SUFFIXES", "data_not_found", "seeded_split", "split_counts", "val_fallback",
           "windows"]

#: File suffixes scanned for recordings (the formats ``read_events`` reads).
EVENT_SUFFIXES = SUFFIXES  # the readers' registry
CLASS_FROM = ("folder", "filename")
#: Put before the relative paths of the extra training recordings (``extra_train_root``).
EXTRA_PREFIX = "extra_train:"


def _list_entries(value: str | Sequence[str] | None, what: str) -> list[str] | None:
    """A split list: a text file (one path relative to root per line; '#' comments) or a list of paths."""
    if value is None:
        return None
    if isinstance(value, str):
        path = Path(value).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"{what}: list file not found: {path} (give a text file or a list of paths)")
        lines = [ln.split("#", 1)[0].strip() for ln in path.read_text().splitlines()]
        return [ln for ln in lines if ln]
    return [str(v) for v in value]


@dataclass(frozen=True, order=True)
class _Item:
    rel: str  # path relative to root (posix), the recording's identity
    path: str
    class_name: str


# -- the module --------------------------------------------------------------------------------


class EventFolderDataModule(EventDataModule):
    """Recordings of your own sensor, one folder per class (or classes by file name).

    Args:
        root: the folder; ``root/<class>/**/<file>`` (``class_from: folder``) or any files below ``root``
            whose names match ``class_patterns`` (``class_from: filename``). Hidden folders and the
            event cache are skipped.
        classes: the class names in label order. Default: the sorted class folder names, or the keys of
            ``class_patterns``. For ``test_all`` on a new folder pass the *training* classes (the config's
            list): they decide the label indices, and a checkpoint's stored names are checked against them
            by name (see :meth:`load_state_dict`). A class folder not in ``classes`` is an error.
        class_from: ``folder`` or ``filename``.
        class_patterns: class -> regular expression searched (case-insensitively) in the file name; a plain
            substring works. Default: each class name itself.
        train_list, val_list, test_list: explicit splits: a text file (one path relative to ``root`` per
            line) or a list of relative paths. With any list given, recordings not listed go to training
            when ``train_list`` is ``None`` and are unused otherwise.
        val_fraction, test_fraction, split_seed: otherwise a seeded split *by recording*, stratified by
            class (never by window: no part of a test recording is seen in training). Every class with two
            recordings gets one in validation, and with three one in test; a split that still lacks a
            class is a :class:`~eventtransact.data.splits.SplitWarning` with the per-class counts.
        folds, fold: k-fold cross-validation by recording, stratified by class (seeded by
            ``split_seed``): the test split is fold ``fold`` (0-based) of ``folds``; validation is drawn
            from the other folds with ``val_fraction`` (``test_fraction`` is not used). ``folds`` = the
            number of recordings is leave-one-recording-out; ``benchmarks/ablation.py --folds K`` runs every fold.
        sample_length_ms, sample_stride_ms: cut each recording into samples ``[t, t + length)`` every
            ``stride`` (default: the length); ``None``: one sample per recording.
        test_all: every recording under ``root`` is the test set (train and val empty): test a trained
            model on a new folder with ``--data.root NEW --data.test_all=true``.
        extra_train_root: a second folder, read with the same class rule, whose recordings join the
            training split of every split and fold and are never validated or tested on, by the fallback of
            no validation split neither (e.g. recordings simulated from videos by ``eventtransact simulate``).
            It may lack classes, must not lie inside ``root`` or hold it and must match its sensor size; it is
            read only when the training split is needed (a test does not need it). Not used with ``test_all``.
        sensor_size: (width, height) for every recording (passed to the reader). ``None``: the size the
            first recording's reader states; another stated size is an error naming both files.
            Sizes inferred from the events (formats that state none) take the largest.
        format, sort: passed to ``read_events`` (``None``: detected per file).
        cache_dir: decoded-events cache (``"auto"``: the user cache folder, ``$XDG_CACHE_HOME/eventtransact``
            or ``~/.cache/eventtransact``, never inside ``root``; a path: that folder; ``None``: decode on
            every load, and every recording once at setup).
        allow_other_sensor: test a checkpoint on recordings of another aspect ratio than its training sensor's
            (an error otherwise; another size of the same aspect ratio is a warning).

    No validation split (``val_fraction: 0`` or an empty ``val_list``): validation runs on the training
    recordings without augmentation (see :func:`val_fallback`), never on the test set.
    """

    def __init__(
        self,
        root: str | None = None,
        classes: list[str] | None = None,
        class_from: str = "folder",
        class_patterns: dict[str, str] | None = None,
        train_list: str | list[str] | None = None,
        val_list: str | list[str] | None = None,
        test_list: str | list[str] | None = None,
        val_fraction: float = 0.15,
        test_fraction: float = 0.15,
        split_seed: int = 0,
        sample_length_ms: float | None = None,
        sample_stride_ms: float | None = None,
        folds: int | None = None,
        fold: int = 0,
        test_all: bool = False,
        extra_train_root: str | None = None,
        sensor_size: tuple[int, int] | None = None,
        format: str | None = None,
        sort: bool = False,
        cache_dir: str | None = AUTO,
        allow_other_sensor: bool = False,
        **kwargs,
    ) -> None:
        super().__init__(root="." if root is None else root, **kwargs)
        self.root_given = root is not None
        if class_from not in CLASS_FROM:
            raise ValueError(f"class_from must be one of {CLASS_FROM} (--data.class_from), got {class_from!r}")
        if class_from == "filename" and not classes and not class_patterns:
            raise ValueError("class_from: filename needs classes or class_patterns (class -> file-name pattern), "
                             "e.g. --data.classes=[walking,standing_up]; for root/<class_name>/<recording> use "
                             "--data.class_from=folder")
        for name, v in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {v}")
        if val_fraction + test_fraction >= 1.0:
            raise ValueError(f"val_fraction + test_fraction must be < 1, got {val_fraction} + {test_fraction}")
        if sample_length_ms is not None and not sample_length_ms > 0:
            raise ValueError(f"sample_length_ms must be > 0, got {sample_length_ms}")
        if sample_stride_ms is not None and not sample_stride_ms > 0:
            raise ValueError(f"sample_stride_ms must be > 0, got {sample_stride_ms}")
        if classes is not None and len(set(classes)) != len(classes):
            raise ValueError(f"classes has duplicates: {classes}")
        self._classes = tuple(classes) if classes else None
        self.class_from = class_from
        names = self._classes or tuple(class_patterns or ())
        self.class_patterns = {c: (class_patterns or {}).get(c, re.escape(c)) for c in names}
        if class_patterns:
            extra = sorted(set(class_patterns) - set(names))
            if extra:
                raise ValueError(f"class_patterns names classes not in classes: {extra} (classes: {list(names)})")
        if folds is not None and (folds < 2 or not 0 <= fold < folds):
            raise ValueError(f"folds must be >= 2 and fold in [0, folds), got folds={folds}, fold={fold}")
        if folds is not None and any(v is not None for v in (train_list, val_list, test_list)):
            raise ValueError("folds and the split lists (train_list, val_list, test_list) exclude each other")
        self.folds = folds
        self.fold = fold
        self.lists = {"train": train_list, "val": val_list, "test": test_list}
        self.val_fraction = val_fraction
        self.test_fraction = test_fraction
        self.split_seed = split_seed
        self.sample_length_ms = sample_length_ms
        self.sample_stride_ms = sample_stride_ms
        self.test_all = test_all
        self.extra_root = None if extra_train_root is None else Path(extra_train_root).expanduser()
        self._sensor_arg = None if sensor_size is None else (int(sensor_size[0]), int(sensor_size[1]))
        self.format = format
        self.sort = sort
        self.cache_dir = resolve_cache_dir(cache_dir, self.root)
        self.allow_other_sensor = allow_other_sensor
        self._items: list[_Item] | None = None
        self._extra_items: list[_Item] | None = None
        self._splits: dict[str, list[_Item]] | None = None
        self._infos: dict[str, dict] = {}
        self._size: tuple[int, int] | None = self._sensor_arg

    # -- facts ---------------------------------------------------------------------------------
    @property
    def classes(self) -> tuple[str, ...]:
        if self._classes is None:
            self._classes = self._find_classes()
        return self._classes

    def _find_classes(self) -> tuple[str, ...]:
        """The class names: the patterns' keys, or the sorted class folders (``classes`` memoises it)."""
        if self._classes is not None:
            return self._classes
        if self.class_from == "filename":
            return tuple(self.class_patterns)
        self._check_root()
        return tuple(sorted(self._class_dirs()))

    @classes.setter
    def classes(self, value) -> None:
        self._classes = tuple(value)

    @property
    def sensor_size(self) -> tuple[int, int]:
        if self._size is None:
            self._size = self._resolve_sensor()
        return self._size

    # -- scanning ------------------------------------------------------------------------------
    def _check_root(self) -> None:
        if not self.root_given:
            raise ValueError(
                f"{type(self).__name__}: no data folder given: set data.init_args.root (on the command line "
                "--data.root PATH) to the folder of your recordings, root/<class_name>/<recording> or any files "
                "whose names match class_patterns"
            )
        if not self.root.is_dir():
            layout = (
                "  root/<class_name>/<recording>  (any format read_events reads: " + ", ".join(EVENT_SUFFIXES) + ")"
                if self.class_from == "folder"
                else "  root/**/<recording>, classes from file names: "
                + ", ".join(f"{c}: /{p}/" for c, p in self.class_patterns.items())
            )
            raise data_not_found(type(self).__name__, self.root, layout, "your own recordings (no public source)")

    def _skip(self, path: Path, root: Path | None = None) -> bool:
        rel = path.relative_to(self.root if root is None else root)
        if any(part.startswith(".") for part in rel.parts):
            return True
        return self.cache_dir is not None and self.cache_dir in path.absolute().parents

    def _files(self, folder: Path, root: Path | None = None) -> list[Path]:
        return sorted(
            p for p in folder.rglob("*")
            if p.suffix.lower() in EVENT_SUFFIXES and p.is_file() and not self._skip(p, root)
        )

    def _class_dirs(self, root: Path | None = None) -> list[str]:
        root = self.root if root is None else root
        return [p.name for p in root.iterdir() if p.is_dir() and not self._skip(p, root)]

    def _scan(self, classes: tuple[str, ...], root: Path | None = None, prefix: str = "") -> list[_Item]:
        """The recordings under ``root`` (default: the data folder) with their classes; ``prefix`` is put
        before their relative paths (the extra training folder's recordings are named apart)."""
        extra = root is not None
        if not extra:
            self._check_root()
        root = self.root if root is None else root
        items = []
        if self.class_from == "folder":
            loose = [p.name for p in root.iterdir() if p.is_file() and p.suffix.lower() in EVENT_SUFFIXES]
            if loose:
                raise ValueError(
                    f"{root}: recordings directly in root ({', '.join(loose[:5])}) have no class folder; "
                    "move them into root/<class_name>/, or take the classes from the file names: "
                    "--data.class_from=filename --data.classes=[NAME,...] (each name searched in the file names; "
                    "--data.class_patterns for other patterns)"
                )
            dirs = sorted(self._class_dirs(root))
            unknown = [d for d in dirs if d not in classes]
            if unknown:
                raise ValueError(
                    f"{root}: class folder(s) {unknown} are not among the classes {list(classes)}; "
                    "pass the classes the model was trained on, or remove those folders"
                )
            for d in dirs:
                for p in self._files(root / d, root):
                    items.append(_Item(prefix + p.relative_to(root).as_posix(), str(p), d))
        else:
            patterns = {c: re.compile(p, re.IGNORECASE) for c, p in self.class_patterns.items()}
            unmatched = []
            for p in self._files(root, root):
                hits = [c for c, rx in patterns.items() if rx.search(p.name)]
                if len(hits) > 1:
                    raise ValueError(f"{p}: the file name matches several classes {hits}; make class_patterns stricter")
                if not hits:
                    unmatched.append(p.name)
                    continue
                items.append(_Item(prefix + p.relative_to(root).as_posix(), str(p), hits[0]))
            if unmatched:
                nested = sorted({p.relative_to(root).parts[0] for p in self._files(root, root)
                                 if len(p.relative_to(root).parts) > 1})
                hint = (f"; they lie in folders {nested[:5]}: for root/<class_name>/<recording> pass "
                        "--data.class_from=folder (and no classes/class_patterns unless they name the folders)"
                        if nested else "; fix --data.class_patterns or rename the files")
                raise ValueError(
                    f"{root}: {len(unmatched)} recording(s) match no class pattern, e.g. {unmatched[:5]}; "
                    f"patterns: {self.class_patterns}{hint}"
                )
        if not items:
            raise ValueError(f"{root}: no recordings found (suffixes {', '.join(EVENT_SUFFIXES)})")
        if extra:
            return items
        if len(classes) < 2:
            raise ValueError(f"{self.root}: only one class {list(classes)}; a classifier needs recordings of at "
                             "least 2 classes (one folder per class)")
        found = {it.class_name for it in items}
        empty = [c for c in classes if c not in found]
        if empty and not self.test_all:
            raise ValueError(f"{self.root}: class(es) {empty} have no recordings (suffixes {', '.join(EVENT_SUFFIXES)}); "
                             "add recordings or remove the class (to test a trained model on a folder without "
                             "some classes pass --data.test_all=true)")
        return items

    def _make_splits(self, items: list[_Item]) -> dict[str, list[_Item]]:
        if self.test_all:
            return {"train": [], "val": [], "test": list(items)}
        by_rel = {it.rel: it for it in items}
        lists = {k: _list_entries(v, f"{k}_list") for k, v in self.lists.items()}
        if any(v is not None for v in lists.values()):
            out: dict[str, list[_Item]] = {}
            owner: dict[str, str] = {}
            for split, entries in lists.items():
                if entries is None:
                    continue
                missing = [e for e in entries if Path(e).as_posix() not in by_rel]
                if missing:
                    raise ValueError(f"{split}_list names recordings not under {self.root}: {missing[:5]}")
                for e in entries:
                    rel = Path(e).as_posix()
                    if rel in owner and owner[rel] != split:
                        raise ValueError(f"{rel} is in both {owner[rel]}_list and {split}_list")
                    owner[rel] = split
                out[split] = sorted({by_rel[Path(e).as_posix()] for e in entries})
            if lists["train"] is None:
                out["train"] = sorted(it for it in items if it.rel not in owner)
            return {s: out.get(s, []) for s in ("train", "val", "test")}
        groups: dict[str, list[_Item]] = {}
        for it in items:
            groups.setdefault(it.class_name, []).append(it)
        if self.folds is not None:
            test = stratified_folds(groups, self.folds, self.split_seed)[self.fold]
            rest: dict[str, list[_Item]] = {}
            for it in items:
                if it not in test:
                    rest.setdefault(it.class_name, []).append(it)
            out = seeded_split(rest, self.val_fraction, 0.0, self.split_seed)
            return {"train": out["train"], "val": out["val"], "test": sorted(test)}
        return seeded_split(groups, self.val_fraction, self.test_fraction, self.split_seed)

    def split_class_counts(self) -> dict[str, list[int]]:
        """Recordings per class (in ``classes`` order) of each split, before cutting into windows."""
        return {s: class_counts([self.classes.index(it.class_name) for it in self._split(s)], len(self.classes))
                for s in self._index()}

    def _build_index(self) -> tuple[list[_Item], dict[str, list[_Item]]]:
        """Scan the folder and split it (assigns nothing; :meth:`_index` keeps the result)."""
        items = self._scan(self._find_classes())
        return items, self._make_splits(items)

    def _uses_extra(self) -> bool:
        return self.extra_root is not None and not self.test_all

    def _check_extra_root(self) -> Path:
        """The extra training folder: an existing folder neither inside the data folder nor holding it."""
        extra = self.extra_root
        self._check_root()
        if extra is None or not extra.is_dir():
            raise FileNotFoundError(f"extra_train_root: folder not found: {extra}")
        a, b = extra.resolve(), self.root.resolve()
        if a == b or b in a.parents or a in b.parents:
            raise ValueError(f"extra_train_root {extra} overlaps the data folder {self.root}: its recordings "
                             "would be split into validation and test as well; use a separate folder")
        return extra

    def _check_extra_sizes(self, extra: list[_Item], size: tuple[int, int], infos: dict[str, dict] | None = None
                           ) -> None:
        """Every extra recording fits the data folder's sensor: the same stated size, or events inside it."""
        for it in extra:
            info = self._info(it, infos)
            got = (int(info["sensor_size"][0]), int(info["sensor_size"][1]))
            inferred = bool(info.get("sensor_size_inferred"))
            if (inferred and (got[0] > size[0] or got[1] > size[1])) or (not inferred and got != size):
                raise ValueError(
                    f"sensor size mismatch: {it.path} (extra_train_root) is {got[0]}x{got[1]} but the recordings "
                    f"under {self.root} are {size[0]}x{size[1]}; simulate or record at the same size"
                )

    def _scan_extra(self) -> list[_Item]:
        """The recordings of the checked extra training folder, named apart (assigns nothing)."""
        return sorted(self._scan(self._find_classes(), self._check_extra_root(), EXTRA_PREFIX))

    def _extra(self) -> list[_Item]:
        """The extra training recordings, scanned when the training split is first needed (testing never
        reads them, so a checkpoint tests without that folder) and reported once."""
        if not self._uses_extra():
            return []
        if self._extra_items is None:
            extra = self._scan_extra()
            self._check_extra_sizes(extra, self.sensor_size)
            counts = class_counts([self.classes.index(it.class_name) for it in extra], len(self.classes))
            print(f"{type(self).__name__}: {len(extra)} extra training recording(s) from {self.extra_root} ("
                  + ", ".join(f"{c} {n}" for c, n in zip(self.classes, counts, strict=True)) + "), in training only")
            self._extra_items = extra
        return self._extra_items

    def _no_test_split(self) -> bool:
        """No test split is configured (no ``test_fraction``, ``test_list``, folds or ``test_all``)."""
        return not self.test_all and self.folds is None and self.test_fraction == 0 and self.lists["test"] is None

    def _split(self, split: str) -> list[_Item]:
        """The recordings of ``split``: the folder's, and for training the extra ones. With no test split
        configured, the test split is every recording under ``root`` (a trained model tested on a folder)."""
        items = self._index()[split]
        if split == "test" and not items and self._no_test_split():
            items = list(self._items or [])
            if not getattr(self, "_told_test_all", False):
                print(f"{type(self).__name__}: no test split configured (test_fraction: 0): testing all "
                      f"{len(items)} recording(s) under {self.root} (the training recordings too, if the model "
                      "was trained on this folder)", file=sys.stderr)
                self._told_test_all = True
        return items + self._extra() if split == "train" else items

    def _index(self) -> dict[str, list[_Item]]:
        if self._splits is None:
            self._items, self._splits = self._build_index()
        return self._splits

    def _info(self, item: _Item, infos: dict[str, dict] | None = None) -> dict:
        infos = self._infos if infos is None else infos
        if item.rel not in infos:
            infos[item.rel] = source_info(
                item.path, None if self.cache_dir is None else str(self.cache_dir),
                self.format, self._sensor_arg, self.sort,
            )
        return infos[item.rel]

    def _resolve_sensor(self, items: list[_Item] | None = None, infos: dict[str, dict] | None = None
                        ) -> tuple[int, int]:
        """The first recording's stated size; another stated size is an error naming both files."""
        if items is None:
            self._index()
            items = self._items or []
        first: tuple[_Item, tuple[int, int]] | None = None
        inferred = [0, 0]
        for it in items:
            info = self._info(it, infos)
            size = (int(info["sensor_size"][0]), int(info["sensor_size"][1]))
            if info.get("sensor_size_inferred"):
                inferred = [max(inferred[0], size[0]), max(inferred[1], size[1])]
            elif first is None:
                first = (it, size)
            elif size != first[1]:
                raise ValueError(
                    f"sensor size mismatch: {it.path} is {size[0]}x{size[1]} but {first[0].path} is "
                    f"{first[1][0]}x{first[1][1]}; pass sensor_size: [W, H] or keep one sensor per folder"
                )
        if first is None:
            return int(inferred[0]), int(inferred[1])
        if inferred[0] > first[1][0] or inferred[1] > first[1][1]:
            raise ValueError(
                f"recordings without a stated sensor size reach {inferred[0]}x{inferred[1]}, beyond the "
                f"{first[1][0]}x{first[1][1]} stated by {first[0].path}; pass sensor_size: [W, H]"
            )
        return first[1]

    # -- what a data set module provides -------------------------------------------------------
    def split_files(self, split: str) -> list[str]:
        """The relative paths of the recordings of ``split`` (before cutting into samples)."""
        return [it.rel for it in self._split(split)]

    def recordings(self, split: str) -> list[Recording]:
        items = self._split(split)
        self._size = self.sensor_size  # resolved (and checked) before any sample is made
        folder = None if self.cache_dir is None else str(self.cache_dir)
        recs: list[Recording] = []
        for it in items:
            label = self.classes.index(it.class_name)
            load = cached_loader(it.path, folder, format=self.format, sensor_size=self._sensor_arg, sort=self.sort)
            if self.sample_length_ms is None:
                recs.append(Recording(load, label, it.rel))
                continue
            info = self._info(it)
            length = int(round(self.sample_length_ms * 1000))
            stride = int(round((self.sample_stride_ms or self.sample_length_ms) * 1000))
            for t0, t1 in windows(info["t_start"], info["t_end"], length, stride):
                start_ms = (t0 - info["t_start"]) / 1000
                recs.append(Recording(load, label, f"{it.rel}@{start_ms:g}ms", t_range=(t0, t1), group=it.rel))
        if self.test_all:
            return recs
        # no validation split: the fallback validates on the folder's own training recordings, never the extra ones
        return [r for r in val_fallback(self, split, recs) if split != "val" or not r.name.startswith(EXTRA_PREFIX)]

    def prepare_data(self) -> None:
        """Check the folder, classes and split lists, decode every recording into the cache and check that
        the recordings agree on the sensor size. Assigns nothing (Lightning runs it on one process only);
        ``setup`` builds the index."""
        items, splits = (self._items, self._splits) if self._splits is not None else self._build_index()
        # the extra folder when it is there (a fit without it fails at setup; a test never reads it)
        extra = self._scan_extra() if self._uses_extra() and self.extra_root.is_dir() else []
        if self.cache_dir is not None:
            folder = str(self.cache_dir)
            recs = [Recording(cached_loader(it.path, folder, format=self.format, sensor_size=self._sensor_arg,
                                            sort=self.sort), 0, it.rel)
                    for it in [*(it for s in ("train", "val", "test") for it in splits[s]), *extra]]
            where = f"{self.root} and {self.extra_root}" if extra else f"{self.root}"
            fill_cache(recs, desc=f"decoding {where} into {self.cache_dir}")
        infos: dict[str, dict] = {}
        size = self._size or self._resolve_sensor(items or [], infos)
        self._check_extra_sizes(extra, size, infos)

    def _check_trained_geometry(self, state: dict) -> None:
        """A test folder of another sensor than the checkpoint's: a warning (same aspect ratio) or an error
        (another one, unless ``allow_other_sensor``); recordings shorter than one clip: one warning with the count."""
        from eventtransact.deploy.geometry import GeometryWarning, clip_span_us, geometry_problems

        trained = state.get("sensor_size")
        fn = getattr(getattr(getattr(self, "trainer", None), "state", None), "fn", None)
        if not trained or getattr(fn, "value", fn) not in ("test", "predict"):
            return
        opt_in = "--data.allow_other_sensor=true"
        for message in geometry_problems(str(self.root), self.sensor_size, None, trained, None,
                                         self.allow_other_sensor, opt_in=opt_in):
            warnings.warn(message, GeometryWarning, stacklevel=2)
        span = clip_span_us(self.frames)
        items = self._split("test")
        short = [it for it in items if self._info(it)["t_end"] - self._info(it)["t_start"] < span]
        if short:
            warnings.warn(f"{len(short)} of {len(items)} test recording(s) under {self.root} are shorter than one "
                          f"clip ({span / 1e6:.2f} s), e.g. {short[0].rel}; the frames past their end are empty",
                          GeometryWarning, stacklevel=2)

    def load_state_dict(self, state: dict) -> None:
        """From a checkpoint: map this folder's classes to the checkpoint's class names by name.

        Same names in another order: labels follow the checkpoint's order. A class the checkpoint does not
        know, or a different number of classes, is an error naming both lists.
        """
        super().load_state_dict(state)
        self._check_trained_geometry(state)
        ckpt = list(state.get("classes") or [])
        if not ckpt or ckpt == list(self.classes):
            return
        used = sorted({it.class_name for s in self._index().values() for it in s})
        unknown = [c for c in used if c not in ckpt]
        if unknown or len(ckpt) != len(self.classes):
            raise ValueError(
                f"the checkpoint was trained on classes {ckpt}; this data module has {list(self.classes)}"
                + (f" and recordings of unknown class(es) {unknown}" if unknown else "")
                + ": pass the training classes (data.classes) in the checkpoint's order"
            )
        self.classes = ckpt
        self.datasets.clear()  # rebuilt with the checkpoint's label indices
