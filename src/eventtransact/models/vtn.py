"""Video Transformer Network (Neimark et al. 2021) for event clips.

``VTN = G(E(F(x_1), ..., F(x_n)))``: a spatial encoder F (any timm image model) applied to each event
frame, a Longformer-style temporal encoder E over the frame embeddings with a [CLS] token, and a
classification head G on the [CLS] output. The projection head P of the event-contrastive loss works on
the frame embeddings ``F(x_t)``.

The spatial and temporal parts are separate so that a streaming recogniser can compute each frame's
embedding once (:meth:`VTN.forward_features` or :meth:`SpatialEncoder.forward_frames`) and rerun only
:meth:`VTN.forward_temporal` and :meth:`VTN.forward_head` on a buffer of cached embeddings, where the encoder
embeds each frame alone (:attr:`SpatialEncoder.frames_independent`).
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterable
from pathlib import Path
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from .heads import ClassificationHead, ProjectionHead
from .pretrained import LoadReport, create_timm_model, hub_report, load_pretrained_weights
from .temporal import LongformerTemporalEncoder

__all__ = [
    "FRAME_NORMS", "VTN", "FrameNorm", "SpatialEncoder", "VTNOutput", "coordinate_channels", "recalibrate_frame_norm",
]

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------------
# spatial encoder F


def coordinate_channels(frames: Tensor) -> Tensor:
    """The two CoordConv channels for frames ``(N, C, H, W)``: ``(N, 2, H, W)``, x then y of each pixel centre,
    from -1 (left, top) to 1 (right, bottom), in the frames' dtype and device."""
    n, _, h, w = frames.shape

    def axis(size: int) -> Tensor:  # linspace(-1, 1, size), written with arange so that it exports to ONNX in float
        return torch.arange(size, device=frames.device, dtype=frames.dtype) * (2.0 / max(size - 1, 1)) - 1.0

    ys, xs = axis(h), axis(w)
    grid = torch.stack([xs.expand(h, w), ys[:, None].expand(h, w)])  # (2, H, W)
    return grid.expand(n, 2, h, w)


