"""Baselines: torchvision video models (random weights) adapted to event clips.

The paper compares VTN with I3D and Video Swin (Table V). torchvision has no I3D; it has R3D-18,
R(2+1)D-18, S3D and Video Swin (``swin3d_t``, ``swin3d_b`` - the 88 M-parameter model of the table).
:func:`build_baseline` builds one with ``weights=None`` and adapts it to event frames:

* the first convolution takes ``in_chans`` channels (2 polarities) instead of 3; it is a fresh layer
  with the original's kernel, stride and padding, initialised as the model initialises that layer;
* the classifier has ``num_classes`` outputs;
* S3D's fixed ``AvgPool3d((2, 7, 7))`` becomes a global average pool: the same at 16 x 224 x 224 (the
  features are 2 x 7 x 7 there), and it lets smaller clips through;
* S3D's BatchNorm momentum, 0.001 in torchvision (set for long Kinetics trainings), becomes PyTorch's
  default 0.1 (:data:`S3D_BN_MOMENTUM`): at 0.001 the running statistics that evaluation uses have moved a
  quarter of the way from their initial values after 300 steps, so a model trained for a few hundred steps
  predicts one class in eval mode while it fits its training data.

torchvision's video models take ``(B, C, T, H, W)``; our clips are ``(B, n, C, H, W)``.
:class:`VideoBaseline` wraps a model and does the permutation, so that it is a drop-in for the VTN's
``forward`` (it returns the logits only: there are no per-frame embeddings).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from torch import Tensor, nn
from torchvision.models import video as tv_video

__all__ = ["BASELINES", "VideoBaseline", "VideoClassifier", "build_baseline", "count_parameters"]


def _kaiming_fan_out(conv: nn.Conv3d) -> None:  # VideoResNet's and S3D's conv init
    nn.init.kaiming_normal_(conv.weight, mode="fan_out", nonlinearity="relu")


def _torch_default(conv: nn.Conv3d) -> None:  # Video Swin keeps PyTorch's default for its patch conv
    conv.reset_parameters()


def _replace_conv(parent: nn.Module, attr: str, in_chans: int, init: Callable[[nn.Conv3d], None]) -> None:
    old = getattr(parent, attr)
    if not isinstance(old, nn.Conv3d):
        raise TypeError(f"expected a Conv3d at {attr!r}, found {type(old).__name__}")
    if old.in_channels == in_chans:
        return
    new = nn.Conv3d(
        in_chans,
        old.out_channels,
        kernel_size=old.kernel_size,
        stride=old.stride,
        padding=old.padding,
        dilation=old.dilation,
        groups=old.groups,
        bias=old.bias is not None,
        padding_mode=old.padding_mode,
    )
    init(new)
    if new.bias is not None:
        nn.init.zeros_(new.bias)
    setattr(parent, attr, new)


def _stem_resnet(model: nn.Module, in_chans: int) -> None:  # r3d_18, r2plus1d_18: stem[0]
    _replace_conv(model.stem, "0", in_chans, _kaiming_fan_out)


#: S3D's BatchNorm momentum here (torchvision: 0.001); see the module docstring.
S3D_BN_MOMENTUM = 0.1


def _adapt_s3d(model: nn.Module, in_chans: int) -> None:  # features[0] = TemporalSeparableConv; [0][0] spatial conv
    _replace_conv(model.features[0][0], "0", in_chans, _kaiming_fan_out)
    model.avgpool = nn.AdaptiveAvgPool3d(1)
    for m in model.modules():
        if isinstance(m, nn.BatchNorm3d):
            m.momentum = S3D_BN_MOMENTUM


def _stem_swin(model: nn.Module, in_chans: int) -> None:  # patch_embed.proj
    _replace_conv(model.patch_embed, "proj", in_chans, _torch_default)


#: name -> (torchvision builder, adapter: the stem, and S3D's pooling and BatchNorm momentum). Each builder
#: takes ``weights`` and ``num_classes``.
BASELINES: dict[str, tuple[Callable[..., nn.Module], Callable[[nn.Module, int], None]]] = {
    "r3d_18": (tv_video.r3d_18, _stem_resnet),
    "r2plus1d_18": (tv_video.r2plus1d_18, _stem_resnet),
    "s3d": (tv_video.s3d, _adapt_s3d),
    "swin3d_t": (tv_video.swin3d_t, _stem_swin),
    "swin3d_b": (tv_video.swin3d_b, _stem_swin),
}


class VideoBaseline(nn.Module):
    """A torchvision video model on our clip layout: ``(B, n, C, H, W)`` -> logits ``(B, num_classes)``.

    ``model`` takes ``(B, C, T, H, W)``; :meth:`forward` permutes our layout into it.
    """

    def __init__(self, model: nn.Module, name: str, num_classes: int, in_chans: int) -> None:
        super().__init__()
        self.model = model
        self.name = name
        self.num_classes = num_classes
        self.in_chans = in_chans

    def forward(self, x: Tensor) -> Tensor:
        if x.ndim != 5 or x.shape[2] != self.in_chans:
            raise ValueError(f"expected a clip (B, n, {self.in_chans}, H, W), got {tuple(x.shape)}")
        return self.model(x.transpose(1, 2))  # (B, n, C, H, W) -> (B, C, n, H, W)

    def extra_repr(self) -> str:
        return f"name={self.name!r}, num_classes={self.num_classes}, in_chans={self.in_chans}"


def build_baseline(name: str, num_classes: int, in_chans: int = 2) -> VideoBaseline:
    """torchvision video model ``name`` (one of :data:`BASELINES`) with random weights, adapted to
    ``in_chans``-channel event frames and ``num_classes`` classes, wrapped for ``(B, n, C, H, W)`` clips.

    Smallest inputs: R3D-18 and R(2+1)D-18 take any clip (1 frame, 16 x 16 pixels); S3D needs 5 frames
    and 32 x 32 pixels (it downsamples time by 8); Video Swin pads to its patch size (2 x 4 x 4) and
    shrinks its attention window (8 x 7 x 7) to inputs smaller than it. (With torch 2.14 on CPU, the
    backward pass of S3D's first temporal convolution crashes the process for exactly 5 frames, in
    oneDNN; 6 or more are fine.)
    """
    if name not in BASELINES:
        raise ValueError(f"unknown baseline {name!r}; expected one of {sorted(BASELINES)}")
    if num_classes < 1:
        raise ValueError(f"num_classes must be >= 1, got {num_classes}")
    if in_chans < 1:
        raise ValueError(f"in_chans must be >= 1, got {in_chans}")
    builder, adapt_stem = BASELINES[name]
    model = builder(weights=None, num_classes=num_classes)
    adapt_stem(model, in_chans)
    return VideoBaseline(model, name, num_classes, in_chans)


#: The layer of each baseline that gives the logits (in the torchvision model).
CLASSIFIERS = {"r3d_18": "fc", "r2plus1d_18": "fc", "s3d": "classifier.1", "swin3d_t": "head", "swin3d_b": "head"}

#: The smallest clip each baseline takes: (frames, pixels); see :func:`build_baseline`.
MIN_INPUT = {"r3d_18": (1, 16), "r2plus1d_18": (1, 16), "s3d": (6, 32), "swin3d_t": (2, 16), "swin3d_b": (2, 16)}


class ClassifierOutput(NamedTuple):
    """What :meth:`VideoClassifier.forward` returns: the logits; no per-frame embeddings (``None``)."""

    logits: Tensor
    frame_embeddings: None = None


class VideoClassifier(nn.Module):
    """A torchvision video baseline as the model of ``eventtransact fit``, trained like the VTN (with
    ``alpha = 0``: it has no per-frame embeddings for ``L_EC``)::

        model:
          model:
            class_path: eventtransact.models.VideoClassifier
            init_args: {arch: r3d_18}

    ``num_classes``, ``num_frames``, ``img_size`` and ``in_chans`` come from the data module as for the
    VTN; a clip smaller than the model takes is an error at construction.
    """

    projector = None  # no projection head: L_EC is not defined for it

    def __init__(self, arch: str = "r3d_18", num_classes: int = 11, in_chans: int = 2, num_frames: int = 16,
                 img_size: int = 224) -> None:
        super().__init__()
        #: The constructor arguments, stored in checkpoints so a trained model can be rebuilt.
        self.config: dict[str, Any] = {"arch": arch, "num_classes": num_classes, "in_chans": in_chans,
                                       "num_frames": num_frames, "img_size": img_size}
        if arch not in BASELINES:
            raise ValueError(f"unknown baseline arch {arch!r}; expected one of {sorted(BASELINES)}")
        frames, pixels = MIN_INPUT[arch]
        if num_frames < frames or img_size < pixels:
            raise ValueError(f"{arch} needs clips of at least {frames} frames of {pixels}x{pixels} pixels, "
                             f"got {num_frames} frames of {img_size}x{img_size}")
        self.net = build_baseline(arch, num_classes, in_chans)
        #: The submodule that gives the logits (left fresh when a fit starts from a model of other classes).
        self.classifier_name = f"net.model.{CLASSIFIERS[arch]}"
        self.num_classes = num_classes
        self.num_frames = num_frames
        self.img_size = img_size
        self.in_chans = in_chans

    def forward(self, x: Tensor) -> ClassifierOutput:
        """Clip ``(B, n, C, H, W)`` -> :class:`ClassifierOutput` (logits ``(B, num_classes)``)."""
        return ClassifierOutput(self.net(x))


def count_parameters(model: nn.Module) -> int:
    """Number of parameters (trainable or not)."""
    return sum(p.numel() for p in model.parameters())

