"""Pretrained weights for the spatial encoder: a local timm/torch state dict (adapted to the event
input's channels and image size) or a hub model through :mod:`eventtransact.models.hub`, each with a
:class:`LoadReport` of what was loaded."""

from __future__ import annotations

import inspect
import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import timm
import torch
from timm.layers import resample_abs_pos_embed
from timm.models import adapt_input_conv
from torch import Tensor, nn

from .hub import create_pretrained, resolve_pretrained, weights_report

__all__ = ["LoadReport", "create_timm_model", "hub_report", "load_pretrained_weights"]

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class LoadReport:
    """What :func:`load_pretrained_weights` did with a checkpoint."""

    path: str
    missing_keys: list[str] = field(default_factory=list)  # in the model, not in the file
    unexpected_keys: list[str] = field(default_factory=list)  # in the file, not in the model
    adapted_keys: list[str] = field(default_factory=list)  # first conv (in_chans) or pos_embed (img_size)
    mismatched_keys: list[str] = field(default_factory=list)  # same name, shape not adaptable: skipped
    loaded: int = 0  # tensors copied into the model (adapted ones included)
    ignored_keys: list[str] = field(default_factory=list)  # unexpected but known: the classifier, a wrapper's other parts

    @property
    def foreign_keys(self) -> list[str]:
        """Unexpected keys that are neither the classifier nor outside the stripped wrapper prefix."""
        ignored = set(self.ignored_keys)
        return [k for k in self.unexpected_keys if k not in ignored]

    @property
    def fits(self) -> bool:
        """Every tensor of the model came from the file and the file holds nothing foreign to it."""
        return not (self.missing_keys or self.mismatched_keys or self.foreign_keys)

    def __str__(self) -> str:
        text = (f"pretrained weights {self.path}: loaded {self.loaded} tensors (adapted: {self.adapted_keys or 'none'}); "
                f"{len(self.missing_keys)} missing, {len(self.foreign_keys)} unexpected, "
                f"{len(self.mismatched_keys)} mismatched")
        return text + (f", {len(self.ignored_keys)} ignored (classifier / other modules)" if self.ignored_keys else "")

    def as_dict(self) -> dict[str, Any]:
        """The report as plain data (for ``pretrained_report.json``)."""
        return {**asdict(self), "foreign_keys": self.foreign_keys, "fits": self.fits}


def _read_state_dict(path: Path) -> dict[str, Tensor]:
    if path.suffix == ".safetensors":
        try:
            from safetensors.torch import load_file
        except ImportError as e:  # pragma: no cover - safetensors ships with timm
            raise ImportError(f"reading {path} needs the 'safetensors' package") from e
        state = load_file(str(path), device="cpu")
    else:  # .pth / .pt / .bin: a torch-pickled state dict or a checkpoint holding one
        state = torch.load(path, map_location="cpu", weights_only=True)
    for key in ("state_dict", "model", "module"):
        if isinstance(state, dict) and isinstance(state.get(key), dict):
            state = state[key]
            break
    if not isinstance(state, dict):
        raise ValueError(f"{path} does not hold a state dict (found {type(state).__name__})")
    return {(k[len("module.") :] if k.startswith("module.") else k): v for k, v in state.items()}


_KNOWN_PREFIXES = ("model.spatial.model.", "spatial.model.", "model.", "backbone.", "encoder.")


def _strip_prefix(state: dict[str, Tensor], own_keys: set[str]) -> tuple[dict[str, Tensor], str]:
    """Strip the wrapper prefix (e.g. ``spatial.model.`` of a VTN checkpoint) that matches most keys;
    returns the state and the prefix (``""``: none)."""

    def matches(prefix: str) -> int:
        return sum(k.startswith(prefix) and k[len(prefix) :] in own_keys for k in state)

    best = max(_KNOWN_PREFIXES, key=matches)
    if matches(best) <= matches(""):
        return state, ""
    return {(k[len(best) :] if k.startswith(best) else k): v for k, v in state.items()}, best


def _classifier_prefixes(model: nn.Module) -> tuple[str, ...]:
    """Key prefixes of the timm model's classifier (removed here: ``num_classes=0``), e.g. ``("head.",)``."""
    cfg = getattr(model, "pretrained_cfg", None) or {}
    names = cfg.get("classifier") or ("head", "fc", "classifier")
    names = [names] if isinstance(names, str) else list(names)
    return tuple(f"{n}." for n in names)


def _first_conv_keys(model: nn.Module) -> set[str] | None:
    cfg = getattr(model, "pretrained_cfg", None) or {}
    first = cfg.get("first_conv")
    if not first:
        return None
    names = [first] if isinstance(first, str) else list(first)
    return {f"{name}.weight" for name in names}


def _adapt_conv(weight: Tensor, in_chans: int) -> Tensor:
    if "base_chans" in inspect.signature(adapt_input_conv).parameters:
        return adapt_input_conv(in_chans, weight, base_chans=weight.shape[1])
    return adapt_input_conv(in_chans, weight)  # older timm: assumes 3 source channels


