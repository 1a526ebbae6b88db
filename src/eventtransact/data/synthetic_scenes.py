"""The synthetic gesture scenes of the embedded data set: a hand on a forearm over a textured background,
moving as one of :data:`GESTURE_CLASSES`, rendered and fed to the ESIM core
(:func:`eventtransact.events.simulate.log_frames_to_events`).

:func:`simulate_gesture` renders the hand (a shaded, textured soft disk) on the forearm (a soft capsule)
over a static textured background, frame by frame at adaptive times (a new frame once the object may
have moved ``max_shift_px``, as ESIM's adaptive sampling does) and only in the window around the moving
object, since static pixels never fire. The hand is always brighter than the background (random contrast
1.8-3.5x), so ON events lead and OFF events trail a moving edge. Event rate with the defaults (1-3 s
recordings, all 7 classes): at 128x128 a median of ~75 k events per second of recording (5th-95th
percentile ~25 k - 170 k; push_pull is the sparsest class at ~30 k, the circles the densest at ~115 k);
at 64x64 ~20 k (6 k - 40 k).

Determinism: every random draw comes from ``numpy.random.default_rng`` seeded by (seed, label), so a
(label, seed) pair gives the same recording on every machine with the same NumPy release (see
:mod:`eventtransact.events.simulate`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from eventtransact.events.simulate import (
    DEFAULT_CONFIG,
    Chunk,
    SimulatorConfig,
    check_seed,
    log_frames_to_events,
    split_rng,
)
from eventtransact.events.types import EventStream

#: The gesture classes of :func:`simulate_gesture`, in label order. Position, size, speed, phase, duration,
#: contrast and background are random per recording; the classes differ by their motion:
#: left_wave / right_wave: forearm pivoting about an elbow in the left / right half, hand leaning outwards;
#: clockwise / counter_clockwise: hand on a tilted ellipse, turning clockwise / anticlockwise on screen
#: (y points down); up_down: vertical oscillation; push_pull: hand approaching and receding (its image
#: grows and shrinks in place); other: a random smooth path (a Catmull-Rom spline through random points).
GESTURE_CLASSES: tuple[str, ...] = (
    "left_wave",
    "right_wave",
    "clockwise",
    "counter_clockwise",
    "up_down",
    "push_pull",
    "other",
)


_CHUNK = 32  # rendered steps per chunk (one window and one candidate-pixel set per chunk)


@dataclass(frozen=True)
class _Path:
    """Per-frame geometry: hand centre (cx, cy) and radius r; forearm from (ax, ay) to the hand, half-width aw."""

    cx: np.ndarray
    cy: np.ndarray
    r: np.ndarray
    ax: np.ndarray
    ay: np.ndarray
    aw: np.ndarray


def _catmull_rom(points: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Catmull-Rom spline through ``points`` (P, 2) at parameter ``u`` in [0, P - 3] (one unit per segment)."""
    i = np.clip(np.floor(u).astype(np.int64), 0, points.shape[0] - 4)
    s = (u - i)[:, None]
    p0, p1, p2, p3 = points[i], points[i + 1], points[i + 2], points[i + 3]
    return 0.5 * (
        2.0 * p1
        + (p2 - p0) * s
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * s**2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * s**3
    )


