"""Small convolutional frame encoders for low-resolution sensors, registered as timm models.

timm's image models start with a stride-4 stem built for 224-pixel photographs; at a sensor of 34x34
(N-MNIST) or 64x64 that leaves a few pixels after the first layer. These plain VGG-style encoders keep
full resolution in their first stage. Being registered in timm's model registry, they are used like any
other spatial encoder: ``--model.model.init_args.backbone=event_cnn_s``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from timm.models import register_model
from torch import Tensor, nn

__all__ = ["EventCNN", "event_cnn_s", "event_cnn_m"]


class EventCNN(nn.Module):
    """Stages of ``depth`` 3x3 conv-BN-ReLU blocks (widths ``widths``), 2x2 max pooling between stages,
    global average pooling; ``num_classes = 0`` returns the pooled ``(N, widths[-1])`` features."""

    def __init__(
        self,
        widths: Sequence[int] = (32, 64, 128),
        depth: int = 1,
        in_chans: int = 2,
        num_classes: int = 0,
        drop_rate: float = 0.0,
    ) -> None:
        super().__init__()
        if not widths or depth < 1:
            raise ValueError(f"EventCNN needs at least one stage and depth >= 1, got widths={widths}, depth={depth}")
        layers: list[nn.Module] = []
        c = in_chans
        for i, w in enumerate(widths):
            if i:
                layers.append(nn.MaxPool2d(2))
            for _ in range(depth):
                layers += [nn.Conv2d(c, w, 3, padding=1, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True)]
                c = w
        self.features = nn.Sequential(*layers)
        self.num_features = c
        self.head_drop = nn.Dropout(drop_rate)
        self.head = nn.Linear(c, num_classes) if num_classes else nn.Identity()
        self.pretrained_cfg = {"first_conv": "features.0", "classifier": "head"}

    def forward_features(self, x: Tensor) -> Tensor:
        """``(N, C, H, W)`` -> feature map ``(N, D, H', W')``."""
        return self.features(x)

    def forward_head(self, x: Tensor, pre_logits: bool = False) -> Tensor:
        x = self.head_drop(x.mean((2, 3)))  # (N, D)
        return x if pre_logits else self.head(x)

    def forward(self, x: Tensor) -> Tensor:
        return self.forward_head(self.forward_features(x))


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
