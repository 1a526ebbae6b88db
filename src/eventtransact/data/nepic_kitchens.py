"""N-EPIC Kitchens (Planamente et al. 2022): events simulated from EPIC-Kitchens-55, released as voxel grids.

Data: ``root/voxels_xy_3/<video_id>/event_<index:010d>.npy``, each a ``(3, H, W)`` float voxel grid (3
temporal bins of signed, polarity-weighted events) covering ``rgb_frames_per_voxel`` RGB frames, and
the MM-SADA split pickles ``D1_train.pkl`` ... ``D3_test.pkl`` (pandas DataFrames with ``video_id``,
``start_frame``, ``stop_frame``, ``verb_class``, ...). Kitchens: D1 = P08, D2 = P01, D3 = P22.

The module honours the base contract: :meth:`NEPICKitchensDataModule.recordings` gives one
:class:`~eventtransact.data.dataset.Recording` per action segment (its ``load`` returns the segment's
:class:`VoxelLoader`), the base checks the splits, and the validation fallback is the shared one
(:func:`~eventtransact.data.splits.val_fallback`). Only binning differs, since the data are voxel grids,
not events: :class:`VoxelClipDataset` has the base's item keys and clip sampling
(:mod:`eventtransact.data.clips`), in voxel units: a frame is the sum of ``k`` consecutive voxel grids
(``k = rho_voxels``; the twin view draws ``k`` with the twin augmentation's ``rho_scale``), frames
``spacing_voxels`` apart (both stated in microseconds by the module's ``frames``), and event drop becomes
a random drop of active (non-zero) voxels; cropping and resizing are the event path's
(:func:`~eventtransact.data.transforms.crop_resize`).

Segment to files. A segment's RGB frames ``start_frame .. stop_frame`` (1-based, as EPIC-Kitchens
numbers its frames) map to the voxel files that overlap them, ``(start_frame - 1) // r`` to
``(stop_frame - 1) // r`` inclusive, with ``r = rgb_frames_per_voxel`` (default 6): file ``i`` is taken to
cover the 0-based RGB frames ``[i r, (i + 1) r)``. How this was found: the N-EPIC release documents no
rate; the event loader of the Politecnico di Torino egocentric-vision code (the authors' group) indexes
``event_{:010d}.npy`` as ``(start_frame - 1) // rgb4e + i`` for ``i < (stop_frame - start_frame - 1) / rgb4e``
and its end-of-video fallback hard-codes ``% 6``, i.e. ``rgb4e = 6`` RGB frames (0.1 s at 60 fps) per
voxel file. That code takes ``floor(length / r)`` files from the first one where this module takes every
overlapping file (at most 2 more). Neither the value 6 nor the frame alignment could be checked against the
released files here (no voxel data was available): verify them on your copy (the number of files of a
video should be about its RGB frame count / ``r``).

Classes: the 8 verbs in MM-SADA's ``verb_class`` order (take, put, open, close, wash, cut, mix, pour;
checked against the ``verb`` column of the pickles: 0 get/take, 1 put/place, 2 open, 3 close,
4 wash/wipe/clean, 5 cut/chop, 6 mix/stir, 7 pour). The EventTransAct authors' loader used another order
(put, take, open, close, wash, cut, mix, pour, matched by substring in pre-cut folder names): class
indices of their checkpoints differ in the first two.

Channels: the 3 voxel bins are the 3 input channels (``in_chans = 3``, as the authors' loader fed them
to 3-channel ImageNet weights); no empty channel is added. Values are signed, so normalisation is
signed too (:func:`normalize_voxels`).
"""

from __future__ import annotations

import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eventtransact.data.base import EventDataModule
from eventtransact.data.clips import random_clip_centers, uniform_clip_centers
from eventtransact.data.dataset import ClipSampling, Recording
from eventtransact.data.splits import data_not_found, val_fallback
from eventtransact.data.transforms import FrameSpec, active_mean_scale, crop_resize

NEPIC_CLASSES = ("take", "put", "open", "close", "wash", "cut", "mix", "pour")
#: The class order of the EventTransAct authors' N-EPIC loader (for reading their checkpoints).
AUTHORS_CLASS_ORDER = ("put", "take", "open", "close", "wash", "cut", "mix", "pour")
DOMAINS = {"D1": "P08", "D2": "P01", "D3": "P22"}
VOXEL_DIR = "voxels_xy_3"
VOXEL_FILE = "event_{:010d}.npy"
PUBLISHED = (
    "https://github.com/EgocentricVision/N-EPIC-Kitchens (voxels: rsync -avhP "
    "rsync://vandaldata.polito.it/N-EPIC-Kitchens/voxels_xy_3 <root>); the split pickles at "
    "https://github.com/jonmun/MM-SADA_Domain_Adaptation_Splits"
)
LAYOUT = (
    "  root/voxels_xy_3/<video_id>/event_<index:010d>.npy   (3, H, W) voxel grids, e.g. P08_01/event_0000000000.npy\n"
    "  <annotations>/D1_train.pkl, D1_test.pkl, ..., D3_test.pkl  (MM-SADA splits; annotations defaults to root)"
)
#: Default frames: 16 frames at 224, the 3 voxel bins as the 3 channels, one voxel file (100 ms at the
#: default 6 RGB frames per voxel and 60 fps) apart and per frame.
VOXEL_FRAMES = FrameSpec(in_chans=3, spacing_us=100_000.0, rho_us=100_000.0)
_VOXEL_NAME = re.compile(r"^event_(\d+)\.npy$")