class SpatialEncoder(nn.Module):
    """F: a timm image model (classifier removed) applied to every frame of a clip.

    Args:
        name: timm model name, e.g. ``vit_base_patch16_224`` (the paper), ``vit_tiny_patch16_224``,
            ``resnet18``.
        pretrained: ``True``: timm's ImageNet weights of ``name``, fetched by timm into the Hugging Face hub
            cache on first use; a string: other weights (``<name>.<tag>`` or a hub repository such as
            ``timm/vit_base_patch16_224.augreg2_in21k_ft_in1k``), see :mod:`eventtransact.models.hub`.
            ``False`` (default): random weights, nothing fetched. Offline, the error names the file to place.
        in_chans: input channels (2 polarities; 3 where a 3-channel stem is wanted).
        img_size: frame size, passed to models that take ``img_size`` (ViTs etc.).
        pretrained_path: local state-dict file, see :func:`load_pretrained_weights`; its loading report is printed.
        pretrained_strict: refuse a file that does not fit the model (see :func:`load_pretrained_weights`);
            ``False`` loads the tensors that fit.
        freeze: no gradients for the backbone; it also stays in eval mode (fixed BatchNorm statistics,
            no dropout), i.e. it is a fixed feature extractor.
        grad_checkpointing: timm's activation checkpointing (``set_grad_checkpointing``).
        model_kwargs: extra ``timm.create_model`` arguments, e.g. ``{"drop_path_rate": 0.1}``.
        coord_channels: append two fixed channels to every frame, the pixel's x and y in [-1, 1] (CoordConv,
            Liu et al. 2018); the backbone takes ``in_chans + 2`` channels. An encoder that ends in global
            pooling (CNNs, a ViT's [CLS] token at initialisation) otherwise says little about *where* in the
            frame something moved. Pretrained weights have their first layer adapted to ``in_chans + 2``
            channels as to any other count.
    """

    def __init__(
        self,
        name: str,
        in_chans: int = 2,
        img_size: int = 224,
        pretrained_path: str | None = None,
        freeze: bool = False,
        grad_checkpointing: bool = False,
        model_kwargs: dict[str, Any] | None = None,
        pretrained_strict: bool = True,
        pretrained: bool | str = False,
        coord_channels: bool = False,
    ) -> None:
        super().__init__()
        if pretrained and pretrained_path is not None:
            raise ValueError(
                f"pretrained={pretrained!r} and pretrained_path={pretrained_path!r} both name weights; "
                "set one (pretrained: false to load the local file)"
            )
        if pretrained_path is not None and not Path(pretrained_path).expanduser().is_file():
            raise FileNotFoundError(  # before building the model: fail fast
                f"pretrained weights not found: {Path(pretrained_path).expanduser()} "
                "(give a local .pth/.bin/.safetensors file)"
            )
        self.coord_channels = bool(coord_channels)
        self.model, self.takes_img_size = create_timm_model(
            name, in_chans + 2 * self.coord_channels, img_size, pretrained=pretrained, **(model_kwargs or {})
        )
        self.name = name
        self.in_chans = in_chans
        self.img_size = img_size
        self.embed_dim: int = int(getattr(self.model, "head_hidden_size", None) or self.model.num_features)
        #: What was loaded into the backbone (None: random weights); written to the run folder by
        #: :class:`eventtransact.training.callbacks.PretrainedReport`.
        self.load_report: LoadReport | None = None
        if pretrained:
            self.load_report = hub_report(self.model, name, pretrained)
            print(self.load_report, flush=True)
        if pretrained_path is not None:
            self.load_report = load_pretrained_weights(self.model, pretrained_path, strict=pretrained_strict)
            print(self.load_report, flush=True)
        if grad_checkpointing:
            try:
                self.model.set_grad_checkpointing(True)
            except (AssertionError, NotImplementedError, AttributeError) as e:
                raise ValueError(f"timm model {name!r} does not support gradient checkpointing") from e
        self.frozen = freeze
        if freeze:
            self.model.requires_grad_(False)
            self.model.eval()

    def train(self, mode: bool = True) -> SpatialEncoder:
        super().train(mode)
        if self.frozen:
            self.model.eval()
        return self

    @property
    def frames_independent(self) -> bool:
        """Whether each frame is embedded alone (False: the backbone mixes a clip's frames, e.g.
        ``EventCNN(temporal_shift=...)``; :meth:`forward_frames` then needs whole clips)."""
        return bool(getattr(self.model, "frames_independent", True))

    def forward_frames(self, frames: Tensor, clip_frames: int | None = None) -> Tensor:
        """Embed frames: ``(N, C, H, W)`` -> ``(N, D)``; independent frames, or, with ``clip_frames``, clips of that
        many frames folded into the batch (what a backbone that mixes a clip's frames needs)."""
        if frames.ndim != 4 or frames.shape[1] != self.in_chans:
            raise ValueError(f"expected frames (N, {self.in_chans}, H, W), got {tuple(frames.shape)}")
        if self.frames_independent:
            clips = contextlib.nullcontext()
        elif clip_frames is None:
            raise ValueError(f"the spatial encoder {self.name!r} mixes neighbouring frames (temporal shift): embed "
                             "whole clips (forward, or forward_frames with clip_frames), not frames alone")
        else:
            clips = self.model.clip_frames(clip_frames)
        if self.coord_channels:
            frames = torch.cat([frames, coordinate_channels(frames)], dim=1)
        with clips:
            out = self.model(frames)
        if out.ndim != 2:
            raise RuntimeError(
                f"timm model {self.name!r} returned {tuple(out.shape)}, expected pooled (N, D)"
            )
        return out

    def forward(self, x: Tensor) -> Tensor:
        """Embed every frame of a clip: ``(B, n, C, H, W)`` -> ``(B, n, D)`` (time folded into batch)."""
        if x.ndim != 5 or x.shape[2] != self.in_chans:
            raise ValueError(f"expected a clip (B, n, {self.in_chans}, H, W), got {tuple(x.shape)}")
        b, n = x.shape[:2]
        return self.forward_frames(x.flatten(0, 1), clip_frames=n).unflatten(0, (b, n))


# --------------------------------------------------------------------------------------------------
# the VTN

#: Values of ``VTN(frame_norm=...)``.
FRAME_NORMS = (None, "batch")


