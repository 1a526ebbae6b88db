"""Load a trained model with everything needed to feed it: classes, sensor and frame settings; or start a new
fit from a trained model's weights (:func:`init_from_checkpoint`).

Checkpoints are read with ``torch.load(..., weights_only=True)``: only tensors, plain containers and
the few project types a checkpoint holds (:data:`CHECKPOINT_TYPES`) are rebuilt, so a crafted file
cannot run code (:func:`read_checkpoint`).
"""

from __future__ import annotations

import fnmatch
import pathlib
import pickle
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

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


@dataclass(frozen=True)
class InitReport:
    """What :func:`init_from_checkpoint` put into a model: ``loaded`` of its ``total`` tensors came from ``path``;
    the others keep their fresh initialisation and are listed by why."""

    path: str
    loaded: int
    total: int
    classifier: list[str] = field(default_factory=list)  # left out: see ``file_classes``
    excluded: list[str] = field(default_factory=list)  # left out: matched by ``exclude``
    new: list[str] = field(default_factory=list)  # in the model, not in the file
    mismatched: list[str] = field(default_factory=list)  # "name: file (..) vs model (..)"
    unused: int = 0  # tensors of the file the model has no place for
    file_classes: list[str] | None = None  # the classes the file was trained on (None: it does not say)
    classes_match: bool = False  # ... the new model's, in the same order: the classifier is carried over

    def __str__(self) -> str:
        def some(keys: list[str]) -> str:
            return ", ".join(keys[:4]) + (f", ... ({len(keys)})" if len(keys) > 4 else "")

        why = "the file records no classes" if self.file_classes is None else "trained on other classes"
        parts = [f"initialised from {self.path}: {self.loaded} of {self.total} tensors loaded"]
        parts += [f"{what}: {some(keys)}" for what, keys in (
            (f"the classifier left out ({why})", self.classifier),
            ("excluded", self.excluded), ("not in the file", self.new), ("another shape", self.mismatched)) if keys]
        if self.unused:
            parts.append(f"{self.unused} tensor(s) of the file unused")
        return "; ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        """The report as plain data (stored in the checkpoints of the fit it started)."""
        return asdict(self)


def classifier_keys(model: nn.Module) -> list[str]:
    """The state-dict keys of the layer that gives ``model``'s logits (its ``classifier_name``: the VTN's
    ``head.fc2``, R3D-18's ``net.model.fc``, S3D's ``net.model.classifier.1``)."""
    name = getattr(model, "classifier_name", None)
    if not isinstance(name, str):
        raise ValueError(f"{type(model).__name__} does not name its classifier layer (classifier_name)")
    return [f"{name}.{k}" for k, _ in model.get_submodule(name).named_parameters(recurse=False)]


def check_exclude(model: nn.Module, exclude: Sequence[str]) -> None:
    """Raise ``ValueError`` for a glob pattern of ``exclude`` that matches no key of ``model``'s state dict."""
    own = list(model.state_dict())
    for pattern in exclude:
        if not any(fnmatch.fnmatchcase(k, pattern) for k in own):
            raise ValueError(f"init_exclude pattern {pattern!r} matches no tensor of the {type(model).__name__} "
                             f"(its keys look like {', '.join(own[:3])}, ...)")


def _file_state(ckpt: dict[str, Any], path: Path) -> tuple[dict[str, torch.Tensor], tuple[str, ...] | None]:
    """The model's tensors in a checkpoint of ``eventtransact fit`` (``state_dict``) or in a plain state dict,
    a ``model.`` prefix on every key stripped, and the classes it was trained on (None: not recorded)."""
    tensors = ckpt["state_dict"] if isinstance(ckpt.get("state_dict"), dict) else ckpt
    state = {k: v for k, v in tensors.items() if isinstance(k, str) and torch.is_tensor(v)}
    if not state:
        raise CheckpointError(f"{path}: neither a checkpoint of `eventtransact fit` nor a state dict: it holds no "
                              "tensors" + (" under 'state_dict'" if tensors is not ckpt else ""))
    if all(k.startswith("model.") for k in state):
        state = {k.removeprefix("model."): v for k, v in state.items()}
    try:
        dm_state = ckpt[_datamodule_state_key(ckpt, path)]
        classes = tuple(str(c) for c in dm_state["classes"])
    except (CheckpointError, KeyError, TypeError):
        classes = None
    return state, classes


#: The share of a model's parameters (by count, the classifier and excluded tensors aside) that must come from
#: the file: less is taken for a checkpoint of another architecture whose small tensors match by chance.
MIN_LOADED_SHARE = 0.5


def init_from_checkpoint(model: nn.Module, path: str | Path, classes: Sequence[str] | None = None,
                         exclude: Sequence[str] = ()) -> InitReport:
    """Load into ``model`` every tensor of the trained checkpoint (or state dict) at ``path`` whose name and shape
    match, to start a fit from it (fine-tuning).

    The classifier (:func:`classifier_keys`) is carried over only when the file was trained on ``classes``, the
    same names in the same order; otherwise it keeps its fresh initialisation. ``exclude``: glob patterns of
    further keys to leave out (``temporal.*``: a whole module, its batch-norm statistics too); each must match a
    key of the model. Read with the safe loader (:func:`read_checkpoint`). Raises :class:`CheckpointError` when
    less than :data:`MIN_LOADED_SHARE` of the parameters that could be loaded fit (another architecture) or a
    tensor to load holds NaN or Inf.
    """
    path = Path(path).expanduser().resolve()
    check_exclude(model, exclude)
    own = model.state_dict()
    state, file_classes = _file_state(read_checkpoint(path, mmap=True), path)  # the optimizer's state not read
    same_classes = classes is not None and file_classes is not None and tuple(classes) == file_classes
    head = set() if same_classes else set(classifier_keys(model))
    to_load: dict[str, torch.Tensor] = {}
    classifier, excluded, new, mismatched = [], [], [], []
    for key, target in own.items():
        if any(fnmatch.fnmatchcase(key, p) for p in exclude):
            excluded.append(key)
        elif key in head:
            classifier.append(key)
        elif key not in state:
            new.append(key)
        elif state[key].shape != target.shape:
            mismatched.append(f"{key}: file {tuple(state[key].shape)} vs model {tuple(target.shape)}")
        else:
            to_load[key] = state[key]
    left_out = set(classifier) | set(excluded)
    params = {k: p.numel() for k, p in model.named_parameters() if k not in left_out}
    share = sum(n for k, n in params.items() if k in to_load) / max(1, sum(params.values()))
    if share < MIN_LOADED_SHARE:
        raise CheckpointError(
            f"{path}: only {100 * share:.0f} % of the {type(model).__name__}'s parameters fit it ({len(to_load)} of "
            f"{len(own)} tensors; {len(new)} not in the file, {len(mismatched)} of another shape; the file's keys look "
            f"like {', '.join(list(state)[:3])}): a checkpoint of another architecture? (init_exclude leaves parts "
            "out on purpose)")
    check_finite(to_load, path)
    model.load_state_dict(to_load, strict=False)
    return InitReport(path=str(path), loaded=len(to_load), total=len(own), classifier=classifier, excluded=excluded,
                      new=new, mismatched=mismatched, unused=sum(k not in own for k in state),
                      file_classes=None if file_classes is None else list(file_classes), classes_match=same_classes)