def _gesture_path(
    label: int, t_s: np.ndarray, width: int, height: int, rng: np.random.Generator
) -> tuple[_Path, dict]:
    """The class-specific trajectory at times ``t_s`` (seconds), and the parameters drawn for it."""
    u = rng.uniform
    size = float(min(width, height))
    dur = float(t_s[-1]) if t_s.size else 1.0
    r0 = size * u(0.09, 0.13)
    aw0 = r0 * u(0.45, 0.65)
    phase = u(0.0, 2.0 * math.pi)
    drift = size * u(-0.04, 0.04, size=2) * (t_s / max(dur, 1e-9))[:, None]  # (T, 2) slow body drift
    ones = np.ones_like(t_s)
    name = GESTURE_CLASSES[label]
    params: dict = {"hand_radius": r0, "arm_half_width": aw0, "phase": phase}
    r = r0 * ones
    aw = aw0 * ones
    if name in ("left_wave", "right_wave"):
        # Forearm pivoting about the elbow, hand leaning outwards, on the signer's side of the image.
        side = -1.0 if name == "left_wave" else 1.0
        ex = width * (0.5 + side * u(0.08, 0.22))
        ey = height * u(0.6, 0.78)
        length = size * u(0.22, 0.3)
        freq = u(1.5, 3.0)
        amp = u(0.4, 0.7)
        lean = side * u(0.0, 0.25)
        theta = lean + amp * np.sin(2.0 * math.pi * freq * t_s + phase)
        ax, ay = ex * ones, ey * ones
        cx, cy = ex + length * np.sin(theta), ey - length * np.cos(theta)
        params.update(elbow=(ex, ey), forearm=length, freq_hz=freq, amplitude_rad=amp, lean_rad=lean)
    elif name in ("clockwise", "counter_clockwise"):
        # Hand on a tilted ellipse; with y pointing down, increasing angle is clockwise on screen.
        sense = 1.0 if name == "clockwise" else -1.0
        c = (width * u(0.35, 0.65), height * u(0.35, 0.55))
        rx = size * u(0.14, 0.22)
        ry = rx * u(0.8, 1.25)
        tilt = u(-0.5, 0.5)
        freq = u(1.0, 1.8)
        ang = phase + sense * 2.0 * math.pi * freq * t_s
        ex_, ey_ = rx * np.cos(ang), ry * np.sin(ang)
        cx = c[0] + math.cos(tilt) * ex_ - math.sin(tilt) * ey_
        cy = c[1] + math.sin(tilt) * ex_ + math.cos(tilt) * ey_
        ax = (c[0] + size * u(-0.1, 0.1)) * ones
        ay = height * u(0.95, 1.15) * ones
        params.update(centre=c, radii=(rx, ry), tilt_rad=tilt, freq_hz=freq)
    elif name == "up_down":
        c = (width * u(0.3, 0.7), height * u(0.35, 0.55))
        amp = size * u(0.14, 0.22)
        freq = u(1.2, 2.5)
        cx = c[0] + size * 0.02 * np.sin(2.0 * math.pi * u(0.2, 0.6) * t_s)
        cy = c[1] + amp * np.sin(2.0 * math.pi * freq * t_s + phase)
        ax = (c[0] + size * u(-0.12, 0.12)) * ones
        ay = height * u(0.95, 1.15) * ones
        params.update(centre=c, amplitude=amp, freq_hz=freq)
    elif name == "push_pull":
        # Hand moving towards and away from the camera: its image grows and shrinks in place.
        c = (width * u(0.3, 0.7), height * u(0.35, 0.6))
        freq = u(1.2, 2.2)
        depth = u(0.35, 0.55)
        scale = 1.0 + depth * np.sin(2.0 * math.pi * freq * t_s + phase)
        r, aw = r0 * 1.15 * scale, aw0 * 1.15 * scale
        wobble = size * 0.015 * np.sin(2.0 * math.pi * u(0.3, 0.8) * t_s + u(0, 6.3))
        # seen from slightly above, the approaching hand also drops a little in the image
        cx, cy = c[0] + wobble, c[1] + 0.5 * wobble + size * 0.06 * (scale - 1.0)
        ax = (c[0] + size * u(-0.1, 0.1)) * ones
        ay = height * u(0.95, 1.15) * ones
        params.update(centre=c, freq_hz=freq, depth=depth)
    else:  # other: a random smooth path through random points, with some change of size
        seg = u(0.2, 0.4)
        n_pts = int(math.ceil(dur / seg)) + 4
        pts = np.stack([width * u(0.2, 0.8, n_pts), height * u(0.2, 0.7, n_pts)], axis=1)
        xy = _catmull_rom(pts, t_s / seg)
        cx, cy = xy[:, 0], xy[:, 1]
        r = r0 * (1.0 + 0.15 * np.sin(2.0 * math.pi * u(0.3, 1.0) * t_s + phase))
        ax = 0.5 * cx + 0.5 * width * u(0.3, 0.7)
        ay = height * u(0.95, 1.15) * ones
        params.update(segment_s=seg, n_points=n_pts)
    path = _Path(cx + drift[:, 0], cy + drift[:, 1], r, ax + drift[:, 0], ay + drift[:, 1], aw)
    return path, params


