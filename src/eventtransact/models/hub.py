"""ImageNet-pretrained timm backbones fetched through timm's own mechanism (the Hugging Face hub cache).

``pretrained: true`` takes timm's default weights of the backbone (e.g. ``vit_base_patch16_224`` ->
``timm/vit_base_patch16_224.augreg2_in21k_ft_in1k``); a string names other weights: a timm name with
its tag (``vit_base_patch16_224.augreg_in21k``, same architecture as the backbone) or a hub repository
(``timm/vit_base_patch16_224.augreg2_in21k_ft_in1k``, ``hf-hub:`` prefix and ``@revision`` optional).
:func:`create_pretrained` calls ``timm.create_model(..., pretrained=True, pretrained_cfg_overlay=...)``:
timm downloads into the usual hub cache (``HF_HOME``, default ``~/.cache/huggingface``), removes the
classifier and adapts the first convolution to the event channels and the position embedding to the
frame size. When the file cannot be fetched (``HF_HUB_OFFLINE=1``, no connection, a firewall) a
:class:`PretrainedUnavailableError` names the file, where to place it and the config keys.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import timm
import torch
from timm.models import get_pretrained_cfg
from torch import nn

__all__ = ["PretrainedSource", "PretrainedUnavailableError", "create_pretrained", "resolve_pretrained", "weights_report"]

#: The file names timm asks the hub for, in order (safetensors first).
HUB_FILES = ("model.safetensors", "pytorch_model.bin")
CONFIG_KEY = "model.model.init_args.pretrained"


class PretrainedUnavailableError(FileNotFoundError):
    """Pretrained weights were asked for but could not be fetched or found in the local cache."""


@dataclass(frozen=True)
class PretrainedSource:
    """Where the weights of a backbone come from: the timm architecture and the hub repository."""

    architecture: str  # the timm name passed to create_model (the backbone, tag removed)
    hub_id: str  # e.g. timm/vit_base_patch16_224.augreg2_in21k_ft_in1k
    revision: str | None = None

    @property
    def overlay(self) -> dict[str, Any]:
        """``pretrained_cfg_overlay`` for ``timm.create_model``."""
        return {"hf_hub_id": self.hub_id + (f"@{self.revision}" if self.revision else "")}

    def url(self, filename: str = HUB_FILES[0]) -> str:
        return f"https://huggingface.co/{self.hub_id}/resolve/{self.revision or 'main'}/{filename}"

    def cache_folder(self) -> Path:
        """The repository's folder in the hub cache (``HF_HUB_CACHE``, ``HF_HOME/hub``)."""
        from huggingface_hub import constants

        return Path(constants.HF_HUB_CACHE) / ("models--" + self.hub_id.replace("/", "--"))

    def cached_file(self) -> Path | None:
        """The weight file in the hub cache, None when none is there."""
        from huggingface_hub import try_to_load_from_cache

        for name in HUB_FILES:
            found = try_to_load_from_cache(self.hub_id, name, revision=self.revision)
            if isinstance(found, str):
                return Path(found)
        return None


def resolve_pretrained(backbone: str, pretrained: bool | str) -> PretrainedSource:
    """The source of ``pretrained`` (``True`` or a weights name, see the module docstring) for ``backbone``."""
    arch, _, tag = backbone.partition(".")
    if pretrained is True:
        name = backbone
    elif isinstance(pretrained, str) and pretrained.strip():
        name = pretrained.strip().removeprefix("hf-hub:")
        if "/" in name:  # a hub repository
            hub_id, _, revision = name.partition("@")
            return PretrainedSource(arch, hub_id, revision or None)
        if name.partition(".")[0] != arch:
            raise ValueError(
                f"pretrained: {pretrained!r} names weights of another architecture than the backbone {backbone!r} "
                f"(give {arch}.<tag>, a hub repository such as timm/{arch}.<tag>, or true)"
            )
    else:
        raise ValueError(f"pretrained: expected true, false or a weights name, got {pretrained!r}")
    cfg = get_pretrained_cfg(name, allow_unregistered=False) if timm.is_model(name.partition(".")[0]) else None
    hub_id = getattr(cfg, "hf_hub_id", None) if cfg is not None else None
    if not hub_id:
        raise ValueError(
            f"timm has no hub weights for {name!r} ({CONFIG_KEY}); name weights that exist "
            f"(timm.list_pretrained('{arch}*')), or give a local file as pretrained_path"
        )
    if hub_id.endswith("/"):  # older timm configs: "timm/" + the full name
        hub_id += name if "." in name else f"{name}.{cfg.tag}"
    hub_id, _, revision = hub_id.partition("@")
    return PretrainedSource(arch, hub_id, revision or None)


