"""What the Lightning commands trust in their inputs (see docs/trust.md): every checkpoint is read by the
project's loader (:func:`~eventtransact.training.checkpoint.verify_checkpoint`), and a config may name only
callables and classes of the namespaces in :data:`TRUSTED_NAMESPACES`, with sizes in bounds."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from lightning.fabric.plugins import CheckpointIO, TorchCheckpointIO

from eventtransact.training.checkpoint import CheckpointError, verify_checkpoint

#: ``ckpt_path`` values Lightning resolves itself (the run's own checkpoints), not files.
LIGHTNING_CKPT_NAMES = ("best", "last", "hpc", "registry")


class SafeCheckpointIO(TorchCheckpointIO):
    """Lightning's checkpoint I/O with this project's loader: a Trainer that resumes a fit or tests,
    validates or predicts from ``ckpt_path`` reads it through :func:`verify_checkpoint` (the safe loader's
    allow-list, no NaN/Inf weights), never with a ``torch.load`` of its own."""

    def load_checkpoint(self, path: Any, map_location: Any = None, weights_only: bool | None = None) -> dict[str, Any]:
        return verify_checkpoint(path, "cpu" if map_location is None else map_location)


def use_safe_checkpoint_io(trainer) -> None:
    """Give ``trainer``'s strategy a :class:`SafeCheckpointIO` in place of Lightning's default loader (a
    checkpoint I/O plugin of the user's own, other than Lightning's default, is kept)."""
    strategy = trainer.strategy
    io: CheckpointIO | None = getattr(strategy, "_checkpoint_io", None)
    inner = getattr(io, "checkpoint_io", None)
    if io is None or type(io) is TorchCheckpointIO:
        strategy.checkpoint_io = SafeCheckpointIO()
    elif inner is None or type(inner) is TorchCheckpointIO:  # a wrapper (async saving) around the default
        io.checkpoint_io = SafeCheckpointIO()


def check_ckpt_path(config) -> None:
    """``--ckpt_path`` of a ``fit``/``validate``/``test``/``predict`` config, read with the project's loader
    before Lightning reads its hyperparameters: a refused file is a :class:`CheckpointError` (one line, exit 2)."""
    sub = config.get("subcommand") if hasattr(config, "get") else None
    if not sub:
        return
    ckpt = config[sub].get("ckpt_path")
    if not ckpt or str(ckpt) in LIGHTNING_CKPT_NAMES:
        return
    path = Path(str(ckpt)).expanduser()
    if not path.exists():
        raise FileNotFoundError(f"--ckpt_path: checkpoint not found: {path}")
    if not path.is_file():
        raise CheckpointError(f"--ckpt_path {path}: not a file")
    verify_checkpoint(path)


# -- configs -----------------------------------------------------------------------------------------------

#: The top-level packages whose classes and functions a config may name (``class_path``, an optimizer or
#: scheduler, ``lr_lambda``, a transform): the project's, torch's and Lightning's, timm's and torchvision's.
TRUSTED_NAMESPACES = ("eventtransact", "torch", "lightning", "pytorch_lightning", "timm", "torchvision")
#: Inside those, modules a config may still not reach (files, processes, the interpreter's internals).
UNTRUSTED_MODULES = ("torch.hub", "torch.utils.cpp_extension", "torch.package", "torch.serialization",
                     "torch.multiprocessing", "torch.distributed", "torch._dynamo", "torch.compiler",
                     "torch.library", "torch.ops", "torch._C", "torch.cuda.memory", "torch.testing",
                     "lightning.pytorch.cli", "lightning.fabric.cli", "torch.utils.data.datapipes")
#: Most DataLoader worker processes a config may ask for.
MAX_NUM_WORKERS = max(16, 4 * (os.cpu_count() or 1))

_DOTTED = re.compile(r"[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)+")


def trusted_name(dotted: str) -> bool:
    """Whether a config may name the import path ``dotted`` (see :data:`TRUSTED_NAMESPACES`)."""
    top = dotted.split(".", 1)[0]
    if top not in TRUSTED_NAMESPACES:
        return False
    return not any(dotted == m or dotted.startswith(m + ".") for m in UNTRUSTED_MODULES)


def _object_name(value: Any) -> str | None:
    """The import path of a function or class a parsed config holds (None: not one)."""
    import types

    if isinstance(value, (types.FunctionType, types.BuiltinFunctionType, types.MethodType, type)) or callable(value) \
            and hasattr(value, "__qualname__") and hasattr(value, "__module__"):
        module = getattr(value, "__module__", None) or "builtins"
        return f"{module}.{getattr(value, '__qualname__', getattr(value, '__name__', '?'))}"
    return None


def _importable(dotted: str) -> bool:
    """Whether ``dotted`` starts with an importable top-level module (a string a parser could resolve)."""
    import importlib.util
    import sys

    top = dotted.split(".", 1)[0]
    if top in sys.modules:
        return True
    try:
        return importlib.util.find_spec(top) is not None
    except (ImportError, ValueError):
        return False


def untrusted_callables(tree: Any, where: str = "", depth: int = 0) -> list[tuple[str, str]]:
    """(dotted key, import path) of every class or function a parsed config names outside
    :func:`trusted_name`: ``class_path`` values, resolved callables, and strings that are import paths of an
    importable module (``lr_lambda: os.system``)."""
    found: list[tuple[str, str]] = []
    if depth > 32:
        return found
    items = None
    if hasattr(tree, "items") and callable(tree.items):
        items = list(tree.items())
    elif hasattr(tree, "__dict__") and type(tree).__name__ == "Namespace":
        items = list(vars(tree).items())
    if items is not None:
        for k, v in items:
            key = f"{where}.{k}" if where else str(k)
            found += untrusted_callables(v, key, depth + 1)
        return found
    if isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            found += untrusted_callables(v, f"{where}[{i}]", depth + 1)
        return found
    if isinstance(tree, str):
        if _DOTTED.fullmatch(tree) and not trusted_name(tree) and _importable(tree):
            found.append((where, tree))
        return found
    name = _object_name(tree)
    if name is not None and not trusted_name(name):
        found.append((where, name))
    return found


def check_callables(tree: Any, where: str = "") -> None:
    """Raise ``ValueError`` naming the first key of a parsed config that names a class or function outside
    the trusted namespaces (:data:`TRUSTED_NAMESPACES`)."""
    bad = untrusted_callables(tree, where)
    if bad:
        key, name = bad[0]
        raise ValueError(f"{key}: {name!r} is outside the namespaces a config may call "
                         f"({', '.join(TRUSTED_NAMESPACES)}; see docs/trust.md)")


def check_sizes(data: Any, where: str = "data") -> None:
    """Bounds on a data section's sizes: ``num_workers`` (:data:`MAX_NUM_WORKERS`) and the clip its
    ``frames`` make (:func:`~eventtransact.training.checkpoint.check_clip_size`)."""
    from eventtransact.training.checkpoint import check_clip_size

    init = data.get("init_args", data) if hasattr(data, "get") else None
    if not hasattr(init, "get"):
        return
    workers = init.get("num_workers")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 0 <= workers <= MAX_NUM_WORKERS):
        raise ValueError(f"{where}.num_workers must be an integer from 0 to {MAX_NUM_WORKERS} "
                         f"(4 per CPU core), got {workers!r}")
    frames = init.get("frames")
    if frames is None:
        return
    get = frames.get if hasattr(frames, "get") else (lambda k, d=None: getattr(frames, k, d))
    time_bins = get("time_bins", 1) or 1
    in_chans = get("in_chans", 2) or 2
    channels = in_chans if time_bins == 1 else 2 * time_bins if isinstance(time_bins, int) else time_bins
    check_clip_size(get("n_frames", 16), channels, get("img_size", 224), f"{where}.frames")


def check_config(config) -> None:
    """The trust checks of a parsed LightningCLI config (one subcommand's section): callables and sizes."""
    check_callables(config)
    data = config.get("data") if hasattr(config, "get") else None
    if data is not None:
        check_sizes(data)