def parse_protocol(protocol: str) -> tuple[str, str]:
    """``"D1"`` -> (D1, D1); ``"D1->D2"`` (or ``D1-D2``) -> (D1, D2): train on the source's train split,
    test on the target's test split."""
    parts = [p.strip().upper() for p in re.split(r"->|-|>", protocol) if p.strip()]
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2 or any(p not in DOMAINS for p in parts):
        raise ValueError(f"protocol must be 'D1', 'D1->D2', 'D1->D3' (or any Dx->Dy of {sorted(DOMAINS)}), got {protocol!r}")
    return parts[0], parts[1]


def segment_voxels(start_frame: int, stop_frame: int, rgb_frames_per_voxel: int) -> tuple[int, int]:
    """The voxel files ``[first, stop)`` overlapping RGB frames ``start_frame .. stop_frame`` (1-based,
    inclusive), file ``i`` covering 0-based frames ``[i r, (i + 1) r)``."""
    if stop_frame < start_frame or start_frame < 1:
        raise ValueError(f"invalid RGB frame range {start_frame}..{stop_frame} (1-based, start <= stop)")
    r = int(rgb_frames_per_voxel)
    return (int(start_frame) - 1) // r, (int(stop_frame) - 1) // r + 1


def check_voxel_frames(frames: FrameSpec) -> None:
    """N-EPIC frames are sums of voxel grids: the event-count options of :class:`FrameSpec` are refused."""
    if frames.max_events is not None or frames.time_bins != 1:
        raise ValueError(f"frames.max_events={frames.max_events} / time_bins={frames.time_bins}: N-EPIC frames are "
                         "sums of voxel grids, not event counts; leave both at their defaults (null, 1)")


def voxel_steps(
    frames: FrameSpec, voxel_us: float, spacing_voxels: float | None, rho_voxels: int | None
) -> tuple[float, int]:
    """Frame spacing and window in voxel files: as given, else from ``frames.spacing_us`` / ``rho_us``
    (the window must be a whole number of voxel files)."""
    check_voxel_frames(frames)
    spacing = frames.spacing_us / voxel_us if spacing_voxels is None else spacing_voxels
    if rho_voxels is None:
        k = frames.rho_us / voxel_us
        if round(k) < 1 or abs(k - round(k)) > 1e-6 * max(1.0, k):
            raise ValueError(f"frames.rho_us={frames.rho_us} is not a whole number of voxel files of {voxel_us:g} us: "
                             "set rho_voxels, or rho_us to a multiple of the voxel duration")
        rho_voxels = round(k)
    return (int(spacing) if float(spacing).is_integer() else float(spacing)), int(rho_voxels)


def window_indices(centers: np.ndarray, k: int) -> np.ndarray:
    """Voxel indices ``(..., k)`` of windows of ``k`` voxels centred at ``centers`` (voxel units; voxel
    ``i`` spans ``[i, i + 1)``)."""
    start = np.floor(np.asarray(centers, dtype=np.float64) - k / 2.0 + 0.5).astype(np.int64)
    return start[..., None] + np.arange(int(k), dtype=np.int64)


def normalize_voxels(frames: np.ndarray, how: str, clip_max: float = 4.0) -> np.ndarray:
    """Signed normalisation in place: ``log1p`` -> sign(v) log(1 + |v|), ``clip`` -> clip(v, +-m) / m,
    ``binary`` -> sign(v), ``active_mean`` -> sign(v) log(1 + |v| / m) (``m`` the frame's mean non-zero |v|),
    ``none`` -> v."""
    if how == "active_mean":
        frames *= active_mean_scale(frames)
        how = "log1p"
    if how == "log1p":
        np.copysign(np.log1p(np.abs(frames)), frames, out=frames)
    elif how == "clip":
        np.clip(frames, -clip_max, clip_max, out=frames)
        frames *= 1.0 / clip_max
    elif how == "binary":
        np.sign(frames, out=frames)
    elif how != "none":
        raise ValueError(f"unknown normalisation {how!r}")
    return frames