def _upsample(grid: np.ndarray, height: int, width: int) -> np.ndarray:
    """Bilinear upsampling of a (gh, gw) grid to (height, width), elementwise only."""
    gh, gw = grid.shape

    def axis(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray]:
        pos = np.linspace(0.0, n_in - 1.0, n_out)
        i0 = np.minimum(np.floor(pos).astype(np.int64), n_in - 2)
        return i0, pos - i0

    iy, wy = axis(height, gh)
    ix, wx = axis(width, gw)
    rows = grid[iy] * (1.0 - wy)[:, None] + grid[iy + 1] * wy[:, None]
    return rows[:, ix] * (1.0 - wx)[None, :] + rows[:, ix + 1] * wx[None, :]


@dataclass(frozen=True)
class _Look:
    """Static appearance: background (H, W) with ``log_eps`` added, hand and arm intensity, shading, edge (px)."""

    background: np.ndarray
    hand: float
    arm: float
    shade: float
    edge: float
    finger_period: float  # in hand radii
    finger_phase: float
    finger_contrast: float
    finger_angle: float  # stripe direction relative to the forearm (rad)
    params: dict


def _scene_look(width: int, height: int, eps: float, rng: np.random.Generator) -> _Look:
    u = rng.uniform
    base = u(0.15, 0.5)
    g = int(rng.integers(4, 12))
    coarse = _upsample(u(-1.0, 1.0, size=(g, g)), height, width)
    fine = u(-1.0, 1.0, size=(height, width))
    contrast = u(0.1, 0.4)
    bg = (base * (1.0 + contrast * (0.8 * coarse + 0.2 * fine)) + eps).astype(np.float32)
    ratio = u(1.8, 3.5)  # the hand is brighter than the background: ON leads, OFF trails
    params = {
        "background": base,
        "texture_contrast": contrast,
        "texture_grid": g,
        "hand_ratio": ratio,
        "arm_exponent": u(0.6, 1.0),
        "shading": u(0.2, 0.5),
        "edge_px": u(0.7, 1.5),
        "finger_period": u(0.35, 0.6),
        "finger_phase": u(0.0, 2.0 * math.pi),
        "finger_angle": u(0.35, 1.2) * (1.0 if u() < 0.5 else -1.0),
        "finger_contrast": u(0.25, 0.45),
    }
    arm = base * ratio ** params["arm_exponent"]
    return _Look(
        bg,
        base * ratio,
        arm,
        params["shading"],
        params["edge_px"],
        params["finger_period"],
        params["finger_phase"],
        params["finger_contrast"],
        params["finger_angle"],
        params,
    )


def _render(
    path: _Path, sl: slice, look: _Look, eps: float, y0: int, y1: int, x0: int, x1: int
) -> np.ndarray:
    """Log intensity (K, y1 - y0, x1 - x0) of frames ``sl`` in a window: forearm over background, hand on top.

    Each part is a soft-edged shape (a linear ramp ``edge`` px wide, from squared distances) shaded
    ``1 - shade * (d / radius)^2`` towards its rim. All big arrays are updated in place.
    """
    f32 = np.float32
    xs = np.arange(x0, x1, dtype=f32)[None, None, :]  # (1, 1, w)
    ys = np.arange(y0, y1, dtype=f32)[None, :, None]  # (1, h, 1)

    def col(a: np.ndarray) -> np.ndarray:
        return a[sl].astype(f32)[:, None, None]  # (K, 1, 1)

    cx, cy, r, ax, ay, aw = (col(a) for a in (path.cx, path.cy, path.r, path.ax, path.ay, path.aw))
    ke = f32(0.5 / look.edge)
    one, zero, sh = f32(1), f32(0), f32(look.shade)
    vx, vy = cx - ax, cy - ay
    l2 = np.maximum(vx * vx + vy * vy, f32(1e-6))
    # hand disk: lin = (r^2 - d^2) * ke / r + 1/2, mask = clip(lin, 0, 1); d^2 = (c - lin) / k
    k, c = ke / r, r * ke + f32(0.5)
    lin_h = (c - k * (xs - cx) ** 2) - k * (ys - cy) ** 2  # (K, h, w)
    hand = f32(look.hand)
    b_coef = hand * sh / (k * r * r)
    img_h = lin_h * b_coef
    img_h += hand - b_coef * c + f32(eps)
    # skin texture: oblique stripes that turn with the forearm, period proportional to the hand radius
    wave = f32(2.0 * math.pi / look.finger_period) / (r * np.sqrt(l2))
    ca_, sa_ = f32(math.cos(look.finger_angle)), f32(math.sin(look.finger_angle))
    wx, wy = (ca_ * -vy - sa_ * vx) * wave, (ca_ * vx - sa_ * vy) * wave
    z = (xs - cx) * wx + ((ys - cy) * wy + f32(look.finger_phase))
    np.cos(z, out=z)
    z *= f32(look.finger_contrast)
    z += one
    img_h *= z
    np.clip(lin_h, zero, one, out=lin_h)
    # forearm capsule from (ax, ay) to (cx, cy): d^2 = |p|^2 + |v|^2 t (t - 2 s), s = p.v / |v|^2, t = clip(s)
    px, py = xs - ax, ys - ay  # (K, 1, w), (K, h, 1)
    s = px * (vx / l2) + py * (vy / l2)  # (K, h, w)
    t = np.clip(s, zero, one)
    s *= f32(-2)
    s += t
    s *= t  # t (t - 2 s)
    ka, ca = ke / aw, aw * ke + f32(0.5)
    s *= ka * l2
    lin_a = (ca - ka * px * px) - ka * py * py
    lin_a -= s
    arm = f32(look.arm)
    b_coef = arm * sh / (ka * aw * aw)
    img = lin_a * b_coef
    img += arm - b_coef * ca + f32(eps)
    np.clip(lin_a, zero, one, out=lin_a)
    bg = look.background[y0:y1, x0:x1][None]
    img -= bg
    img *= lin_a
    img += bg
    img_h -= img
    img_h *= lin_h
    img += img_h
    return np.log(img, out=img)


