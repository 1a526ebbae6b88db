"""One error convention for every command: what a user did wrong is one line and exit status 2.

Exit statuses: 0 done; 2 a user error (a bad value, a missing file, an unreadable recording or checkpoint,
an unknown timm model, a config that does not validate); 1 anything unexpected (a bug, a failed
download or export); 130 Ctrl-C, 143 SIGTERM. ``--traceback`` (or ``EVENTTRANSACT_TRACEBACK=1``) prints
the full traceback of an error instead of its one line.
"""

from __future__ import annotations

import difflib
import errno
import os
import re
import sys
import traceback
from collections.abc import Callable

from eventtransact.commands.config import summarize_parse_error

EXIT_OK, EXIT_UNEXPECTED, EXIT_USAGE, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143
TRACEBACK_FLAG = "--traceback"
TRACEBACK_ENV = "EVENTTRANSACT_TRACEBACK"


class UserError(ValueError):
    """A mistake in the command's arguments or inputs; the message names the value and what was expected."""


def wants_traceback(argv: list[str]) -> tuple[bool, list[str]]:
    """Whether a full traceback is asked for (``--traceback`` or the environment), and ``argv`` without the flag."""
    env = os.environ.get(TRACEBACK_ENV, "").strip().lower() not in ("", "0", "false", "no")
    return env or TRACEBACK_FLAG in argv, [a for a in argv if a != TRACEBACK_FLAG]


def _chain(err: BaseException) -> list[BaseException]:
    """``err`` and the exceptions it was raised from, outermost first."""
    out: list[BaseException] = []
    while err is not None and err not in out:
        out.append(err)
        err = err.__cause__ or (None if err.__suppress_context__ else err.__context__)
    return out


def _user_types() -> tuple[type[BaseException], ...]:
    """The exception types that are the user's to fix (imported lazily: light commands stay light)."""
    from eventtransact.events.types import EventFormatError

    types: list[type[BaseException]] = [UserError, EventFormatError, FileNotFoundError, NotADirectoryError,
                                        IsADirectoryError, PermissionError]
    if "eventtransact.training.checkpoint" in sys.modules:
        types.append(sys.modules["eventtransact.training.checkpoint"].CheckpointError)
    return tuple(types)


_UNKNOWN_MODEL = re.compile(r"Unknown model \(([^)]*)\)")
#: OS errors about the path a user gave (not about the machine): a name too long, a loop of symbolic links.
_PATH_ERRNOS = (errno.ENAMETOOLONG, errno.ELOOP)


def unknown_model_message(name: str) -> str:
    """``Unknown model (NAME)`` with the closest names timm knows."""
    try:
        import timm

        close = difflib.get_close_matches(name, timm.list_models(), n=5, cutoff=0.6)
    except Exception:  # noqa: BLE001 - the suggestion is a courtesy
        close = []
    hint = f"; did you mean {', '.join(close)}?" if close else "; `timm.list_models('PATTERN*')` lists the names"
    return f"unknown timm model {name!r} (model.model.init_args.backbone){hint}"


def _jsonargparse_error(err: BaseException) -> bool:
    return type(err).__module__.startswith("jsonargparse") or type(err).__name__ == "ArgumentError"


def close_keys(key: str, known: list[str] | tuple[str, ...] | set[str], n: int = 3) -> list[str]:
    """The valid keys nearest to a mistyped ``key``: by the whole dotted key, then by its last part."""
    known = sorted(set(known))
    close = difflib.get_close_matches(key, known, n=n, cutoff=0.75)
    if not close:
        head, _, last = key.rpartition(".")
        same = [k for k in known if k.rpartition(".")[0] == head]
        close = [f"{head}.{c}" if head else c
                 for c in difflib.get_close_matches(last, [k.rpartition(".")[2] for k in same], n=n, cutoff=0.6)]
    return close


def did_you_mean(close: list[str], prefix: str = "--") -> str:
    """``; did you mean --a, --b?`` (empty without suggestions)."""
    return f"; did you mean {', '.join(prefix + c for c in close)}?" if close else ""