def drop_active_voxels(grids: np.ndarray, fraction: float, rng: np.random.Generator) -> tuple[np.ndarray, int, int]:
    """Zero each active (non-zero) voxel with probability ``fraction``; returns (grids, dropped, active)."""
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"drop fraction must be in [0, 1], got {fraction}")
    active = grids != 0
    n_active = int(active.sum())
    if fraction == 0.0 or n_active == 0:
        return grids, 0, n_active
    drop = active & (rng.random(grids.shape, dtype=np.float32) < fraction)
    grids = np.where(drop, np.float32(0), grids)
    return grids, int(drop.sum()), n_active


def drop_voxel_box(grids: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Zero one random box covering ``fraction`` of the grid area, in every grid (``(..., H, W)``)."""
    if fraction <= 0.0:
        return grids
    H, W = grids.shape[-2:]
    side = math.sqrt(fraction)
    bh, bw = max(1, round(H * side)), max(1, round(W * side))
    y0, x0 = int(rng.integers(0, H - bh + 1)), int(rng.integers(0, W - bw + 1))
    grids = grids.copy()
    grids[..., y0 : y0 + bh, x0 : x0 + bw] = 0
    return grids


def drop_voxel_span(idx: np.ndarray, fraction: float, rng: np.random.Generator) -> np.ndarray:
    """Mask ``idx.shape`` of the voxels kept after dropping one random span of voxel indices covering
    ``fraction`` of the indices the clip spans."""
    keep = np.ones(idx.shape, dtype=bool)
    if fraction <= 0.0:
        return keep
    lo, hi = int(idx.min()), int(idx.max()) + 1
    length = max(1, round((hi - lo) * fraction))
    start = int(rng.integers(lo, max(lo, hi - length) + 1))
    return (idx < start) | (idx >= start + length)


@dataclass(frozen=True)
class VoxelSegment:
    """One labelled action segment: its video's voxel folder, its files ``[first, stop)``, the number of
    files the video has (windows reaching past the video's end count zeros), label and name."""

    folder: str
    first: int
    stop: int
    n_files: int
    label: int
    name: str


class VoxelLoader:
    """Loads voxel grids of one folder once per item (missing indices outside the video are zeros)."""

    def __init__(self, segment: VoxelSegment, shape: tuple[int, int, int]) -> None:
        self.segment = segment
        self.shape = shape
        self.grids: dict[int, np.ndarray] = {}

    def __call__(self, idx: np.ndarray) -> np.ndarray:
        """``idx`` ``(..., k)`` -> grids ``(..., k, 3, H, W)`` float32."""
        out = np.zeros((*idx.shape, *self.shape), dtype=np.float32)
        flat = out.reshape(-1, *self.shape)
        for j, i in enumerate(idx.reshape(-1).tolist()):
            if 0 <= i < self.segment.n_files:
                flat[j] = self._grid(i)
        return out

    def _grid(self, i: int) -> np.ndarray:
        if i not in self.grids:
            path = Path(self.segment.folder) / VOXEL_FILE.format(i)
            if not path.is_file():
                raise FileNotFoundError(f"{path}: voxel file missing (segment {self.segment.name}; the video has "
                                        f"files 0..{self.segment.n_files - 1})")
            grid = np.load(path)
            if grid.shape != self.shape:
                raise ValueError(f"{path}: voxel grid of shape {grid.shape}, expected {self.shape} (as the first file)")
            self.grids[i] = grid.astype(np.float32, copy=False)
        return self.grids[i]


def segment_recording(segment: VoxelSegment, grid_shape: tuple[int, int, int]) -> Recording:
    """The :class:`~eventtransact.data.dataset.Recording` of a segment: ``load()`` gives its :class:`VoxelLoader`."""
    return Recording(partial(VoxelLoader, segment, tuple(int(v) for v in grid_shape)), segment.label, segment.name)


class VoxelClipDataset(ClipSampling):
    """Clips of ``n`` frames from voxel-grid segments (their :func:`segment_recording` s, or the segments),
    with the same item keys as :class:`~eventtransact.data.dataset.ClipDataset`.

    Positions are in voxel units: frames ``spacing`` voxels apart, each the sum of ``rho`` voxel grids.
    ``train=True``: a random clip, and (with ``twin``) its twin at the same centres with
    ``k = max(1, round(rho * rho_scale))`` grids per frame and voxel drop; ``train=False``: ``n_clips``
    uniformly spaced clips ``(n_clips, n, 3, H, W)``. ``*_rho_us`` = ``k * voxel_us``.
    """

    def __init__(
        self,
        recordings: Sequence[Recording | VoxelSegment],
        grid_shape: tuple[int, int, int],
        spec: FrameSpec,
        *,
        spacing: float = 1,
        rho: int = 1,
        voxel_us: float = 100_000.0,
        **sampling: Any,
    ) -> None:
        super().__init__(spec, **sampling)  # train, seed, twin, view_aug, spatial, n_clips: see ClipSampling
        check_voxel_frames(spec)
        if sampling.get("mix") is not None:
            raise ValueError("VoxelClipDataset: mix works on events, and voxel grids hold none; leave it unset")
        self.grid_shape = tuple(int(v) for v in grid_shape)
        self.recordings = [segment_recording(r, self.grid_shape) if isinstance(r, VoxelSegment) else r
                           for r in recordings]
        self.sensor_size = (self.grid_shape[2], self.grid_shape[1])
        self.spacing = spacing
        self.rho = int(rho)
        self.voxel_us = float(voxel_us)

    def __len__(self) -> int:
        return len(self.recordings)

    def _to_input(self, grids: np.ndarray, spatial: dict | None = None) -> torch.Tensor:
        """Windows ``(n, k, 3, H, W)`` -> model input ``(n, 3, img, img)``."""
        frames = normalize_voxels(grids.sum(axis=1), self.spec.normalize, self.spec.clip_max)
        x = crop_resize(torch.from_numpy(np.ascontiguousarray(frames)), self.spec.img_size, spatial)
        return x.contiguous()

    def __getitem__(self, item: int | tuple[int, int]) -> dict:
        epoch, index = item if isinstance(item, tuple) else (0, item)
        load = self.recordings[index].load()  # a VoxelLoader: the segment's grids, each file read once per item
        seg = load.segment
        n = self.spec.n_frames
        out = {"label": seg.label, "index": index}
        if not self.train:
            centers = uniform_clip_centers(seg.first, seg.stop, n, self.spacing, self.rho, self.n_clips)
            x = self._to_input(load(window_indices(centers.reshape(-1), self.rho)))  # (n_clips * n, 3, img, img)
            out["clip"] = x.reshape(self.n_clips, n, *x.shape[1:])
            out["centers"] = torch.from_numpy(centers)
            out["centers_us"] = torch.from_numpy(centers * self.voxel_us)
            return out
        rng = self.rng_for(epoch, index)
        centers = random_clip_centers(rng, seg.first, seg.stop, n, self.spacing, self.rho)
        out["centers"] = torch.from_numpy(centers)
        out["centers_us"] = torch.from_numpy(centers * self.voxel_us)
        spatial = self.spatial.sample(rng, self.sensor_size) if self.spatial is not None else None
        for key, _aug, params in self.views(rng):
            k = max(1, int(round(self.rho * params["rho_scale"])))
            idx = window_indices(centers, k)  # (n, k)
            grids = load(idx)
            if params["time_drop"] > 0:
                grids = grids * drop_voxel_span(idx, params["time_drop"], rng)[..., None, None, None]
            grids = drop_voxel_box(grids, params["area_drop"], rng)
            grids, dropped, active = drop_active_voxels(grids, params["drop"], rng)
            out[key] = self._to_input(grids, spatial)
            out[f"{key}_rho_us"] = float(k * self.voxel_us)
            out[f"{key}_dropped"] = float(dropped / active) if active else 0.0
        return out


#: The globals the MM-SADA split pickles need (found by reading all six): a DataFrame, its block
#: manager and indexes, and numpy arrays; and those of the same table written by pandas 3 (``to_pickle``:
#: string columns, blocks rebuilt by pandas' own unpickle helpers). Nothing else is rebuilt, so a crafted
#: pickle cannot run code.
SPLIT_PICKLE_GLOBALS = frozenset({
    ("pandas.core.frame", "DataFrame"),
    ("pandas.core.internals.managers", "BlockManager"),
    ("pandas.core.indexes.base", "Index"),
    ("pandas.core.indexes.base", "_new_Index"),
    ("pandas.core.indexes.range", "RangeIndex"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),  # the same function, as numpy >= 2 names it
    # written by pandas 3
    ("pandas", "DataFrame"),
    ("pandas", "Index"),
    ("pandas", "RangeIndex"),
    ("pandas", "StringDtype"),
    ("pandas.arrays", "StringArray"),
    ("pandas._libs.arrays", "__pyx_unpickle_NDArrayBacked"),
    ("pandas._libs.internals", "_unpickle_block"),
    ("numpy._core.numeric", "_frombuffer"),
    ("builtins", "slice"),
})


#: Bounds on a split pickle and the table it may build (the published ones: at most 294 KB, 3,897 rows, 13 columns).
SPLIT_PICKLE_MAX_BYTES = 64 << 20
SPLIT_MAX_ROWS = 1_000_000
SPLIT_MAX_COLUMNS = 256
SPLIT_MAX_TABLE_BYTES = 512 << 20
#: The allow-listed globals a split pickle may call (REDUCE), and those it may instantiate empty (NEWOBJ, then
#: BUILD): the published files and pandas 3's ``to_pickle`` do nothing else. Calling a class directly
#: (``DataFrame(0, index=range(10**9))``) or ``ndarray(shape)`` is refused before anything is built.
_SPLIT_CALLS = frozenset({"_reconstruct", "dtype", "_new_Index", "_frombuffer", "slice", "StringDtype", "BlockManager",
                          "__pyx_unpickle_NDArrayBacked", "_unpickle_block"})
_SPLIT_NEW = frozenset({"DataFrame", "BlockManager"})
_REFUSED_OPS = frozenset({"INST", "OBJ", "EXT1", "EXT2", "EXT4", "PERSID", "BINPERSID", "NEWOBJ_EX"})


class _SplitPickleRefused(Exception):
    """A split pickle's opcodes do something a published split file never does."""


def _scan_split_pickle(data: bytes) -> None:
    """Walk the opcodes of ``data`` with a symbolic stack: refuse (:class:`_SplitPickleRefused`) a call or an
    empty instantiation of anything but :data:`_SPLIT_CALLS` / :data:`_SPLIT_NEW`, before anything is unpickled."""
    import pickletools

    stack: list = []
    marks: list[int] = []
    memo: dict = {}
    strings = {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "STRING", "BINSTRING",
               "SHORT_BINSTRING"}
    for op, arg, pos in pickletools.genops(data):
        name = op.name
        if name in _REFUSED_OPS:
            raise _SplitPickleRefused(f"the opcode {name} at byte {pos}")
        if name == "MARK":
            marks.append(len(stack))
            continue
        if name in ("MEMOIZE", "PUT", "BINPUT", "LONG_BINPUT"):
            memo[len(memo) if name == "MEMOIZE" else arg] = stack[-1] if stack else None
            continue
        if name in ("GET", "BINGET", "LONG_BINGET"):
            stack.append(memo.get(arg))
            continue
        if name == "GLOBAL":
            stack.append(("global", str(arg).split(" ", 1)[-1]))
            continue
        if name == "STACK_GLOBAL":
            qual = stack.pop() if stack else None
            if stack:
                stack.pop()
            stack.append(("global", qual[1] if isinstance(qual, tuple) and qual[0] == "str" else None))
            continue
        if name in ("REDUCE", "NEWOBJ"):
            if len(stack) < 2:
                raise _SplitPickleRefused(f"a malformed {name} at byte {pos}")
            stack.pop()
            target = stack.pop()
            allowed = _SPLIT_CALLS if name == "REDUCE" else _SPLIT_NEW
            if not (isinstance(target, tuple) and target[0] == "global" and target[1] in allowed):
                what = target[1] if isinstance(target, tuple) and target[0] == "global" else "a built object"
                verb = "calls" if name == "REDUCE" else "instantiates"
                raise _SplitPickleRefused(f"{verb} {what} at byte {pos} (a split pickle {verb} only "
                                          f"{', '.join(sorted(allowed))})")
            stack.append(("obj",))
            continue
        before = op.stack_before
        if pickletools.markobject in before:
            k = marks.pop() if marks else 0
            del stack[k:]
            extra = before.index(pickletools.markobject)
        else:
            extra = len(before)
        if extra:
            del stack[-extra:]
        for _ in op.stack_after:
            stack.append(("str", arg) if name in strings else ("obj",))


def _guarded(name: str, func):
    """``func`` (one of :data:`_SPLIT_CALLS`) with its arguments bounded: no array, range or block beyond the
    split bounds is made."""
    import numpy as np

    def count(shape) -> int:
        n = 1
        for d in (shape if isinstance(shape, (tuple, list)) else (shape,)):
            n *= int(d)
        return n

    def reconstruct(cls, shape, dtype, *rest):
        if count(shape) > SPLIT_MAX_ROWS * SPLIT_MAX_COLUMNS:
            raise _SplitPickleRefused(f"an array of shape {shape}")
        return func(cls, shape, dtype, *rest)

    def dtype(*args, **kwargs):
        out = func(*args, **kwargs)
        if out.itemsize > 1 << 16:
            raise _SplitPickleRefused(f"a dtype of {out.itemsize} bytes per item")
        return out

    def new_index(cls, d):
        if isinstance(d, dict) and "stop" in d:
            r = range(int(d.get("start", 0) or 0), int(d["stop"]), int(d.get("step", 1) or 1))
            if len(r) > SPLIT_MAX_ROWS:
                raise _SplitPickleRefused(f"an index of {len(r):,} rows (at most {SPLIT_MAX_ROWS:,})")
        data = d.get("data") if isinstance(d, dict) else None
        if data is not None and len(data) > SPLIT_MAX_ROWS:
            raise _SplitPickleRefused(f"an index of {len(data):,} rows (at most {SPLIT_MAX_ROWS:,})")
        return func(cls, d)

    def unpickle_block(values, placement, ndim):
        n = len(range(*placement.indices(SPLIT_MAX_COLUMNS + 1))) if isinstance(placement, slice) else len(placement)
        if n > SPLIT_MAX_COLUMNS or (isinstance(placement, slice) and (placement.stop or 0) > SPLIT_MAX_COLUMNS):
            raise _SplitPickleRefused(f"a block placed over more than {SPLIT_MAX_COLUMNS} columns")
        return func(values, placement, ndim)

    def frombuffer(buf, dt, shape, order):
        if count(shape) * np.dtype(dt).itemsize > len(memoryview(buf).cast("B")):
            raise _SplitPickleRefused(f"an array of shape {shape} over {len(buf)} bytes")
        return func(buf, dt, shape, order)

    return {"_reconstruct": reconstruct, "dtype": dtype, "_new_Index": new_index,
            "_unpickle_block": unpickle_block, "_frombuffer": frombuffer}.get(name, func)


def _check_table(df, path: Path) -> None:
    """The unpickled table within the split bounds, its blocks consistent with its shape."""
    rows, cols = df.shape
    if rows > SPLIT_MAX_ROWS or cols > SPLIT_MAX_COLUMNS:
        raise ValueError(f"{path}: a split table of {rows:,} rows x {cols:,} columns is beyond the limit "
                         f"{SPLIT_MAX_ROWS:,} x {SPLIT_MAX_COLUMNS}")
    try:
        df._mgr._verify_integrity()
        size = int(df.memory_usage(index=True, deep=False).sum())
    except Exception as err:  # noqa: BLE001 - any inconsistency of a hostile table
        raise ValueError(f"{path}: the split table is inconsistent ({type(err).__name__}: "
                         f"{str(err).splitlines()[0] if str(err) else ''})") from None
    if size > SPLIT_MAX_TABLE_BYTES:
        raise ValueError(f"{path}: the split table holds {size:,} bytes, beyond the limit {SPLIT_MAX_TABLE_BYTES:,}")


def read_split_pickle(path: str | Path) -> Any:
    """Unpickle a split file admitting only :data:`SPLIT_PICKLE_GLOBALS` (``pd.read_pickle`` would run
    whatever the file names), called only as the published files call them (:func:`_scan_split_pickle`) and with
    bounded arguments; the result must be a pandas DataFrame within :data:`SPLIT_MAX_ROWS` x
    :data:`SPLIT_MAX_COLUMNS` and :data:`SPLIT_MAX_TABLE_BYTES`. Every error is a ``ValueError`` naming the file
    (and the refused global or call)."""
    import pickle

    import pandas as pd

    path = Path(path)

    class _SplitUnpickler(pickle.Unpickler):
        def find_class(self, module: str, name: str) -> Any:
            if (module, name) not in SPLIT_PICKLE_GLOBALS:
                raise pickle.UnpicklingError(f"{module}.{name}")
            return _guarded(name, super().find_class(module, name))

    try:
        size = path.stat().st_size
        if size > SPLIT_PICKLE_MAX_BYTES:
            raise ValueError(f"{path}: {size:,} bytes, more than a split pickle's limit {SPLIT_PICKLE_MAX_BYTES:,}")
        data = path.read_bytes()
    except OSError as err:
        raise ValueError(f"{path}: cannot be read ({err.strerror or err})") from None
    try:
        _scan_split_pickle(data)
    except _SplitPickleRefused as err:
        raise ValueError(f"{path}: refused to unpickle: it {err}") from None
    except Exception as err:  # noqa: BLE001 - pickletools on a damaged file: any error is the file's
        raise ValueError(f"{path}: not a readable split pickle ({type(err).__name__}: {err})") from None
    try:
        df = _SplitUnpickler(io.BytesIO(data)).load()
    except pickle.UnpicklingError as err:
        raise ValueError(
            f"{path}: refused to unpickle {err}: a split pickle holds only a pandas DataFrame "
            f"(allowed: {sorted('.'.join(g) for g in SPLIT_PICKLE_GLOBALS)})"
        ) from None
    except _SplitPickleRefused as err:
        raise ValueError(f"{path}: refused to unpickle: it builds {err}") from None
    except MemoryError:
        raise ValueError(f"{path}: the split pickle builds more than memory holds") from None
    except Exception as err:  # noqa: BLE001 - a damaged file fails anywhere in pandas or numpy
        text = str(err).splitlines()[0] if str(err) else ""
        raise ValueError(f"{path}: not a readable split pickle ({type(err).__name__}: {text[:200]})") from None
    if not isinstance(df, pd.DataFrame):
        raise ValueError(f"{path}: expected a pandas DataFrame, found {type(df).__name__}")
    _check_table(df, path)
    return df


class NEPICKitchensDataModule(EventDataModule):
    """N-EPIC Kitchens voxel grids with the paper's protocols.

    Args:
        root: the folder holding ``voxels_xy_3/``.
        protocol: ``D1`` (train D1, test D1), ``D1->D2`` or ``D1->D3`` (train D1, test the other kitchen).
        annotations: folder of the MM-SADA split pickles (default: ``root``).
        rgb_frames_per_voxel: RGB frames covered by one voxel file (default 6; see the module docstring
            for the evidence and what could not be checked).
        fps: RGB frame rate, for the ``*_us`` keys (EPIC-Kitchens-55: 60).
        spacing_voxels, rho_voxels: frame spacing and window in voxel files; the module's ``frames`` then
            states them in microseconds (``spacing_us = spacing_voxels * voxel_us``). ``null``: taken from
            ``frames.spacing_us`` / ``frames.rho_us`` (the window a whole number of voxel files).
        val_fraction, split_seed: share of the source kitchen's training *videos* held out for validation
            (seeded); 0: validation runs on the training segments without augmentation (never the test set,
            :func:`~eventtransact.data.splits.val_fallback`).
        frames: ``n_frames``, ``img_size``, ``normalize`` (signed), the spacing and window; ``in_chans`` must be 3.
        (other arguments: see :class:`~eventtransact.data.base.EventDataModule`)
    """

    classes = NEPIC_CLASSES
    sensor_size = (456, 256)  # until the first voxel file is read (the authors' loader: 256 x 456)

    def __init__(
        self,
        root: str = "data/N-EPIC-Kitchens",
        protocol: str = "D1",
        annotations: str | None = None,
        rgb_frames_per_voxel: int = 6,
        fps: float = 60.0,
        spacing_voxels: float | None = 1,
        rho_voxels: int | None = 1,
        val_fraction: float = 0.1,
        split_seed: int = 0,
        frames: FrameSpec = VOXEL_FRAMES,
        **kwargs,
    ) -> None:
        super().__init__(root=root, frames=frames, **kwargs)
        for name in ("denoise_us", "event_transform", "mix"):
            if getattr(self, name) is not None:
                raise ValueError(f"{type(self).__name__}: {name} works on events, and N-EPIC Kitchens ships voxel "
                                 f"grids, not events; leave {name} unset")
        if frames.in_chans != 3:
            raise ValueError(
                f"N-EPIC voxel grids have 3 temporal bins, used as the 3 input channels: set frames.in_chans: 3 "
                f"(got {frames.in_chans})"
            )
        for name, v in (("rgb_frames_per_voxel", rgb_frames_per_voxel), ("rho_voxels", rho_voxels)):
            if v is not None and (int(v) != v or v < 1):
                raise ValueError(f"{name} must be an integer >= 1, got {v}")
        if spacing_voxels is not None and not spacing_voxels > 0:
            raise ValueError(f"spacing_voxels must be > 0, got {spacing_voxels}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        if not 0.0 <= val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
        self.source, self.target = parse_protocol(protocol)
        self.protocol = protocol
        self.annotations = Path(annotations).expanduser() if annotations else self.root
        self.rgb_frames_per_voxel = int(rgb_frames_per_voxel)
        self.fps = float(fps)
        self.spacing_voxels, self.rho_voxels = voxel_steps(frames, self.voxel_us, spacing_voxels, rho_voxels)
        # the frames state the spacing and window in use
        self.frames = replace(frames, spacing_us=self.spacing_voxels * self.voxel_us,
                              rho_us=self.rho_voxels * self.voxel_us)
        self.val_fraction = val_fraction
        self.split_seed = split_seed
        self._splits: dict[str, list[VoxelSegment]] | None = None
        self._shape: tuple[int, int, int] | None = None

    @property
    def voxel_us(self) -> float:
        """Duration of one voxel file in microseconds."""
        return self.rgb_frames_per_voxel / self.fps * 1e6

    @property
    def voxel_dir(self) -> Path:
        return self.root / VOXEL_DIR

    # -- reading the splits --------------------------------------------------------------------
    def _table(self, domain: str, split: str):
        import pandas as pd

        path = self.annotations / f"{domain}_{split}.pkl"
        if not path.is_file():
            raise data_not_found(type(self).__name__, path, LAYOUT, PUBLISHED)
        df = read_split_pickle(path)
        if not isinstance(df, pd.DataFrame):
            raise ValueError(f"{path}: expected a pandas DataFrame, found {type(df).__name__}")
        need = {"video_id", "start_frame", "stop_frame", "verb_class"}
        missing = sorted(need - set(getattr(df, "columns", ())))
        if missing:
            raise ValueError(f"{path}: missing column(s) {missing}; has {list(getattr(df, 'columns', []))}")
        bad = df[(df["verb_class"] < 0) | (df["verb_class"] >= len(self.classes))]
        if len(bad):
            raise ValueError(f"{path}: verb_class {int(bad['verb_class'].iloc[0])} outside 0-{len(self.classes) - 1}")
        return df

    def _files_of(self, video: str, memo: dict[str, int]) -> int:
        """Number of voxel files of ``video`` (1 + the largest index present), kept in ``memo``."""
        if video not in memo:
            folder = self.voxel_dir / video
            if not folder.is_dir():
                raise data_not_found(type(self).__name__, folder, LAYOUT, PUBLISHED)
            idx = [int(m.group(1)) for p in folder.iterdir() if (m := _VOXEL_NAME.match(p.name))]
            if not idx:
                raise FileNotFoundError(f"{folder}: no event_<index>.npy voxel files")
            memo[video] = max(idx) + 1
        return memo[video]

    def _segments(self, df, tag: str, memo: dict[str, int]) -> list[VoxelSegment]:
        out = []
        for row in df.itertuples(index=False):
            video = str(row.video_id)
            n_files = self._files_of(video, memo)
            first, stop = segment_voxels(int(row.start_frame), int(row.stop_frame), self.rgb_frames_per_voxel)
            first = min(first, n_files - 1)
            stop = max(min(stop, n_files), first + 1)
            uid = getattr(row, "uid", f"{row.start_frame}")
            name = f"{tag}/{video}/{uid}_{self.classes[int(row.verb_class)]}"
            out.append(VoxelSegment(str(self.voxel_dir / video), first, stop, n_files, int(row.verb_class), name))
        return out

    def _index(self) -> dict[str, list[VoxelSegment]]:
        if self._splits is None:
            self._splits = self._build_index()
        return self._splits

    def _build_index(self) -> dict[str, list[VoxelSegment]]:
        """The segments of the three splits (assigns nothing; :meth:`_index` keeps them)."""
        if not self.voxel_dir.is_dir():
            raise data_not_found(type(self).__name__, self.voxel_dir, LAYOUT, PUBLISHED)
        train = self._table(self.source, "train")
        test = self._table(self.target, "test")
        videos = sorted(set(train["video_id"]))
        n_val = min(math.floor(len(videos) * self.val_fraction + 0.5), len(videos) - 1)
        order = np.random.default_rng([int(self.split_seed), 31]).permutation(len(videos))
        val_videos = {videos[i] for i in order[:n_val]}
        is_val = train["video_id"].isin(val_videos)
        memo: dict[str, int] = {}
        return {
            "train": self._segments(train[~is_val], f"{self.source}_train", memo),
            "val": self._segments(train[is_val], f"{self.source}_train", memo),
            "test": self._segments(test, f"{self.target}_test", memo),
        }

    def segments(self, split: str) -> list[VoxelSegment]:
        """The action segments of ``split`` (``val`` is empty with ``val_fraction: 0``)."""
        return self._index()[split]

    def recordings(self, split: str) -> list[Recording]:
        """One :class:`~eventtransact.data.dataset.Recording` per segment of ``split`` (its ``load`` gives the
        segment's :class:`VoxelLoader`); no validation videos: the training segments (never the test set)."""
        recs = [segment_recording(seg, self.grid_shape) for seg in self.segments(split)]
        return val_fallback(self, split, recs)

    @property
    def grid_shape(self) -> tuple[int, int, int]:
        """``(3, H, W)`` of the voxel grids, from the first file of the training split."""
        if self._shape is None:
            self._shape = _grid_shape(self._index()["train"][0])
            self.sensor_size = (self._shape[2], self._shape[1])
        return self._shape

    # -- Lightning hooks -----------------------------------------------------------------------
    def prepare_data(self) -> None:
        """Check the voxel folder, the split pickles, every video folder the protocol needs and the first
        voxel grid. Assigns nothing (Lightning runs it on one process only); ``setup`` builds the index."""
        splits = self._splits if self._splits is not None else self._build_index()
        if self._shape is None:
            _grid_shape(splits["train"][0])

    def make_dataset(self, split: str) -> VoxelClipDataset:
        """The base's dataset of ``split`` (its checks and view settings), binned from voxel grids."""
        clips = super().make_dataset(split)
        return VoxelClipDataset(
            clips.recordings,
            self.grid_shape,
            self.frames,
            train=clips.train,
            spacing=self.spacing_voxels,
            rho=self.rho_voxels,
            voxel_us=self.voxel_us,
            seed=clips.seed,
            twin=clips.twin,
            view_aug=clips.view_aug,
            spatial=clips.spatial,
            n_clips=clips.n_clips,
        )


def _grid_shape(seg: VoxelSegment) -> tuple[int, int, int]:
    """``(3, H, W)`` of the voxel grid at the start of ``seg``; another shape is an error naming the file."""
    path = Path(seg.folder) / VOXEL_FILE.format(seg.first)
    shape = tuple(np.load(path, mmap_mode="r").shape)
    if len(shape) != 3 or shape[0] != 3:
        raise ValueError(f"{path}: voxel grid of shape {shape}, expected (3, H, W)")
    return int(shape[0]), int(shape[1]), int(shape[2])
