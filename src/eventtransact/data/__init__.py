"""Data: clip sampling, views and augmentations, the base data module and the data set modules.

Names are imported on first use, so ``from eventtransact.data.transforms import ...`` (the streaming and
picture commands) does not import Lightning.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "EventDataModule": "base",
    "cached_loader": "cache",
    "fill_cache": "cache",
    "random_clip_centers": "clips",
    "uniform_clip_centers": "clips",
    "ClipDataset": "dataset",
    "EpochSampler": "dataset",
    "Recording": "dataset",
    "ShardSampler": "dataset",
    "DVSGestureDataModule": "dvs_gesture",
    "EventFolderDataModule": "folder",
    "NEPICKitchensDataModule": "nepic_kitchens",
    "VoxelClipDataset": "nepic_kitchens",
    "NMNISTDataModule": "nmnist",
    "SyntheticGesturesDataModule": "synthetic",
    "TonicDataModule": "tonic",
    "EventAugment": "transforms",
    "EventCutMix": "transforms",
    "FrameSpec": "transforms",
    "SpatialAugment": "transforms",
    "make_clip": "transforms",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"eventtransact.data.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'eventtransact.data' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
