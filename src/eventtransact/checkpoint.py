"""Load a trained model with everything needed to feed it: classes, sensor and frame settings.

Checkpoints are read with ``torch.load(..., weights_only=True)``: only tensors, plain containers and
the few project types a checkpoint holds (:data:`CHECKPOINT_TYPES`) are rebuilt, so a crafted file
cannot run code (:func:`read_checkpoint`).
"""

from __future__ import annotations

import pathlib
import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from eventtransact.data.transforms import EventAugment, EventCutMix, FrameSpec, SpatialAugment
from eventtransact.models import VTN, VideoClassifier

#: The model classes a checkpoint's ``model_config`` may name (``vtn_config`` is the VTN's).
MODEL_CLASSES = {"VideoClassifier": VideoClassifier}

#: The non-tensor types a checkpoint of this project may hold: a data module made in Python keeps its
#: frame/augmentation dataclasses and a ``pathlib`` root in ``datamodule_hyper_parameters``.
CHECKPOINT_TYPES: tuple[type, ...] = (FrameSpec, EventAugment, SpatialAugment, EventCutMix, pathlib.PosixPath,
                                      pathlib.WindowsPath)


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: refused by the safe loader, or missing or holding bad entries."""


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu", *, mmap: bool = False) -> dict[str, Any]:
    """The dictionary stored in the checkpoint at ``path``, loaded with ``weights_only=True`` (``mmap``:
    tensors memory-mapped, for a cheap look at the other entries).

    Raises :class:`CheckpointError` (naming the file and the refused object) when the file holds
    anything beyond tensors, plain containers and :data:`CHECKPOINT_TYPES`.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        with torch.serialization.safe_globals(list(CHECKPOINT_TYPES)):
            ckpt = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as err:
        reason = _refusal(str(err))
        raise CheckpointError(
            f"{path}: refused to load: the file holds {reason}, which is not a tensor, a plain container or one "
            f"of {[t.__name__ for t in CHECKPOINT_TYPES]} (a checkpoint written by `eventtransact fit` holds "
            "nothing else; the file may run code when unpickled, so it is not loaded)"
        ) from None
    except (RuntimeError, EOFError, OSError) as err:
        raise CheckpointError(f"{path}: not a readable PyTorch checkpoint ({err})") from None
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"{path}: expected a checkpoint dictionary, found {type(ckpt).__name__}")
    return ckpt


def _refusal(message: str) -> str:
    """What torch's weights-only error says was refused (e.g. ``the global posix.system``)."""
    m = re.search(r"GLOBAL ([\w.]+)", message)
    if m:
        return f"the global {m.group(1)}"
    for line in message.splitlines():
        if "WeightsUnpickler error:" in line or line.lower().startswith("unsupported"):
            return line.split("error:", 1)[-1].strip().rstrip(".")
    return "an object the safe loader refuses"


@dataclass(frozen=True)
class TrainedModel:
    """A trained model (a VTN, or a :class:`~eventtransact.models.VideoClassifier` baseline) in eval mode and
    how its training clips were made."""

    model: VTN | VideoClassifier
    classes: tuple[str, ...]
    frames: FrameSpec
    sensor_size: tuple[int, int]
    path: str
    denoise_us: float | None = None  # the background-activity filter of training (None: off)


def _entry(mapping: dict, key: str, where: str, path: Path) -> Any:
    if not isinstance(mapping, dict) or key not in mapping or mapping[key] is None:
        raise CheckpointError(f"{path}: missing checkpoint entry {where}[{key!r}] (written by `eventtransact fit`)")
    return mapping[key]


def check_finite(state: dict[str, torch.Tensor], path: str | Path) -> None:
    """Raise :class:`CheckpointError` naming the first tensor of ``state`` holding NaN or Inf."""
    for name, value in state.items():
        if torch.is_tensor(value) and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise CheckpointError(f"{path}: tensor {name!r} holds {bad} non-finite value(s) (NaN/Inf); refusing it")


def _frames(value: Any, path: Path) -> FrameSpec:
    if isinstance(value, FrameSpec):
        return value
    if isinstance(value, dict):
        try:
            return FrameSpec(**value)
        except (TypeError, ValueError) as err:
            raise CheckpointError(f"{path}: bad datamodule_hyper_parameters['frames'] {value!r}: {err}") from None
    raise CheckpointError(f"{path}: datamodule_hyper_parameters['frames'] is a {type(value).__name__}, "
                          "expected a FrameSpec or its fields")


