"""Small convolutional frame encoders for low-resolution sensors, registered as timm models.

timm's image models start with a stride-4 stem built for 224-pixel photographs; at a sensor of 34x34
(N-MNIST) or 64x64 that leaves a few pixels after the first layer. These VGG-style encoders keep full
resolution in their first stage (``event_resnet_s``: the same stages built of ResNet basic blocks). Being
registered in timm's model registry, they are used like any other spatial encoder:
``--model.model.init_args.backbone=event_cnn_s``. ``temporal_shift`` (``backbone_kwargs``) shifts a fraction of
the channels between neighbouring frames before each convolution (TSM), so that the encoder sees motion.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import Any

import torch
from timm.models import register_model
from torch import Tensor, nn

__all__ = ["EventCNN", "ResidualBlock", "ShiftConv2d", "temporal_shift", "event_cnn_s", "event_cnn_m",
           "event_resnet_s"]


def temporal_shift(x: Tensor, n_frames: int, fold: int) -> Tensor:
    """TSM's shift (Lin et al. 2019) on the frames of clips folded into the batch, ``(B * n, C, H, W)``: the
    first ``fold`` channels of each frame are taken from the frame before it, the next ``fold`` from the frame
    after it (zeros past a clip's ends), the rest are left. No weights and no arithmetic: the convolution after
    it then mixes each frame with its neighbours."""
    if x.shape[0] % n_frames:
        raise ValueError(f"temporal shift over clips of {n_frames} frames got {x.shape[0]} frames, "
                         f"not a whole number of clips")
    clips = x.unflatten(0, (-1, n_frames))  # (B, n, C, H, W)
    zero = torch.zeros_like(clips[:, :1, :fold])
    back = torch.cat([zero, clips[:, :-1, :fold]], dim=1)  # frame t gets frame t-1's channels
    ahead = torch.cat([clips[:, 1:, fold:2 * fold], zero], dim=1)  # frame t gets frame t+1's channels
    return torch.cat([back, ahead, clips[:, :, 2 * fold:]], dim=2).flatten(0, 1)


class ShiftConv2d(nn.Conv2d):
    """A 3x3 convolution (padding 1, no bias) whose input is first :func:`temporal_shift`-ed: ``fraction`` of its
    channels, half each way, over clips of ``n_frames`` frames (the count :meth:`EventCNN.clip_frames` sets for
    each batch of clips; frames cannot be shifted alone). Its parameters are an ``nn.Conv2d``'s, under the same
    names, so weights of the encoder without the shift load into it (TSM is often fine-tuned from a 2D network)."""

    def __init__(self, c_in: int, c_out: int, fraction: float) -> None:
        super().__init__(c_in, c_out, 3, padding=1, bias=False)
        self.fold = int(c_in * fraction / 2)
        if self.fold < 1:
            raise ValueError(f"temporal_shift={fraction} shifts no channel of a {c_in}-channel layer (it needs at "
                             f"least {2 / c_in:.3g}: one channel each way)")
        self.n_frames: int | None = None

    def forward(self, x: Tensor) -> Tensor:
        if self.n_frames is None:
            raise ValueError("a temporal-shift encoder embeds whole clips, not frames alone: its frames see "
                             "their neighbours (EventCNN.clip_frames sets the clip length)")
        return super().forward(temporal_shift(x, self.n_frames, self.fold))


def _conv3x3(c_in: int, c_out: int, shift: float) -> nn.Conv2d:
    return ShiftConv2d(c_in, c_out, shift) if shift else nn.Conv2d(c_in, c_out, 3, padding=1, bias=False)


class ResidualBlock(nn.Module):
    """Two 3x3 conv-BN layers and an identity (or 1x1 conv-BN, where the width changes) shortcut, then
    ReLU: ResNet's basic block at stride 1 (He et al. 2016). ``shift``: a fraction of the channels entering
    the body shifted in time first (:class:`ShiftConv2d`, TSM's residual shift; 0: none)."""

    def __init__(self, c_in: int, c_out: int, shift: float = 0.0) -> None:
        super().__init__()
        self.body = nn.Sequential(
            _conv3x3(c_in, c_out, shift), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
            nn.Conv2d(c_out, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out),
        )
        self.shortcut = (nn.Identity() if c_in == c_out else
                         nn.Sequential(nn.Conv2d(c_in, c_out, 1, bias=False), nn.BatchNorm2d(c_out)))
        self.act = nn.ReLU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        return self.act(self.body(x) + self.shortcut(x))


class EventCNN(nn.Module):
    """Stages of ``depth`` 3x3 conv-BN-ReLU blocks (widths ``widths``; with ``residual``, ``depth``
    :class:`ResidualBlock` of two convs each), 2x2 max pooling between stages,
    average pooling to a ``pool`` x ``pool`` grid (1: global); ``num_classes = 0`` returns the pooled
    ``(N, widths[-1] * pool**2)`` features. A grid keeps where in the frame the strokes are, which a global
    average discards; the last feature map's side must be a multiple of ``pool`` (an exact, exportable pooling),
    checked here when ``img_size`` (the frame side) is given, else at the first frame.

    ``temporal_shift``: the fraction of channels shifted between neighbouring frames before every 3x3 convolution
    but the first (:class:`ShiftConv2d`; TSM, Lin et al. 2019): the encoder then sees motion across frames as
    a 3D CNN does, at no extra cost, but a frame's embedding depends on its clip, so frames are embedded a clip
    at a time (:meth:`clip_frames`) and a stream cannot reuse them. 0 (default): frames are independent."""

    def __init__(
        self,
        widths: Sequence[int] = (32, 64, 128),
        depth: int = 1,
        in_chans: int = 2,
        num_classes: int = 0,
        drop_rate: float = 0.0,
        pool: int = 1,
        img_size: int | None = None,
        residual: bool = False,
        temporal_shift: float = 0.0,
    ) -> None:
        super().__init__()
        if not 0.0 <= float(temporal_shift) <= 1.0:
            raise ValueError(f"EventCNN temporal_shift is the fraction of channels shifted in time, from 0 to 1, "
                             f"got {temporal_shift!r}")
        if not widths or depth < 1:
            raise ValueError(f"EventCNN needs at least one stage and depth >= 1, got widths={widths}, depth={depth}")
        if isinstance(pool, bool) or not isinstance(pool, int) or pool < 1:
            raise ValueError(f"EventCNN pool must be a positive integer (the side of the pooled grid), got {pool!r}")
        layers: list[nn.Module] = []
        c = in_chans
        for i, w in enumerate(widths):
            if i:
                layers.append(nn.MaxPool2d(2))
            for _ in range(depth):
                shift = float(temporal_shift) if layers else 0.0  # not the raw polarity channels
                if residual:
                    layers.append(ResidualBlock(c, w, shift))
                else:
                    layers += [_conv3x3(c, w, shift), nn.BatchNorm2d(w), nn.ReLU(inplace=True)]
                c = w
        self.features = nn.Sequential(*layers)
        self.pool = pool
        self.n_stages = len(widths)
        self._cell: tuple[int, int] | None = None  # the pooling kernel, fixed where the frame size is known
        if img_size is not None:
            side = int(img_size)
            for _ in range(self.n_stages - 1):
                side //= 2  # MaxPool2d(2) floors
            self._check_pool(side, side)
            self._cell = (side // pool, side // pool)
        self.num_features = c * pool * pool
        self.head_drop = nn.Dropout(drop_rate)
        self.head = nn.Linear(self.num_features, num_classes) if num_classes else nn.Identity()
        self.pretrained_cfg = {"first_conv": "features.0.body.0" if residual else "features.0", "classifier": "head"}
        #: Whether a frame's embedding depends on that frame alone (False with ``temporal_shift``); fixed when built.
        self.frames_independent = not self._shifts()
        if temporal_shift and self.frames_independent:
            raise ValueError(f"EventCNN temporal_shift={temporal_shift} has no convolution to shift before: it "
                             f"needs more than one convolution (widths={tuple(widths)}, depth={depth})")

    def _shifts(self) -> list[ShiftConv2d]:
        return [m for m in self.modules() if isinstance(m, ShiftConv2d)]

    @contextlib.contextmanager
    def clip_frames(self, n_frames: int) -> Iterator[None]:
        """Inside: the batch is clips of ``n_frames`` frames, in order (the temporal shift's unit); the clip
        length before is restored on leaving, also after an error."""
        shifts = self._shifts()
        before = [m.n_frames for m in shifts]
        for m in shifts:
            m.n_frames = int(n_frames)
        try:
            yield
        finally:
            for m, n in zip(shifts, before, strict=True):
                m.n_frames = n

    def forward_features(self, x: Tensor) -> Tensor:
        """``(N, C, H, W)`` -> feature map ``(N, D, H', W')``."""
        return self.features(x)

    def forward_head(self, x: Tensor, pre_logits: bool = False) -> Tensor:
        if self.pool == 1:
            x = x.mean((2, 3))  # (N, D)
        else:
            h, w = int(x.shape[-2]), int(x.shape[-1])
            if self._cell is None:  # frame size not given when built: this map sets the cells
                self._check_pool(h, w)
                cell = (h // self.pool, w // self.pool)
            else:  # a constant kernel: under export the traced shape is symbolic
                cell = self._cell
                if not torch.jit.is_tracing() and (h, w) != (cell[0] * self.pool, cell[1] * self.pool):
                    raise ValueError(f"EventCNN was built for frames giving a {cell[0] * self.pool}x"
                                     f"{cell[1] * self.pool} feature map, got {h}x{w}")
            x = nn.functional.avg_pool2d(x, cell).flatten(1)  # (N, D * pool**2)
        x = self.head_drop(x)
        return x if pre_logits else self.head(x)

    def forward(self, x: Tensor) -> Tensor:
        return self.forward_head(self.forward_features(x))

    def _check_pool(self, h: int, w: int) -> None:
        """The last feature map ``h`` x ``w`` must tile into ``pool`` x ``pool`` equal cells."""
        if self.pool > 1 and (h < self.pool or w < self.pool or h % self.pool or w % self.pool):
            raise ValueError(f"EventCNN pool={self.pool} needs a last feature map whose sides are multiples of it, "
                             f"got {h}x{w} (the frame halved, rounding down, at each of {self.n_stages - 1} "
                             f"poolings); choose pool among the divisors of {h} and {w}, or another img_size")


def _build(preset: tuple[Sequence[int], int], pretrained: bool, **kwargs: Any) -> EventCNN:
    """An :class:`EventCNN`; ``widths``/``depth`` in ``kwargs`` (``backbone_kwargs``) override the preset."""
    widths, depth = kwargs.pop("widths", preset[0]), kwargs.pop("depth", preset[1])
    if pretrained:
        raise ValueError("EventCNN encoders have no published weights: set pretrained_path to a file of your own")
    for key in ("pretrained_cfg", "pretrained_cfg_overlay", "cache_dir"):  # timm's factory arguments
        kwargs.pop(key, None)
    return EventCNN(widths=widths, depth=depth, **kwargs)


@register_model
def event_cnn_s(pretrained: bool = False, **kwargs: Any) -> EventCNN:
    """32-64-128 channels, one conv per stage (0.1 M parameters)."""
    return _build(((32, 64, 128), 1), pretrained, **kwargs)


@register_model
def event_cnn_m(pretrained: bool = False, **kwargs: Any) -> EventCNN:
    """64-128-256 channels, two convs per stage (1.1 M parameters)."""
    return _build(((64, 128, 256), 2), pretrained, **kwargs)


@register_model
def event_resnet_s(pretrained: bool = False, **kwargs: Any) -> EventCNN:
    """32-64-128 channels, two residual blocks (four convs) per stage (0.7 M parameters)."""
    kwargs.setdefault("residual", True)
    return _build(((32, 64, 128), 2), pretrained, **kwargs)
