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
from collections.abc import Iterator, Sequence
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


#: Elements checked at a time for NaN/Inf (the check never allocates more than this many flags at once).
CHECK_CHUNK = 1 << 22


def _stored_values(value: torch.Tensor) -> torch.Tensor:
    """The values a tensor shows, as a 1-D tensor no larger than its storage: an expanded or overlapping view
    (stride 0: 4e9 elements over one stored value) is checked through the storage it reads, never copied."""
    if value.is_contiguous():
        return value.reshape(-1)
    stored = value.untyped_storage().nbytes() // value.element_size()
    if value.numel() <= stored:
        return value.reshape(-1)  # a copy no larger than the storage, which the file held
    return torch.empty(0, dtype=value.dtype, device=value.device).set_(value.untyped_storage(), 0, (stored,))


def tensor_problem(value: torch.Tensor) -> str | None:
    """Why ``value`` cannot be a weight (None: it can): a meta or sparse tensor, or NaN/Inf in a floating or
    complex tensor (counted in chunks of :data:`CHECK_CHUNK`)."""
    if value.is_meta:
        return "is a meta tensor (it holds no values)"
    if value.layout != torch.strided or value.is_quantized:
        return f"has layout {value.layout}{' (quantized)' if value.is_quantized else ''}; a checkpoint of this " \
               "project holds dense tensors"
    if not (value.is_floating_point() or value.is_complex()) or value.numel() == 0:
        return None
    bad = 0
    for chunk in _stored_values(value).split(CHECK_CHUNK):
        if chunk.is_complex():
            chunk = torch.view_as_real(chunk)
        bad += int((~torch.isfinite(chunk)).sum())
    return f"holds {bad} non-finite value(s) (NaN/Inf)" if bad else None


def check_finite(state: dict[str, Any], path: str | Path) -> None:
    """Raise :class:`CheckpointError` naming the first tensor of ``state`` holding NaN or Inf (floating and
    complex tensors; an expanded view is checked through its storage) or that is a meta or sparse tensor."""
    for name, value in state.items():
        if torch.is_tensor(value):
            problem = tensor_problem(value)
            if problem:
                raise CheckpointError(f"{path}: tensor {name!r} {problem}; refusing it")


def _tensors(obj: Any, prefix: str, depth: int = 0) -> Iterator[tuple[str, torch.Tensor]]:
    """(dotted name, tensor) of every tensor in nested dicts, lists and tuples (an optimizer's state)."""
    if torch.is_tensor(obj):
        yield prefix, obj
    elif depth < 16 and isinstance(obj, dict):
        for k, v in obj.items():
            yield from _tensors(v, f"{prefix}.{k}" if prefix else str(k), depth + 1)
    elif depth < 16 and isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _tensors(v, f"{prefix}[{i}]", depth + 1)


def verify_checkpoint(path: str | Path, map_location: Any = "cpu", *, mmap: bool = False) -> dict[str, Any]:
    """The checkpoint at ``path`` read with the safe loader (:func:`read_checkpoint`), refused (a
    :class:`CheckpointError` naming the file and the tensor) when its ``state_dict`` or optimizer state holds
    NaN/Inf or a meta or sparse tensor: what every command that resumes, tests or predicts from a checkpoint
    loads through (:class:`eventtransact.commands.trust.SafeCheckpointIO`). ``mmap``: tensors memory-mapped (a
    check that keeps nothing)."""
    ckpt = read_checkpoint(path, map_location, mmap=mmap)
    for key in ("state_dict", "optimizer_states"):
        if key in ckpt:
            check_finite(dict(_tensors(ckpt[key], key)), path)
    return ckpt


#: Bounds on the clip a checkpoint (or a config) may ask for, so a stated fact cannot make ``predict`` or ``stream``
#: allocate without bound: frames per clip, pixels per side, and values per clip (frames x channels x pixels).
MAX_N_FRAMES = 1024
MAX_IMG_SIZE = 2048
MAX_CLIP_VALUES = 1 << 28  # 1 GiB of float32
#: Classes a checkpoint may name.
MAX_CLASSES = 100_000
#: ``backbone_kwargs`` keys that would make timm read a file or fetch weights while a trained model is rebuilt.
FETCHING_KWARGS = ("pretrained", "pretrained_cfg", "pretrained_cfg_overlay", "checkpoint_path", "cache_dir")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_clip_size(n_frames: Any, channels: Any, img_size: Any, where: str) -> None:
    """Raise ``ValueError`` (naming ``where``) unless a clip of ``n_frames`` frames of ``channels`` x
    ``img_size`` x ``img_size`` values is within :data:`MAX_N_FRAMES`, :data:`MAX_IMG_SIZE`, :data:`MAX_CLIP_VALUES`."""
    for name, value, high in (("n_frames", n_frames, MAX_N_FRAMES), ("img_size", img_size, MAX_IMG_SIZE),
                              ("channels", channels, 64)):
        if not _is_int(value) or not 1 <= value <= high:
            raise ValueError(f"{where}: {name} must be an integer from 1 to {high}, got {value!r}")
    values = n_frames * channels * img_size * img_size
    if values > MAX_CLIP_VALUES:
        raise ValueError(f"{where}: a clip of {n_frames} frames x {channels} channels x {img_size}x{img_size} pixels "
                         f"holds {values:,} values, more than the limit {MAX_CLIP_VALUES:,} (1 GiB of float32)")