def _frame_index(path: _Path, max_shift_px: float, max_gap: int) -> np.ndarray:
    """Indices into a fine time grid for the rendered frames, as ESIM's adaptive sampling does.

    A new frame is taken once some point of the hand or forearm may have moved ``max_shift_px`` since
    the last one (a bound from the centre, anchor and radius changes), and at least every ``max_gap``
    grid steps.
    """

    def step(dx: np.ndarray, dy: np.ndarray, dr: np.ndarray) -> np.ndarray:
        return np.sqrt(dx * dx + dy * dy) + np.abs(dr)

    hand = step(np.diff(path.cx), np.diff(path.cy), np.diff(path.r))
    anchor = step(np.diff(path.ax), np.diff(path.ay), np.zeros(path.ax.size - 1))
    move = np.maximum(hand, anchor + np.abs(np.diff(path.aw)))
    cum = np.concatenate([[0.0], np.cumsum(move)])
    n = path.cx.size
    marks = np.searchsorted(cum, max_shift_px * np.arange(1, int(cum[-1] / max_shift_px) + 1), side="left")
    regular = np.arange(0, n, max_gap)
    return np.unique(np.concatenate([[0, n - 1], marks, regular]).clip(0, n - 1))


def _take(path: _Path, idx: np.ndarray) -> _Path:
    return _Path(*(getattr(path, f)[idx] for f in ("cx", "cy", "r", "ax", "ay", "aw")))


def _windows(
    path: _Path, edge: float, width: int, height: int
) -> Iterator[tuple[int, int, int, int, int, int]]:
    """(lo, hi, y0, y1, x0, x1) per chunk of frames ``lo:hi``: the box holding the object in frames lo-1..hi-1."""
    pad = edge + 2.0
    xmin = np.minimum(path.cx - path.r, np.minimum(path.ax, path.cx) - path.aw) - pad
    xmax = np.maximum(path.cx + path.r, np.maximum(path.ax, path.cx) + path.aw) + pad
    ymin = np.minimum(path.cy - path.r, np.minimum(path.ay, path.cy) - path.aw) - pad
    ymax = np.maximum(path.cy + path.r, np.maximum(path.ay, path.cy) + path.aw) + pad
    n_frames = path.cx.size
    for lo in range(1, n_frames, _CHUNK):
        hi = min(lo + _CHUNK, n_frames)
        s = slice(lo - 1, hi)
        x0 = int(min(max(math.floor(xmin[s].min()), 0), width))
        x1 = int(min(max(math.ceil(xmax[s].max()) + 1, 0), width))
        y0 = int(min(max(math.floor(ymin[s].min()), 0), height))
        y1 = int(min(max(math.ceil(ymax[s].max()) + 1, 0), height))
        yield lo, hi, y0, max(y1, y0), x0, max(x1, x0)