def load_trained(path: str | Path, map_location: str | torch.device = "cpu") -> TrainedModel:
    """Rebuild the model of a checkpoint written by ``eventtransact fit`` and load its weights.

    Every fact comes from the checkpoint, none is defaulted: ``vtn_config``, ``state_dict``, the data
    module's ``frames`` (``datamodule_hyper_parameters``) and its ``classes`` and ``sensor_size`` (the
    entry named after its class, ``datamodule_hparams_name`` aside). A missing entry or a non-finite
    weight raises :class:`CheckpointError` naming it.
    """
    path = Path(path)
    ckpt = read_checkpoint(path, map_location)
    if "vtn_config" in ckpt:
        config = dict(ckpt["vtn_config"])
        config["pretrained_path"] = None  # the weights come from the checkpoint
        config["pretrained"] = False  # nothing is fetched from a model hub either
        build = VTN
    elif "model_config" in ckpt:
        config = dict(ckpt["model_config"])
        name = config.pop("class", None)
        if name not in MODEL_CLASSES:
            raise CheckpointError(f"{path}: checkpoint['model_config'] names the model class {name!r}; "
                                  f"expected one of {sorted(MODEL_CLASSES)}")
        build = MODEL_CLASSES[name]
    else:
        raise CheckpointError(f"{path}: not an EventTransAct checkpoint (it has no vtn_config or model_config entry)")
    full_state = _entry(ckpt, "state_dict", "checkpoint", path)
    state = {k.removeprefix("model."): v for k, v in full_state.items() if k.startswith("model.")}
    if not state:
        raise CheckpointError(f"{path}: checkpoint['state_dict'] holds no 'model.*' weights")
    check_finite(state, path)
    try:
        model = build(**config)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"{path}: the stored model configuration does not build a {build.__name__}: {err}") from None
    model.load_state_dict(state)
    model.eval()
    dm_hp = _entry(ckpt, "datamodule_hyper_parameters", "checkpoint", path)
    frames = _frames(_entry(dm_hp, "frames", "checkpoint['datamodule_hyper_parameters']", path), path)
    dm_name = _datamodule_state_key(ckpt, path)
    dm_state = ckpt[dm_name]
    where = f"checkpoint[{dm_name!r}]"
    classes = tuple(str(c) for c in _entry(dm_state, "classes", where, path))
    sensor = tuple(_entry(dm_state, "sensor_size", where, path))
    if len(classes) != model.num_classes:
        raise CheckpointError(f"{path}: {where}['classes'] names {len(classes)} classes, the model has "
                              f"{model.num_classes} outputs")
    if len(sensor) != 2:
        raise CheckpointError(f"{path}: {where}['sensor_size'] is {list(sensor)}, expected [width, height]")
    denoise = dm_hp.get("denoise_us")
    if denoise is not None:
        from eventtransact.events.filters import check_filter_us

        try:
            check_filter_us(denoise, "denoise_us")
        except ValueError:
            raise CheckpointError(f"{path}: datamodule_hyper_parameters['denoise_us'] is {denoise!r}, expected a "
                                  "number of microseconds >= 1 or null") from None
    return TrainedModel(model=model, classes=classes, frames=frames, sensor_size=(int(sensor[0]), int(sensor[1])),
                        path=str(path), denoise_us=None if denoise is None else float(denoise))


def _datamodule_state_key(ckpt: dict, path: Path) -> str:
    """The key of the data module's state (Lightning stores it under the data module's class name)."""
    class_path = (ckpt.get("datamodule_hyper_parameters") or {}).get("_class_path")
    if isinstance(class_path, str) and class_path.rsplit(".", 1)[-1] in ckpt:
        return class_path.rsplit(".", 1)[-1]
    found = [k for k, v in ckpt.items() if k.endswith("DataModule") and isinstance(v, dict)]
    if len(found) != 1:
        raise CheckpointError(f"{path}: missing checkpoint entry for the data module's state (classes, sensor_size): "
                              f"expected one '<Name>DataModule' entry, found {found or 'none'}")
    return found[0]
