"""``event_transform`` as a config or the command line gives it: a callable on a structured event array,
named by its import path.

Accepted forms (YAML or ``--data.event_transform=...``)::

    tonic.transforms.Denoise(filter_time=10000)            # a call with literal arguments
    tonic.transforms.RandomFlipPolarity                    # a class (made without arguments) or a function
    {class_path: tonic.transforms.Denoise, init_args: {filter_time: 10000}}
    [tonic.transforms.Denoise(filter_time=10000), tonic.transforms.RefractoryPeriod(delta=1000)]  # in order

From Python any callable works as it is. Names are limited to :data:`TRANSFORM_MODULES` (a config names no
other code); arguments are literals only (read by :func:`ast.literal_eval`, never evaluated).
"""

from __future__ import annotations

import ast
import dataclasses
import difflib
import functools
import importlib
from collections.abc import Callable, Sequence
from typing import Any, Union

import numpy as np

#: What ``event_transform`` may be given as: a callable, or its spec (a string, a class_path dict, a list of them).
EventTransform = Union[str, dict, list, Callable[[np.ndarray], np.ndarray]]  # noqa: UP007 - jsonargparse reads it
#: The modules whose classes and functions a config's ``event_transform`` may name.
TRANSFORM_MODULES = ("tonic.transforms", "tonic.functional", "eventtransact.events", "eventtransact.data.transforms")
OPTION = "event_transform"


class Compose:
    """Transforms applied in order (a list given as ``event_transform``)."""

    def __init__(self, transforms: Sequence[Callable[[np.ndarray], np.ndarray]]) -> None:
        self.transforms = list(transforms)

    def __call__(self, events: np.ndarray) -> np.ndarray:
        for t in self.transforms:
            events = t(events)
        return events

    def __repr__(self) -> str:
        return f"Compose({self.transforms!r})"


def _import(path: str, option: str) -> Any:
    if not any(path == m or path.startswith(m + ".") for m in TRANSFORM_MODULES):
        raise ValueError(f"{option}: {path!r} is not in the modules a config may name for a transform "
                         f"({', '.join(TRANSFORM_MODULES)}); from Python pass any callable")
    module, _, name = path.rpartition(".")
    try:
        mod = importlib.import_module(module)
    except ImportError as err:
        raise ValueError(f"{option}: cannot import {module!r} ({err})") from None
    if not hasattr(mod, name):
        names = [n for n in dir(mod) if not n.startswith("_")]
        close = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(f'{module}.{c}' for c in close)}?" if close else ""
        raise ValueError(f"{option}: {module} has no {name!r}{hint}")
    return getattr(mod, name)


def _make(obj: Any, args: Sequence[Any], kwargs: dict[str, Any], option: str, path: str) -> Callable:
    try:
        if isinstance(obj, type):
            made = obj(*args, **kwargs)
        elif args or kwargs:
            made = functools.partial(obj, *args, **kwargs)
        else:
            made = obj
    except TypeError as err:
        fields = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) else None
        raise ValueError(f"{option}: {path}: {err}" + (f" (its arguments: {', '.join(fields)})" if fields else "")) \
            from None
    if not callable(made):
        raise ValueError(f"{option}: {path} is not callable")
    return made


def _parse_call(text: str, option: str) -> Callable:
    """``a.b.C`` or ``a.b.C(1, k=2)`` (literal arguments) -> the object."""
    try:
        node = ast.parse(text.strip(), mode="eval").body
    except SyntaxError:
        raise ValueError(f"{option}: cannot read {text!r}; expected an import path, e.g. "
                         "tonic.transforms.Denoise(filter_time=10000)") from None
    call = node if isinstance(node, ast.Call) else None
    target = call.func if call else node

    def dotted(n: ast.AST) -> str:
        if isinstance(n, ast.Name):
            return n.id
        if isinstance(n, ast.Attribute):
            return f"{dotted(n.value)}.{n.attr}"
        raise ValueError(f"{option}: cannot read {text!r}: {ast.unparse(n)!r} is not an import path")

    path = dotted(target)
    try:
        args = [ast.literal_eval(a) for a in call.args] if call else []
        kwargs = {k.arg: ast.literal_eval(k.value) for k in call.keywords} if call else {}
    except ValueError:
        raise ValueError(f"{option}: {text!r}: arguments must be literals (numbers, strings, lists)") from None
    if None in kwargs:
        raise ValueError(f"{option}: {text!r}: **kwargs are not accepted")
    return _make(_import(path, option), args, kwargs, option, path)


def resolve_event_transform(value: Any, option: str = OPTION) -> Callable[[np.ndarray], np.ndarray] | None:
    """The callable ``value`` names (see the module's forms); a callable is returned as it is."""
    if value is None:
        return None
    if isinstance(value, str):
        return _parse_call(value, option)
    if isinstance(value, dict):
        if set(value) - {"class_path", "init_args"} or not isinstance(value.get("class_path"), str):
            raise ValueError(f"{option}: a mapping must be {{class_path: PATH, init_args: {{...}}}}, got {value!r}")
        init = dict(value.get("init_args") or {})
        return _make(_import(value["class_path"], option), [], init, option, value["class_path"])
    if isinstance(value, (list, tuple)):
        return Compose([resolve_event_transform(v, f"{option}[{i}]") for i, v in enumerate(value)])
    if callable(value):
        return value
    raise ValueError(f"{option}: expected a callable or its import path, got {type(value).__name__} {value!r}")


def dataclass_arg(value: Any, cls: type, option: str) -> Any:
    """A data module's dataclass option (``frames``, ``spatial``...) given from Python as an instance, ``None``
    or a dict of its fields (made into ``cls`` here, so a wrong key or value fails at construction)."""
    if value is None or isinstance(value, cls):
        return value
    if isinstance(value, dict):
        fields = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in value if k not in fields]
        if unknown:
            close = difflib.get_close_matches(str(unknown[0]), fields, n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join(close)}?" if close else f" (its fields: {', '.join(fields)})"
            raise ValueError(f"{option}: {cls.__name__} has no field {unknown[0]!r}{hint}")
        return cls(**value)
    raise TypeError(f"{option} must be a {cls.__name__} (or a dict of its fields), got {type(value).__name__}")