def _unavailable(source: PretrainedSource, err: BaseException) -> PretrainedUnavailableError:
    folder = source.cache_folder()
    rev = source.revision or "main"
    return PretrainedUnavailableError(
        f"pretrained weights {source.hub_id} could not be fetched ({type(err).__name__}: {str(err).splitlines()[0]}). "
        f"Fetch {source.url()} on a connected machine and either place it in the hub cache as "
        f"{folder}/snapshots/<commit>/{HUB_FILES[0]} with the same <commit> written in {folder}/refs/{rev} "
        f"(`huggingface-cli download {source.hub_id} {HUB_FILES[0]}` does exactly this; copy that folder over), "
        f"or keep the file anywhere and set pretrained_path: FILE with {CONFIG_KEY}: false "
        f"(--model.model.init_args.pretrained_path=FILE --model.model.init_args.pretrained=false)"
    )


def create_pretrained(source: PretrainedSource, **kwargs: Any) -> nn.Module:
    """``timm.create_model(source.architecture, pretrained=True, pretrained_cfg_overlay=..., **kwargs)``,
    a fetch failure raised as :class:`PretrainedUnavailableError`."""
    from huggingface_hub.errors import EntryNotFoundError, HfHubHTTPError, OfflineModeIsEnabled

    fetch_errors: tuple[type[BaseException], ...] = (
        OfflineModeIsEnabled, EntryNotFoundError, HfHubHTTPError, ConnectionError, TimeoutError)
    try:
        import httpx  # the hub client's transport

        fetch_errors += (httpx.TransportError,)
    except ImportError:  # pragma: no cover - older hub clients use requests (ConnectionError above)
        pass
    try:
        return timm.create_model(source.architecture, pretrained=True, pretrained_cfg_overlay=source.overlay, **kwargs)
    except fetch_errors as err:
        raise _unavailable(source, err) from err


def _file_shapes(path: Path) -> dict[str, tuple[int, ...]]:
    """Tensor names and shapes of a weight file (safetensors: header only)."""
    if path.suffix == ".safetensors":
        from safetensors import safe_open

        with safe_open(str(path), framework="pt") as f:
            return {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118 - safe_open has no iterator
    state = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    return {k: tuple(v.shape) for k, v in state.items() if torch.is_tensor(v)}


def weights_report(model: nn.Module, path: Path, classifier: tuple[str, ...]) -> dict[str, Any]:
    """Compare ``model`` (loaded by timm, strictly) with the weight file it came from: the fields of
    :class:`~eventtransact.models.pretrained.LoadReport` (``adapted``: same name, another shape, i.e. the
    first convolution or the position embedding that timm adapted)."""
    file = _file_shapes(path)
    own = {k: tuple(v.shape) for k, v in model.state_dict().items()}
    unexpected = [k for k in file if k not in own]
    return {
        "path": str(path),
        "missing_keys": [k for k in own if k not in file],
        "unexpected_keys": unexpected,
        "adapted_keys": [k for k in own if k in file and file[k] != own[k]],
        "loaded": sum(k in file for k in own),
        "ignored_keys": [k for k in unexpected if k.startswith(classifier)],
    }
