"""What the Lightning commands trust in their inputs (see docs/trust.md): every checkpoint is read by the
project's loader (:func:`~eventtransact.training.checkpoint.verify_checkpoint`), and a config may name only
callables and classes of the namespaces in :data:`TRUSTED_NAMESPACES`, with sizes in bounds."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

#: ``ckpt_path`` values Lightning resolves itself (the run's own checkpoints), not files.
LIGHTNING_CKPT_NAMES = ("best", "last", "hpc", "registry")


def _safe_checkpoint_io_class() -> type:
    """:class:`SafeCheckpointIO`, made on first use (Lightning and torch are imported only by the commands
    that need them; the config checks below stay light)."""
    global _SAFE_IO
    if _SAFE_IO is None:
        from lightning.fabric.plugins import TorchCheckpointIO

        from eventtransact.training.checkpoint import verify_checkpoint

        class SafeCheckpointIO(TorchCheckpointIO):
            """Lightning's checkpoint I/O with this project's loader: a Trainer that resumes a fit or tests,
            validates or predicts from ``ckpt_path`` reads it through
            :func:`~eventtransact.training.checkpoint.verify_checkpoint` (the safe loader's allow-list, no NaN/Inf
            weights), never with a ``torch.load`` of its own."""

            def load_checkpoint(self, path: Any, map_location: Any = None,
                                weights_only: bool | None = None) -> dict[str, Any]:
                return verify_checkpoint(path, "cpu" if map_location is None else map_location)

        SafeCheckpointIO.__module__, SafeCheckpointIO.__qualname__ = __name__, "SafeCheckpointIO"
        _SAFE_IO = SafeCheckpointIO
    return _SAFE_IO


_SAFE_IO: type | None = None


def __getattr__(name: str) -> Any:
    if name == "SafeCheckpointIO":
        return _safe_checkpoint_io_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def use_safe_checkpoint_io(trainer) -> None:
    """Give ``trainer``'s strategy a ``SafeCheckpointIO`` in place of Lightning's default loader (a checkpoint
    I/O plugin of the user's own, other than Lightning's default, is kept)."""
    from lightning.fabric.plugins import TorchCheckpointIO

    SafeCheckpointIO = _safe_checkpoint_io_class()
    strategy = trainer.strategy
    io = getattr(strategy, "_checkpoint_io", None)
    inner = getattr(io, "checkpoint_io", None)
    if io is None or type(io) is TorchCheckpointIO:
        strategy.checkpoint_io = SafeCheckpointIO()
    elif hasattr(io, "checkpoint_io") and (inner is None or type(inner) is TorchCheckpointIO):  # async saving
        io.checkpoint_io = SafeCheckpointIO()


def check_ckpt_path(config) -> None:
    """``--ckpt_path`` of a ``fit``/``validate``/``test``/``predict`` config, read with the project's loader
    before Lightning reads its hyperparameters: a refused file is a ``CheckpointError`` (one line, exit 2)."""
    from eventtransact.training.checkpoint import CheckpointError, verify_checkpoint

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
    verify_checkpoint(path, mmap=True)  # read again by the Trainer: nothing kept here


# -- configs -----------------------------------------------------------------------------------------------

#: The top-level packages whose classes and functions a config may name (``class_path``, an optimizer or
#: scheduler, ``lr_lambda``, a transform): the project's, torch's and Lightning's, timm's and torchvision's.
TRUSTED_NAMESPACES = ("eventtransact", "torch", "lightning", "pytorch_lightning", "timm", "torchvision")
#: Modules of other packages a config may name too: tonic's event transforms (``event_transform``, see
#: :mod:`eventtransact.data.event_transforms`).
TRUSTED_MODULES = ("tonic.transforms", "tonic.functional")
#: Inside those, modules a config may still not reach (files, processes, the interpreter's internals).
UNTRUSTED_MODULES = ("torch.hub", "torch.utils.cpp_extension", "torch.package", "torch.serialization",
                     "torch.multiprocessing", "torch.distributed", "torch._dynamo", "torch.compiler",
                     "torch.library", "torch.ops", "torch._C", "torch.cuda.memory", "torch.testing",
                     "lightning.pytorch.cli", "lightning.fabric.cli", "torch.utils.data.datapipes")
#: Outside those namespaces, the event transforms a config may name (``data.event_transform``: tonic's).
TRUSTED_TRANSFORM_MODULES = ("tonic.transforms", "tonic.functional")
#: Most DataLoader worker processes a config may ask for.
MAX_NUM_WORKERS = max(16, 4 * (os.cpu_count() or 1))

#: The config keys whose string value jsonargparse reads as the path of a sub-config (a class-typed option).
SUB_CONFIG_KEYS = ("data", "model", "trainer", "logger", "callbacks", "optimizer", "lr_scheduler", "scheduler",
                   "init_args", "dict_kwargs", "plugins", "strategy", "profiler")
SUB_CONFIG_SUFFIXES = (".yaml", ".yml", ".json")


def trusted_name(dotted: str) -> bool:
    """Whether a config may name the import path ``dotted`` (see :data:`TRUSTED_NAMESPACES` and
    :data:`TRUSTED_MODULES`)."""
    if any(dotted.startswith(m + ".") for m in TRUSTED_TRANSFORM_MODULES):
        return True
    top = dotted.split(".", 1)[0]
    if any(dotted.startswith(m + ".") for m in TRUSTED_MODULES):
        return True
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


def untrusted_callables(tree: Any, where: str = "", depth: int = 0) -> list[tuple[str, str]]:
    """(dotted key, import path) of every class or function a parsed config names outside :func:`trusted_name`:
    ``class_path`` values and the functions and classes the parser resolved (``lr_lambda: faulthandler._sigsegv``
    is a function object once parsed)."""
    found: list[tuple[str, str]] = []
    if depth > 32:
        return found
    items = None
    if hasattr(tree, "items") and callable(tree.items) and not isinstance(tree, type):
        try:
            items = list(tree.items())
        except TypeError:
            items = None
    if items is not None:
        for k, v in items:
            key = f"{where}.{k}" if where else str(k)
            if str(k) == "class_path" and isinstance(v, str):
                if not trusted_name(v):
                    found.append((key, v))
                continue
            found += untrusted_callables(v, key, depth + 1)
        return found
    if isinstance(tree, (list, tuple)):
        for i, v in enumerate(tree):
            found += untrusted_callables(v, f"{where}[{i}]", depth + 1)
        return found
    if isinstance(tree, (str, bytes, int, float, bool)) or tree is None:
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
                         f"(the larger of 16 and 4 per CPU core), got {workers!r}")
    frames = init.get("frames")
    if frames is None:
        return
    get = frames.get if hasattr(frames, "get") else (lambda k, d=None: getattr(frames, k, d))
    time_bins = get("time_bins", 1) or 1
    in_chans = get("in_chans", 2) or 2
    channels = in_chans if time_bins == 1 else 2 * time_bins if isinstance(time_bins, int) else time_bins
    check_clip_size(get("n_frames", 16), channels, get("img_size", 224), f"{where}.frames")


def _sub_config_problem(key: str, value: Any, base: Path) -> str | None:
    if not isinstance(value, str) or "\n" in value or len(value) > 4096 or value.lstrip().startswith(("{", "[")):
        return None
    path = Path(value).expanduser()
    path = path if path.is_absolute() else base / path
    try:
        exists = path.exists()
    except OSError:
        return None
    if not exists or path.suffix.lower() in SUB_CONFIG_SUFFIXES:
        return None
    return (f"{key}: {value} is read as a sub-config, but it is not a YAML or JSON file ({', '.join(SUB_CONFIG_SUFFIXES)}); "
            "it was not read (a config section is a mapping, or the path of a .yaml file)")


def _walk_sub_configs(tree: Any, where: str, base: Path, depth: int = 0, seen: set | None = None) -> str | None:
    seen = set() if seen is None else seen
    if depth > 16 or not isinstance(tree, dict) or id(tree) in seen:  # YAML aliases are walked once
        return None
    seen.add(id(tree))
    for k, v in tree.items():
        key = f"{where}.{k}" if where else str(k)
        if str(k) in SUB_CONFIG_KEYS or not where:
            problem = _sub_config_problem(key, v, base)
            if problem:
                return problem
        found = _walk_sub_configs(v, key, base, depth + 1, seen)
        if found:
            return found
    return None


def check_sub_configs(args: list[str], *, config_flag: str = "--config") -> None:
    """Refuse, before any config is parsed, a section given as the path of a file that is not YAML or JSON
    (``data: /etc/shadow``, ``--data /etc/shadow``): the parser would read it and its errors would quote it."""
    import yaml

    configs: list[str] = []
    i = 0
    while i < len(args):
        tok = args[i]
        key, value = (tok[2:].split("=", 1) + [None])[:2] if tok.startswith("--") else (None, None)
        if key is not None and value is None and i + 1 < len(args) and not args[i + 1].startswith("--"):
            value, i = args[i + 1], i + 1
        i += 1
        if key is None:
            continue
        if ("--" + key) in (config_flag, "-c"):
            if value:
                configs.append(value)
            continue
        if value is not None and key.rsplit(".", 1)[-1] in SUB_CONFIG_KEYS:
            problem = _sub_config_problem("--" + key, value, Path.cwd())
            if problem:
                raise ValueError(problem)
    for cfg in configs:
        path = Path(cfg).expanduser()
        if not path.is_file():
            continue
        problem = _sub_config_problem("--config", str(path), Path.cwd())
        if problem:
            raise ValueError(f"--config {path}: not a YAML or JSON file ({', '.join(SUB_CONFIG_SUFFIXES)}); "
                             "it was not read")
        try:
            if path.stat().st_size > 1 << 20:
                raise ValueError(f"--config {path}: {path.stat().st_size:,} bytes, more than a config's 1 MiB")
            tree = yaml.safe_load(path.read_text(encoding="utf-8", errors="replace"))
        except yaml.YAMLError:
            continue  # the parser reports it
        problem = _walk_sub_configs(tree, "", path.parent)
        if problem:
            raise ValueError(f"{path}: {problem}")


def check_config(config) -> None:
    """The trust checks of a parsed LightningCLI config (one subcommand's section): callables and sizes."""
    check_callables(config)
    data = config.get("data") if hasattr(config, "get") else None
    if data is not None:
        check_sizes(data)
