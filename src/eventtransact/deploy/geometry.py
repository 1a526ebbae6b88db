"""Does a recording fit the model? The same check for predict, test, stream and the exported model.

Another sensor size with the training aspect ratio is a warning (frames are resized as in training); another
aspect ratio is an error (shapes come out stretched differently than in training) unless the caller opts in;
a recording shorter than one clip is a warning (the frames past its end are empty). Standard library only.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence


class GeometryWarning(UserWarning):
    """A recording the model can read but was not trained on (another sensor size, shorter than a clip)."""


class GeometryError(ValueError):
    """A recording whose geometry cannot be matched to the model's (another aspect ratio)."""


#: Aspect ratios closer than this (relative) count as the same.
ASPECT_TOLERANCE = 0.02
OPT_IN = "--allow-other-sensor"


def clip_span_us(frames) -> float:
    """The time one clip covers: ``(n_frames - 1) * spacing + rho``."""
    return (int(frames.n_frames) - 1) * float(frames.spacing_us) + float(frames.rho_us)


def geometry_problems(name: str, sensor: Sequence[int], duration_us: float | None, trained_sensor: Sequence[int],
                      frames=None, allow_other_sensor: bool = False, opt_in: str = OPT_IN) -> list[str]:
    """The warnings about recording ``name`` for a model trained on ``trained_sensor`` with clips of ``frames``;
    raises :class:`GeometryError` for another aspect ratio unless ``allow_other_sensor``."""
    out = []
    w, h = int(sensor[0]), int(sensor[1])
    tw, th = int(trained_sensor[0]), int(trained_sensor[1])
    whose = f"{name}'s sensor is" if name.startswith("the ") else f"{name}: sensor"  # the stream's / a file's
    if (w, h) != (tw, th):
        same_aspect = abs((w / h) / (tw / th) - 1.0) <= ASPECT_TOLERANCE
        if not same_aspect and not allow_other_sensor:
            raise GeometryError(
                f"{whose} {w}x{h} (aspect {w / h:.2f}) but the model was trained on {tw}x{th} (aspect "
                f"{tw / th:.2f}): its frames would be stretched differently than in training; record with the "
                f"training sensor, or pass {opt_in} to go on anyway")
        out.append(f"{whose} {w}x{h}, the model was trained on {tw}x{th}"
                   + ("; frames are resized as in training" if same_aspect else
                      f"; another aspect ratio ({opt_in}): the predictions are not to be trusted"))
    if frames is not None and duration_us is not None:
        span = clip_span_us(frames)
        if duration_us < span:
            out.append(f"{name}: {duration_us / 1e6:.2f} s long, shorter than one clip ({span / 1e6:.2f} s: "
                       f"{frames.n_frames} frames {float(frames.spacing_us) / 1e3:g} ms apart); the frames past "
                       "its end are empty")
    return out


def warn_geometry(*args, **kwargs) -> list[str]:
    """:func:`geometry_problems`, each issued as a :class:`GeometryWarning` (for the Python API)."""
    found = geometry_problems(*args, **kwargs)
    for message in found:
        warnings.warn(message, GeometryWarning, stacklevel=3)
    return found