def _frames(value: Any, path: Path) -> FrameSpec:
    where = f"{path}: datamodule_hyper_parameters['frames']"
    if isinstance(value, FrameSpec):  # unpickled without __post_init__: checked again below
        value = asdict(value)
    if not isinstance(value, dict):
        raise CheckpointError(f"{where} is a {type(value).__name__}, expected a FrameSpec or its fields")
    try:
        frames = FrameSpec(**value)
        check_clip_size(frames.n_frames, frames.channels, frames.img_size, where)
        for name in ("spacing_us", "rho_us", "clip_max"):
            v = getattr(frames, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v < float("inf"):
                raise ValueError(f"{where}: {name} must be a finite number, got {v!r}")
    except CheckpointError:
        raise
    except (TypeError, ValueError) as err:
        message = str(err) if str(err).startswith(where) else f"{where} {_short(value)}: {err}"
        raise CheckpointError(message) from None
    return frames


def _short(value: Any, n: int = 200) -> str:
    text = repr(value)
    return text if len(text) <= n else text[:n] + "..."


def check_sensor_size(value: Any, where: str) -> tuple[int, int]:
    """A checkpoint's ``sensor_size``: two integers >= 1 within the recordings' limit
    (:func:`eventtransact.events.io.max_sensor_size`), else :class:`CheckpointError` naming ``where``."""
    from eventtransact.events.io import max_sensor_size

    limit = max_sensor_size()
    if not isinstance(value, (list, tuple)) or len(value) != 2 or not all(_is_int(v) for v in value):
        raise CheckpointError(f"{where} is {_short(value)}, expected [width, height] (two integers)")
    w, h = int(value[0]), int(value[1])
    if not (1 <= w <= limit[0] and 1 <= h <= limit[1]):
        raise CheckpointError(f"{where} is {w}x{h}, outside 1x1 to {limit[0]}x{limit[1]}, the limit of recordings "
                              "($EVENTTRANSACT_MAX_SENSOR_SIZE=WxH raises it)")
    return w, h


def _model_config(ckpt: dict, path: Path) -> tuple[type, dict[str, Any]]:
    """The model class and its constructor arguments, checked so that rebuilding reads no file, contacts no
    network and makes no clip beyond :func:`check_clip_size`."""
    if "vtn_config" in ckpt:
        key, build = "vtn_config", VTN
    elif "model_config" in ckpt:
        key, build = "model_config", None
    else:
        raise CheckpointError(f"{path}: not an EventTransAct checkpoint (it has no vtn_config or model_config entry)")
    where = f"{path}: checkpoint[{key!r}]"
    raw = ckpt[key]
    if not isinstance(raw, dict) or not all(isinstance(k, str) for k in raw):
        raise CheckpointError(f"{where} is a {type(raw).__name__}, expected a mapping of constructor arguments")
    config = dict(raw)
    if build is None:
        name = config.pop("class", None)
        if not isinstance(name, str) or name not in MODEL_CLASSES:
            raise CheckpointError(f"{where} names the model class {_short(name)}; expected one of {sorted(MODEL_CLASSES)}")
        build = MODEL_CLASSES[name]
    else:
        backbone = config.get("backbone")
        if not isinstance(backbone, str) or not re.fullmatch(r"[A-Za-z0-9_.\-]{1,100}", backbone):
            raise CheckpointError(f"{where}['backbone'] is {_short(backbone)}: a trained model is rebuilt from a timm "
                                  "architecture name (e.g. vit_base_patch16_224), never from a hub or folder reference")
        kwargs = config.get("backbone_kwargs")
        if kwargs is not None and not isinstance(kwargs, dict):
            raise CheckpointError(f"{where}['backbone_kwargs'] is a {type(kwargs).__name__}, expected a mapping")
        fetching = sorted(k for k in (kwargs or {}) if k in FETCHING_KWARGS)
        if fetching:
            raise CheckpointError(f"{where}['backbone_kwargs'] sets {fetching}, which would read or fetch weights; "
                                  "a trained model's weights come from its state_dict")
        config["pretrained_path"] = None  # the weights come from the checkpoint
        config["pretrained"] = False  # nothing is fetched from a model hub either
    try:
        check_clip_size(config.get("num_frames", 16), config.get("in_chans", 2), config.get("img_size", 224), where)
    except ValueError as err:
        raise CheckpointError(str(err)) from None
    n = config.get("num_classes", 11)
    if not _is_int(n) or not 1 <= n <= MAX_CLASSES:
        raise CheckpointError(f"{where}: num_classes must be an integer from 1 to {MAX_CLASSES}, got {_short(n)}")
    return build, config


def _check_state(own: dict[str, torch.Tensor], state: dict[str, Any], path: Path, name: str) -> None:
    """The file's ``model.*`` tensors against the model's: the same keys and shapes, real values (no meta tensor,
    no expanded view), else :class:`CheckpointError` naming the first few that differ."""
    missing = [k for k in own if k not in state]
    extra = [k for k in state if k not in own]
    not_tensor = [k for k in state if k in own and not torch.is_tensor(state[k])]
    shapes = [f"{k}: file {tuple(state[k].shape)} vs model {tuple(v.shape)}" for k, v in own.items()
              if k in state and torch.is_tensor(state[k]) and state[k].shape != v.shape]
    dtypes = [f"{k}: file {state[k].dtype} vs model {v.dtype}" for k, v in own.items()
              if k in state and torch.is_tensor(state[k]) and state[k].is_complex() != v.is_complex()]
    for what, keys in (("missing from the file", missing), ("not in the model", extra),
                       ("not tensors", not_tensor), ("of another shape", shapes), ("of another dtype", dtypes)):
        if keys:
            more = f", ... ({len(keys)})" if len(keys) > 3 else ""
            raise CheckpointError(f"{path}: the state_dict does not fit the {name} its config builds: tensor(s) "
                                  f"{what}: {', '.join(keys[:3])}{more}")
    for k, v in state.items():
        if not v.is_meta and v.layout == torch.strided and v.numel() > 1:
            stored = v.untyped_storage().nbytes() // v.element_size()
            if v.numel() > stored:
                raise CheckpointError(f"{path}: tensor 'model.{k}' shows {v.numel():,} values of {stored:,} stored "
                                      "(an expanded view); a trained weight stores each of its values")


def load_trained(path: str | Path, map_location: str | torch.device = "cpu") -> TrainedModel:
    """Rebuild the model of a checkpoint written by ``eventtransact fit`` and load its weights.

    Every fact comes from the checkpoint, none is defaulted: ``vtn_config``, ``state_dict``, the data
    module's ``frames`` (``datamodule_hyper_parameters``) and its ``classes`` and ``sensor_size`` (the
    entry named after its class, ``datamodule_hparams_name`` aside). A missing entry, a fact out of bounds
    (:func:`check_clip_size`, :func:`check_sensor_size`), a weight of another shape or holding NaN/Inf raises
    :class:`CheckpointError` naming it. Rebuilding reads no other file and contacts no network: ``pretrained``
    and ``pretrained_path`` are switched off and a hub or folder backbone is refused.
    """
    path = Path(path)
    ckpt = read_checkpoint(path, map_location)
    build, config = _model_config(ckpt, path)
    full_state = _entry(ckpt, "state_dict", "checkpoint", path)
    if not isinstance(full_state, dict):
        raise CheckpointError(f"{path}: checkpoint['state_dict'] is a {type(full_state).__name__}, expected a mapping")
    state = {k.removeprefix("model."): v for k, v in full_state.items() if isinstance(k, str) and k.startswith("model.")}
    if not state:
        raise CheckpointError(f"{path}: checkpoint['state_dict'] holds no 'model.*' weights")
    try:
        with torch.device("meta"):  # the shapes first, allocating nothing
            skeleton = build(**config)
    except (TypeError, ValueError, RuntimeError, AttributeError, KeyError) as err:
        raise CheckpointError(f"{path}: the stored model configuration does not build a {build.__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    _check_state(skeleton.state_dict(), state, path, build.__name__)
    del skeleton
    check_finite(state, path)
    try:
        model = build(**config)
        model.load_state_dict(state)
    except (TypeError, ValueError, RuntimeError) as err:
        raise CheckpointError(f"{path}: the stored model configuration does not build a {build.__name__}: "
                              f"{str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    model.eval()
    dm_hp = _entry(ckpt, "datamodule_hyper_parameters", "checkpoint", path)
    frames = _frames(_entry(dm_hp, "frames", "checkpoint['datamodule_hyper_parameters']", path), path)
    dm_name = _datamodule_state_key(ckpt, path)
    dm_state = ckpt[dm_name]
    where = f"checkpoint[{dm_name!r}]"
    raw_classes = _entry(dm_state, "classes", where, path)
    if not isinstance(raw_classes, (list, tuple)) or not all(isinstance(c, (str, int)) for c in raw_classes):
        raise CheckpointError(f"{path}: {where}['classes'] is {_short(raw_classes)}, expected a list of class names")
    classes = tuple(str(c) for c in raw_classes)
    sensor = check_sensor_size(_entry(dm_state, "sensor_size", where, path), f"{path}: {where}['sensor_size']")
    if len(classes) != model.num_classes:
        raise CheckpointError(f"{path}: {where}['classes'] names {len(classes)} classes, the model has "
                              f"{model.num_classes} outputs")
    denoise = dm_hp.get("denoise_us") if isinstance(dm_hp, dict) else None
    if denoise is not None:
        from eventtransact.events.filters import check_filter_us

        try:
            check_filter_us(denoise, "denoise_us")
        except (TypeError, ValueError):
            raise CheckpointError(f"{path}: datamodule_hyper_parameters['denoise_us'] is {denoise!r}, expected a "
                                  "number of microseconds >= 1 or null") from None
    return TrainedModel(model=model, classes=classes, frames=frames, sensor_size=sensor,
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