def load_pretrained_weights(model: nn.Module, path: str | Path, strict: bool = True) -> LoadReport:
    """Load a local timm/torch state dict (``.pth``, ``.pt``, ``.bin``, ``.safetensors``) into ``model``.

    The first convolution is adapted to the model's input channels with timm's ``adapt_input_conv``
    (e.g. 3 RGB channels -> 2 polarity channels: the first two kept, scaled by 3/2), and an absolute
    position embedding is resampled to the model's patch grid (``resample_abs_pos_embed``) when the
    file was trained at another image size. Keys of the classifier and other unmatched keys are left
    out; everything is listed in the returned :class:`LoadReport` and logged. Keys may carry a wrapper
    prefix (``module.``, ``spatial.model.`` of a saved VTN, ``model.``, ...): the one that matches is stripped.

    ``strict`` (the default): the file must fit the model, i.e. every tensor of the model is loaded
    (adapted where described above) and the file holds nothing else but the classifier (and, in a wrapped
    file, the wrapper's other modules); otherwise a ``ValueError`` says what is missing, unexpected or
    mismatched and nothing is loaded. ``strict=False`` loads what fits and reports the rest.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise FileNotFoundError(
            f"pretrained weights not found: {path} (give a local .pth/.bin/.safetensors file)"
        )
    own = model.state_dict()
    raw = _read_state_dict(path)
    state, prefix = _strip_prefix(raw, set(own))
    outside = {k for k in raw if prefix and not k.startswith(prefix)}  # keys of the wrapper's other modules
    first_conv = _first_conv_keys(model)
    to_load: dict[str, Tensor] = {}
    adapted: list[str] = []
    mismatched: list[str] = []
    for key, value in state.items():
        if key not in own:
            continue
        target = own[key]
        if value.shape == target.shape:
            to_load[key] = value
        elif (
            value.ndim == 4
            and target.ndim == 4
            and (first_conv is None or key in first_conv)
            and value.shape[0] == target.shape[0]
            and value.shape[2:] == target.shape[2:]
        ):
            to_load[key] = _adapt_conv(value, target.shape[1])
            adapted.append(key)
        elif key.endswith("pos_embed") and value.ndim == 3 and value.shape[-1] == target.shape[-1]:
            num_prefix = (
                0 if getattr(model, "no_embed_class", False) else getattr(model, "num_prefix_tokens", 1)
            )
            grid = list(model.patch_embed.grid_size)
            to_load[key] = resample_abs_pos_embed(value, new_size=grid, num_prefix_tokens=num_prefix)
            adapted.append(key)
        else:
            mismatched.append(f"{key}: file {tuple(value.shape)} vs model {tuple(target.shape)}")
    unexpected = [k for k in state if k not in own]
    head = _classifier_prefixes(model)
    report = LoadReport(
        path=str(path),
        missing_keys=[k for k in own if k not in to_load],
        unexpected_keys=unexpected,
        adapted_keys=adapted,
        mismatched_keys=mismatched,
        loaded=len(to_load),
        ignored_keys=[k for k in unexpected if k in outside or k.startswith(head)],
    )
    if strict and not report.fits:
        raise ValueError(_misfit_message(report, type(model).__name__))
    model.load_state_dict(to_load, strict=False)
    log.info("%s", report)
    return report


def _misfit_message(report: LoadReport, model_name: str) -> str:
    def some(keys: list[str]) -> str:
        return ", ".join(keys[:3]) + (", ..." if len(keys) > 3 else "")

    parts = [f"{len(keys)} {what} ({some(keys)})" for what, keys in (
        ("of the model's tensors are missing from the file", report.missing_keys),
        ("tensors in the file are not in the model", report.foreign_keys),
        ("have another shape", report.mismatched_keys),
    ) if keys]
    return (f"{report.path} does not fit the {model_name} backbone: {'; '.join(parts)}. Nothing was loaded; "
            "pretrained_strict: false (--model.model.init_args.pretrained_strict=false) loads the tensors that fit")


def create_timm_model(
    name: str, in_chans: int, img_size: int, pretrained: bool | str = False, **kwargs: Any
) -> tuple[nn.Module, bool]:
    """``timm.create_model`` with ``img_size`` where the model takes it; returns (model, took_img_size).
    ``pretrained`` (see :mod:`eventtransact.models.hub`): timm fetches the weights and adapts them."""
    source = resolve_pretrained(name, pretrained) if pretrained else None

    def create(**extra: Any) -> nn.Module:
        if source is None:
            return timm.create_model(name, pretrained=False, num_classes=0, in_chans=in_chans, **extra, **kwargs)
        return create_pretrained(source, num_classes=0, in_chans=in_chans, **extra, **kwargs)

    try:
        return create(img_size=img_size), True
    except TypeError as e:
        if "img_size" not in str(e):
            raise
    return create(), False


def hub_report(model: nn.Module, backbone: str, pretrained: bool | str) -> LoadReport:
    """What timm loaded from the hub file, compared tensor by tensor (timm loads strictly)."""
    source = resolve_pretrained(backbone, pretrained)
    path = source.cached_file()
    if path is None:  # loaded, so it is cached; a cache timm bypassed would be a surprise worth naming
        raise RuntimeError(f"timm loaded {source.hub_id} but no weight file of it is in {source.cache_folder()}")
    return LoadReport(**weights_report(model, path, _classifier_prefixes(model)))