class FrameNorm(nn.Module):
    """BatchNorm of frame embeddings ``(B, n, D)``: each of the D dimensions over the B x n frames."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.norm = nn.BatchNorm1d(dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.norm(x.flatten(0, -2)).reshape(x.shape)


@torch.no_grad()
def recalibrate_frame_norm(model: VTN, clips: Iterable[Tensor]) -> int:
    """Recompute the running statistics of ``model``'s :class:`FrameNorm` as the plain mean and variance of the
    frame embeddings of ``clips`` (each ``(B, n, C, H, W)``) under the current weights ("precise BatchNorm").

    Training moves the part of the embeddings that every frame shares (BatchNorm removes it, so nothing holds
    it still) faster than the running averages follow: a ViT's drifted by several standard deviations within an
    epoch, and evaluation with them was at chance while the same model with the batch's statistics was not.
    The rest of the model runs in evaluation mode; its modes are restored. Returns the frames seen (0: the
    model has no frame norm, nothing changed)."""
    frame_norm = getattr(model, "frame_norm", None)
    if not isinstance(frame_norm, FrameNorm):
        return 0
    norm = frame_norm.norm
    modes = {m: m.training for m in model.modules()}
    momentum, before = norm.momentum, {k: v.clone() for k, v in norm.state_dict().items()}
    model.eval()
    frames = 0
    try:
        norm.reset_running_stats()
        norm.momentum = None  # cumulative average over the calls
        norm.train()
        for clip in clips:  # only F and the norm: E and the heads do not touch the statistics
            frame_norm(model.forward_features(clip))
            frames += clip.shape[0] * clip.shape[1]
    finally:
        norm.momentum = momentum
        if not frames:  # no clips (or an error before the first): keep the statistics it had
            norm.load_state_dict(before)
        for m, mode in modes.items():
            m.training = mode
    return frames


class VTNOutput(NamedTuple):
    """What :meth:`VTN.forward` returns."""

    logits: Tensor  # (B, num_classes)
    frame_embeddings: Tensor  # (B, n, D): F(x_t), the input of the projection head P


class VTN(nn.Module):
    """Video Transformer Network: spatial encoder F, temporal encoder E, heads G and P.

    Args:
        backbone: timm model name of F.
        num_classes: output classes of G.
        in_chans: channels of an event frame.
        img_size: frame size (for models that take ``img_size``).
        num_frames: longest clip; the positional table of E has ``num_frames + 1`` rows.
        temporal_depth, temporal_heads: E's blocks and heads (paper: 3 and 8).
        attention_window: Longformer window of E (full window; frames see ``window // 2`` neighbours
            per side), None for full attention.
        temporal_dim: width of E; None uses F's ``embed_dim`` (as VTN). Otherwise a linear layer maps
            the frame embeddings to ``temporal_dim`` inside :meth:`forward_temporal`.
        dropout: dropout inside E.
        head_hidden, head_dropout: hidden width and dropout of G.
        proj_dim: output width of P (128 in the paper); None builds no projection head.
        proj_hidden: hidden width of P; None uses F's ``embed_dim``.
        pretrained, pretrained_path, freeze_backbone, grad_checkpointing: see :class:`SpatialEncoder`
            (``pretrained: true``: timm's ImageNet weights, fetched on first use).
        pretrained_strict: ``pretrained_strict`` of :class:`SpatialEncoder` (default: refuse a file that does
            not fit the backbone).
        backbone_kwargs: extra ``timm.create_model`` arguments.
        coord_channels: the spatial encoder also sees each pixel's x and y (see :class:`SpatialEncoder`).
        frame_norm: ``"batch"``: standardise the frame embeddings before E, each dimension over the batch's
            frames (BatchNorm, its running statistics in evaluation, so a frame's result does not depend on
            the others then). A randomly initialised encoder gives nearly the same embedding to every frame
            (a ViT: over 99 % of their second moment is shared; a CNN: small embeddings beside E's position
            table), which E cannot read; standardised, only what varies between frames is left. Training
            recomputes the statistics at each epoch's end (:func:`recalibrate_frame_norm`). ``None``
            (default): the embeddings as they are (the paper's VTN).
        temporal_pos_std: initial scale of E's position table (``pos_std`` of
            :class:`LongformerTemporalEncoder`); 1.0 with ``frame_norm: batch`` puts frame order on the scale of
            the standardised embeddings.
    """

    #: The submodule that gives the logits (left fresh when a fit starts from a model of other classes).
    classifier_name = "head.fc2"

    def __init__(
        self,
        backbone: str = "vit_base_patch16_224",
        num_classes: int = 11,
        in_chans: int = 2,
        img_size: int = 224,
        num_frames: int = 16,
        temporal_depth: int = 3,
        temporal_heads: int = 8,
        attention_window: int | None = 18,
        temporal_dim: int | None = None,
        dropout: float = 0.1,
        head_hidden: int = 768,
        head_dropout: float = 0.5,
        proj_dim: int | None = 128,
        proj_hidden: int | None = None,
        pretrained_path: str | None = None,
        freeze_backbone: bool = False,
        grad_checkpointing: bool = False,
        backbone_kwargs: dict[str, Any] | None = None,
        pretrained_strict: bool = True,
        pretrained: bool | str = False,
        coord_channels: bool = False,
        frame_norm: str | None = None,
        temporal_pos_std: float = 0.02,
    ) -> None:
        super().__init__()
        if frame_norm not in FRAME_NORMS:
            raise ValueError(f"frame_norm={frame_norm!r}: expected one of {FRAME_NORMS}")
        #: The constructor arguments, stored in checkpoints so a trained model can be rebuilt.
        self.config: dict[str, Any] = {
            k: v for k, v in locals().items() if k not in ("self", "__class__")
        }
        self.num_classes = num_classes
        self.num_frames = num_frames
        self.spatial = SpatialEncoder(
            backbone,
            in_chans=in_chans,
            img_size=img_size,
            pretrained_path=pretrained_path,
            freeze=freeze_backbone,
            grad_checkpointing=grad_checkpointing,
            model_kwargs=backbone_kwargs,
            pretrained_strict=pretrained_strict,
            pretrained=pretrained,
            coord_channels=coord_channels,
        )
        self.embed_dim = self.spatial.embed_dim
        self.frame_norm: nn.Module = FrameNorm(self.embed_dim) if frame_norm == "batch" else nn.Identity()
        self.temporal_dim = self.embed_dim if temporal_dim is None else temporal_dim
        self.temporal_proj: nn.Module = (
            nn.Identity()
            if self.temporal_dim == self.embed_dim
            else nn.Linear(self.embed_dim, self.temporal_dim)
        )
        if self.temporal_dim % temporal_heads:
            raise ValueError(
                f"the temporal width {self.temporal_dim} (backbone {backbone!r} embed_dim {self.embed_dim}) is "
                f"not divisible by temporal_heads={temporal_heads}; change temporal_heads or set temporal_dim"
            )
        self.temporal = LongformerTemporalEncoder(
            self.temporal_dim,
            depth=temporal_depth,
            num_heads=temporal_heads,
            window=attention_window,
            max_frames=num_frames,
            dropout=dropout,
            pos_std=temporal_pos_std,
        )
        self.head = ClassificationHead(
            self.temporal_dim, num_classes, hidden_dim=head_hidden, dropout=head_dropout
        )
        self.projector: ProjectionHead | None = (
            None if proj_dim is None else ProjectionHead(self.embed_dim, proj_dim, hidden_dim=proj_hidden)
        )

    @property
    def load_report(self) -> LoadReport | None:
        """What was loaded into the spatial encoder (``pretrained`` / ``pretrained_path``), None: random."""
        return self.spatial.load_report

    def forward_features(self, x: Tensor) -> Tensor:
        """F on every frame: ``(B, n, C, H, W)`` -> frame embeddings ``(B, n, D)``."""
        return self.spatial(x)

    def forward_temporal(self, frame_embeddings: Tensor, positions: Tensor | None = None) -> Tensor:
        """E on (possibly cached) frame embeddings ``(B, n, D)`` -> [CLS] output ``(B, temporal_dim)``."""
        return self.temporal(self.temporal_proj(self.frame_norm(frame_embeddings)), positions=positions)

    def forward_head(self, cls: Tensor) -> Tensor:
        """G: [CLS] output ``(B, temporal_dim)`` -> logits ``(B, num_classes)``."""
        return self.head(cls)

    def project(self, frame_embeddings: Tensor) -> Tensor:
        """P on frame embeddings: ``(B, n, D)`` -> ``(B, n, proj_dim)``, the z of the contrastive loss."""
        if self.projector is None:
            raise RuntimeError("this VTN was built with proj_dim=None and has no projection head")
        return self.projector(frame_embeddings)

    def forward(self, x: Tensor) -> VTNOutput:
        """Clip ``(B, n, C, H, W)`` -> ``VTNOutput(logits (B, num_classes), frame_embeddings (B, n, D))``."""
        frame_embeddings = self.forward_features(x)
        logits = self.forward_head(self.forward_temporal(frame_embeddings))
        return VTNOutput(logits, frame_embeddings)

    @torch.jit.ignore
    def no_weight_decay(self) -> set[str]:
        """Parameter names that usually get no weight decay (timm convention)."""
        names = {"temporal.cls_token", "temporal.pos_embed"}
        backbone_nwd = getattr(self.spatial.model, "no_weight_decay", None)
        if callable(backbone_nwd):
            names |= {f"spatial.model.{n}" for n in backbone_nwd()}
        return names
