"""A trained classifier as a frozen teacher: its logits on the student's own training clips (knowledge distillation).

The teacher is any checkpoint of ``eventtransact fit`` (a VTN or a 3D CNN) trained on the same classes with the same
clip recipe, so that it reads the very tensors the student trains on, augmentation included (the "consistent
teacher" of Beyer et al., 2022). It is not part of the student: not in its state dict, its checkpoints, its optimiser
or its exported model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

import torch
from torch import Tensor, nn

from eventtransact.data.transforms import FrameSpec
from eventtransact.training.checkpoint import CheckpointError, load_trained

__all__ = ["TEACHER_PRECISIONS", "Teacher", "frame_differences", "load_teacher"]

TEACHER_PRECISIONS: tuple[str, ...] = ("32", "bf16")


def frame_differences(teacher: FrameSpec, student: FrameSpec) -> list[str]:
    """The fields in which two clip recipes differ, as ``name: teacher X, student Y``."""
    a, b = asdict(teacher), asdict(student)
    return [f"{k}: teacher {a[k]!r}, student {b[k]!r}" for k in a if a[k] != b[k]]


class Teacher:
    """A frozen classifier called on a batch of clips ``(B, n, C, H, W)`` -> logits ``(B, classes)``, without
    gradients, in evaluation mode, in float32 or under bf16 autocast (``precision``)."""

    def __init__(self, model: nn.Module, precision: str = "32", path: str = "") -> None:
        if precision not in TEACHER_PRECISIONS:
            raise ValueError(f"teacher precision must be one of {list(TEACHER_PRECISIONS)}, got {precision!r}")
        self.model = model.eval().requires_grad_(False)
        self.precision = precision
        self.path = path

    def to(self, device: torch.device | str) -> Teacher:
        """Moves the teacher's weights to ``device``."""
        self.model.to(device)
        return self

    def __call__(self, clip: Tensor) -> Tensor:
        self.model.eval()  # the student's train() never reaches it (it is not a submodule), but be sure
        device = clip.device.type
        # "32" also under a bf16-mixed fit, whose autocast would otherwise reach the teacher
        cast = (torch.autocast(device, dtype=torch.bfloat16) if self.precision == "bf16"
                else torch.autocast(device, enabled=False))
        with torch.no_grad(), cast:  # float32 input: a bf16-true fit's clips meet the teacher's float32 weights
            return self.model(clip.float()).logits.float()


def load_teacher(path: str | Path, classes: Sequence[str], frames: FrameSpec | None,
                 precision: str = "32") -> Teacher:
    """The classifier of the checkpoint at ``path`` as a :class:`Teacher`, after checking that it was trained on
    ``classes`` (the same names in the same order) and with the clip recipe ``frames`` (``None``: not checked).

    Raises :class:`~eventtransact.training.checkpoint.CheckpointError` naming the file and what differs.
    """
    path = Path(path).expanduser()
    trained = load_trained(path)
    if tuple(trained.classes) != tuple(str(c) for c in classes):
        raise CheckpointError(f"{path}: the teacher was trained on the classes {list(trained.classes)}, the student "
                              f"trains on {list(classes)}: distillation needs the same classes in the same order")
    if frames is not None:
        diff = frame_differences(trained.frames, frames)
        if diff:
            raise CheckpointError(f"{path}: the teacher's clips differ from the student's ({'; '.join(diff)}): it "
                                  "reads the student's training clips, so train it with the same data.frames")
    return Teacher(trained.model, precision, str(path))