def _check_sensor(sensor_size) -> tuple[int, int]:
    try:
        ok = len(sensor_size) == 2 and all(
            isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in sensor_size
        )
    except TypeError:
        ok = False
    if not ok or not all(16 <= int(v) <= 4096 for v in sensor_size):
        raise ValueError(f"sensor_size must be (width, height) integers in [16, 4096], got {sensor_size!r}")
    return int(sensor_size[0]), int(sensor_size[1])


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def simulate_gesture(
    label: int,
    seed: int | np.random.Generator,
    *,
    sensor_size: tuple[int, int] = (128, 128),
    duration_us: int | None = None,
    config: SimulatorConfig = DEFAULT_CONFIG,
    max_shift_px: float = 0.5,
    time_step_us: int = 100,
    max_frame_gap_us: int = 5000,
) -> EventStream:
    """One synthetic recording of gesture ``label`` (an index into :data:`GESTURE_CLASSES`).

    ``seed`` fixes everything (scene, motion, sensor mismatch, noise): the same (label, seed) gives the
    same events. ``duration_us`` defaults to a random 1-3 s; events start at t = 0. The scene is
    rendered adaptively: a frame whenever the object may have moved ``max_shift_px``, on a grid of
    ``time_step_us``, at least every ``max_frame_gap_us``. ``meta`` records the class, the drawn
    parameters and the event counts.
    """
    if not _is_int(label) or not 0 <= label < len(GESTURE_CLASSES):
        raise ValueError(f"label must be an integer in [0, {len(GESTURE_CLASSES)}), got {label!r}")
    check_seed(seed)
    width, height = _check_sensor(sensor_size)
    if not isinstance(max_shift_px, (int, float)) or not 0.05 <= max_shift_px <= 5.0:
        raise ValueError(f"max_shift_px must be in [0.05, 5] pixels, got {max_shift_px!r}")
    if not _is_int(time_step_us) or not 10 <= time_step_us <= 10_000:
        raise ValueError(f"time_step_us must be an integer in [10, 10000], got {time_step_us!r}")
    if not _is_int(max_frame_gap_us) or not time_step_us <= max_frame_gap_us <= 100_000:
        raise ValueError(
            f"max_frame_gap_us must be an integer in [time_step_us={time_step_us}, 100000], got {max_frame_gap_us!r}"
        )
    label = int(label)
    if isinstance(seed, np.random.Generator):
        root = seed
    else:
        root = np.random.default_rng([int(seed), label])
    scene_rng, look_rng, sensor_rng, noise_rng = split_rng(root, 4)
    if duration_us is None:
        duration_us = int(round(scene_rng.uniform(1e6, 3e6)))
    elif not _is_int(duration_us) or not 2 * time_step_us <= duration_us <= 600_000_000:
        raise ValueError(f"duration_us must be an integer in [{2 * time_step_us}, 6e8], got {duration_us!r}")
    n_fine = int(duration_us) // int(time_step_us) + 1
    fine_t = np.arange(n_fine, dtype=np.float64) * float(time_step_us)
    fine_path, params = _gesture_path(label, fine_t * 1e-6, width, height, scene_rng)
    idx = _frame_index(fine_path, float(max_shift_px), max(1, int(max_frame_gap_us) // int(time_step_us)))
    path, t_us = _take(fine_path, idx), fine_t[idx]
    eps = float(config.log_eps)
    look = _scene_look(width, height, eps, look_rng)

    def chunks() -> Iterator[Chunk]:
        for lo, hi, y0, y1, x0, x1 in _windows(path, look.edge, width, height):
            yield t_us[lo:hi], _render(path, slice(lo, hi), look, eps, y0, y1, x0, x1), y0, x0

    first = _render(path, slice(0, 1), look, eps, 0, height, 0, width)[0]
    meta = {
        "kind": "gesture",
        "label": label,
        "class_name": GESTURE_CLASSES[label],
        "seed": None if isinstance(seed, np.random.Generator) else int(seed),
        "duration_us": int(duration_us),
        "n_rendered_frames": int(idx.size),
        "max_shift_px": float(max_shift_px),
        "motion": params,
        "look": look.params,
    }
    source = f"simulate_gesture(label={label}, seed={meta['seed']})"
    return log_frames_to_events(first, 0.0, float(t_us[-1]), chunks(), (width, height), config, sensor_rng,
                                noise_rng, source=source, meta=meta)