def _init_params(cls: type) -> list[str]:
    """The keyword parameters of ``cls`` and of the classes its ``**kwargs`` pass to."""
    import inspect

    names: list[str] = []
    for klass in getattr(cls, "__mro__", ()):
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        params = inspect.signature(init).parameters.values()
        names += [p.name for p in params if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        if not any(p.kind == p.VAR_KEYWORD for p in params):
            break
    return names


def _option_keys(cls: type) -> list[str]:
    """``cls``'s options, with the fields of the dataclasses its options take (``frames.n_frames``)."""
    import dataclasses
    import typing

    keys = _init_params(cls)
    for klass in getattr(cls, "__mro__", ()):
        try:
            hints = typing.get_type_hints(klass.__init__)
        except Exception:  # noqa: BLE001 - an annotation that does not resolve adds no keys
            continue
        for param, hint in hints.items():
            for t in (hint, *typing.get_args(hint)):
                if dataclasses.is_dataclass(t):
                    keys += [f"{param}.{f.name}" for f in dataclasses.fields(t)]
    return keys


_UNRECOGNIZED = re.compile(r"unrecognized arguments: (\S+)")
_NOT_ACCEPTED = re.compile(r"Option '(\w+)' is not accepted")
_CLASS_PATH = re.compile(r"class_path '([\w.]+)'")
_PARSER_KEY = re.compile(r'Parser key "([^"]+)"')


def _with_option(text: str, chain: list[BaseException]) -> str:
    """A jsonargparse message with the option it is about (``--trainer.max_epochs: Expected ...``) and, for an
    option a class does not take, the nearest ones it does."""
    texts = [str(e) for e in chain if _jsonargparse_error(e)]
    key = ""
    for k in (k for t in texts for k in _PARSER_KEY.findall(t)):  # outermost first: data, then batch_size
        if not key or k.startswith(key + "."):
            key = k
        elif not (k == key or key.startswith(k + ".") or key.endswith("." + k)):
            key = f"{key}.{k}"
    bad = _NOT_ACCEPTED.search(text) or _UNRECOGNIZED.search(text)
    paths = [m for t in texts for m in _CLASS_PATH.findall(t)]
    if bad and paths and "did you mean" not in text:
        name = paths[0].rpartition(".")[2]
        wrong = bad.group(1).split("=", 1)[0].lstrip("-")
        option = f"{key}.{wrong}" if key else wrong
        try:
            module = paths[0].rpartition(".")[0]
            cls = getattr(sys.modules.get(module) or __import__(module, fromlist=[name]), name)
            close = [f"{key}.{c}" if key else c for c in close_keys(wrong, _option_keys(cls))]
        except Exception:  # noqa: BLE001 - the suggestion is a courtesy
            close = []
        return f"unknown option --{option} ({name} has no option {wrong!r}){did_you_mean(close)}"
    if key and key.rpartition(".")[2] not in text:
        text = f"--{key}: {text}"
    return text


def describe_error(err: BaseException) -> str | None:
    """One line for a known user error (looking through the chain of causes), None for an unexpected one."""
    chain = _chain(err)
    for e in chain:
        m = _UNKNOWN_MODEL.search(str(e))
        if isinstance(e, RuntimeError) and m:
            return unknown_model_message(m.group(1))
    user = _user_types()
    for e in chain:
        if isinstance(e, user):
            text = str(e) if not isinstance(e, OSError) or not e.filename else f"{e.strerror}: {e.filename}"
            return text.strip().splitlines()[0] if len(text.splitlines()) > 3 else text.strip()
        if isinstance(e, OSError) and e.errno in _PATH_ERRNOS:
            return f"{e.strerror}: {e.filename}" if e.filename else str(e)
    for e in reversed(chain):  # the innermost ValueError is the one our code raised with the value in it
        if isinstance(e, ValueError) and not _jsonargparse_error(e):
            text = str(e).strip()
            return _with_option(summarize_parse_error(text) if len(text.splitlines()) > 1 else text, chain)
    for e in chain:
        if _jsonargparse_error(e):
            return _with_option(summarize_parse_error(str(e)), chain)
    return None


def _failure_types() -> tuple[type[BaseException], ...]:
    """Known failures that are not the user's mistake (exit 1, but one line): a download or export check, a
    reader running out of memory."""
    found = []
    for module, name in (("eventtransact.data.download", "DownloadError"), ("eventtransact.deploy.export", "ExportVerificationError"),
                         ("eventtransact.events.types", "EventResourceError")):
        if module in sys.modules:
            found.append(getattr(sys.modules[module], name))
    return tuple(found)


def run_command(func: Callable[[list[str]], int | None], argv: list[str], prog: str) -> int:
    """Run a command's ``func(argv)`` under the convention of this module; returns the exit status."""
    full, argv = wants_traceback(list(argv))
    try:
        return int(func(argv) or 0)
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except SystemExit as stop:  # argparse's usage errors (2), --help (0), an interrupted fit (130/143)
        code = stop.code
        return code if isinstance(code, int) else (0 if code is None else EXIT_UNEXPECTED)
    except Exception as err:  # noqa: BLE001 - the command boundary
        message = describe_error(err)
        if full:
            traceback.print_exception(err)
        if message is not None:
            if not full:
                print(f"{prog}: error: {message}", file=sys.stderr)
                print(f"(run with {TRACEBACK_FLAG} for the full traceback)", file=sys.stderr)
            return EXIT_USAGE
        if not full and isinstance(err, _failure_types()):
            print(f"{prog}: error: {err}", file=sys.stderr)
        elif not full:
            print(f"{prog}: unexpected error: {type(err).__name__}: {err}", file=sys.stderr)
            print(f"(run with {TRACEBACK_FLAG} for the full traceback)", file=sys.stderr)
        return EXIT_UNEXPECTED
