"""Pictures of event data: recordings as frame grids and GIFs, a clip beside its twin view, a trained
model's errors. Pure rendering in :mod:`eventtransact.viz.render`; the commands ``show``,
``show-clip`` and ``show-errors`` in :mod:`eventtransact.commands.show`."""

from eventtransact.viz.render import (
    BACKGROUND,
    OFF_COLOR,
    ON_COLOR,
    ErrorExample,
    auto_vmax,
    errors_figure,
    frame_to_rgb,
    frames_to_rgb,
    gif_frames,
    grid_figure,
    save_figure,
    twin_figure,
    write_gif,
)

__all__ = [
    "BACKGROUND",
    "OFF_COLOR",
    "ON_COLOR",
    "ErrorExample",
    "auto_vmax",
    "errors_figure",
    "frame_to_rgb",
    "frames_to_rgb",
    "gif_frames",
    "grid_figure",
    "save_figure",
    "twin_figure",
    "write_gif",
]
