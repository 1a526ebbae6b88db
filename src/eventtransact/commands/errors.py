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
            return summarize_parse_error(text) if len(text.splitlines()) > 1 else text
    for e in chain:
        if _jsonargparse_error(e):
            return summarize_parse_error(str(e))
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
