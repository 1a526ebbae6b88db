"""Checks every command makes before it starts work: the output can be written, counts are in range,
the checkpoint is one (each a :class:`~eventtransact.commands.errors.UserError` naming the value)."""

from __future__ import annotations

import os
from pathlib import Path

from eventtransact.commands.errors import UserError

#: The first bytes of a checkpoint torch writes: a zip archive (torch >= 1.6) or a legacy pickle.
_CHECKPOINT_MAGIC = (b"PK\x03\x04", b"\x80")


def output_path(value: str | os.PathLike, option: str = "--output", suffixes: tuple[str, ...] = ()) -> Path:
    """``value`` as an output file: its folder must exist and be writable, it must not be a folder, and
    (with ``suffixes``) it must end in one of them."""
    path = Path(value)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a folder; give a file name")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"{option} {path}: the folder {folder} does not exist (create it first)")
    if not os.access(folder, os.W_OK):
        raise UserError(f"{option} {path}: the folder {folder} is not writable")
    if suffixes and path.suffix.lower() not in suffixes:
        raise UserError(f"{option} {path}: expected a file ending in {' or '.join(suffixes)}")
    return path


def in_range(option: str, value: float | None, low: float | None = None, high: float | None = None,
             *, exclusive_low: bool = False) -> None:
    """``value`` (None: not given) within ``[low, high]`` (``(low, high]`` with ``exclusive_low``)."""
    if value is None:
        return
    too_low = low is not None and (value <= low if exclusive_low else value < low)
    too_high = high is not None and value > high
    if too_low or too_high or value != value:  # NaN is never in range
        lo = "" if low is None else (f"> {low:g}" if exclusive_low else f">= {low:g}")
        hi = "" if high is None else f"<= {high:g}"
        raise UserError(f"{option} must be {' and '.join(x for x in (lo, hi) if x)}, got {value:g}")


def threads(value: int | None) -> None:
    """``--threads N``: a positive number of threads (None: torch's default); sets torch's."""
    if value is None:
        return
    in_range("--threads", value, 1, os.cpu_count() or 1024)
    import torch

    torch.set_num_threads(int(value))


def checkpoint_file(value: str | os.PathLike) -> Path:
    """``--ckpt_path``: an existing, non-empty file that starts like a PyTorch checkpoint."""
    path = Path(value)
    if not path.exists():
        raise UserError(f"checkpoint not found: {path}")
    if not path.is_file():
        raise UserError(f"--ckpt_path {path}: not a file")
    with path.open("rb") as f:
        head = f.read(4)
    if not head:
        raise UserError(f"{path}: the checkpoint is empty (0 bytes)")
    if not head.startswith(_CHECKPOINT_MAGIC):
        raise UserError(f"{path}: not a PyTorch checkpoint (a checkpoint written by `eventtransact fit` is a zip "
                        f"archive starting with PK; this file starts with {head!r})")
    return path


def load_checkpoint(value: str | os.PathLike):
    """:func:`~eventtransact.training.checkpoint.load_trained` of a checked ``--ckpt_path``; any failure to read it is
    a :class:`UserError` naming the file."""
    from eventtransact.training.checkpoint import CheckpointError, load_trained

    path = checkpoint_file(value)
    try:
        return load_trained(path)
    except CheckpointError:
        raise
    except (KeyError, TypeError, AttributeError, RuntimeError, EOFError, OSError, ValueError) as err:
        raise UserError(f"{path}: not a readable EventTransAct checkpoint ({type(err).__name__}: {err})") from err
