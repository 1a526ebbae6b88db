"""Event-contrastive loss L_EC (Eq. 2 of the paper) and the released code's NT-Xent variant.

For one clip with frame projections ``z_t`` and the projections ``z~_t`` of its augmented twin,
``h(u, v) = exp(cos(u, v) / tau)`` and Eq. 2 reads

    L_EC = - sum_{t1} log( h(z_t1, z~_t1) / sum_{t2 != t1} [h(z_t1, z_t2) + h(z_t1, z~_t2)] ).

Only ``z`` frames are anchors and the positive pair is not in the denominator. The authors' released
code used SimCLR's NT-Xent instead: positive inside the denominator, both views as anchors, mean over
frames. Both are options of :func:`event_contrastive_loss`; :data:`LOSS_VARIANTS` names the two presets.
"""

from __future__ import annotations

from typing import Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["LOSS_VARIANTS", "EventContrastiveLoss", "distillation_loss", "event_contrastive_loss"]

Reduction = Literal["sum", "mean"]

Negatives = Literal["clip", "batch", "other_clips"]
NEGATIVES: tuple[str, ...] = ("clip", "batch", "other_clips")

LOSS_VARIANTS: dict[str, dict[str, bool | str]] = {
    # Eq. 2 as printed in the paper (the default)
    "paper": dict(positive_in_denominator=False, symmetric=False, reduction_over_frames="sum", negatives="clip"),
    # the authors' released code: SimCLR NT-Xent over the 2n frames of a clip pair
    "released": dict(positive_in_denominator=True, symmetric=True, reduction_over_frames="mean", negatives="clip"),
    # Eq. 2 averaged over frames instead of summed: the same direction, 1/n of the pull
    "paper_mean": dict(positive_in_denominator=False, symmetric=False, reduction_over_frames="mean", negatives="clip"),
    # NT-Xent with the frames of every clip in the batch as negatives (SimCLR's batch negatives)
    "released_batch": dict(positive_in_denominator=True, symmetric=True, reduction_over_frames="mean",
                           negatives="batch"),
    # NT-Xent whose negatives are the frames of the *other* clips of the batch only: a frame is pulled to its twin
    # and pushed from other clips, never from the other frames of its own clip (which a classifier wants alike)
    "released_other_clips": dict(positive_in_denominator=True, symmetric=True, reduction_over_frames="mean",
                                 negatives="other_clips"),
}


def _anchor_loss(anchor: Tensor, other: Tensor, tau: float, positive_in_denominator: bool,
                 negatives: Negatives = "clip") -> Tensor:
    """Per-frame ``-log(h(a_t, o_t) / denominator)`` for anchors ``a`` (B, n, D) unit vectors -> (B, n).

    ``negatives="batch"``: the denominator runs over the frames of every clip of the batch (both views),
    not only the anchor's own clip; ``"other_clips"``: over the frames of the batch's other clips only (both
    views), with the positive where ``positive_in_denominator``."""
    if negatives == "other_clips":
        B, n = anchor.shape[:2]
        a, o = anchor.reshape(B * n, -1), other.reshape(B * n, -1)
        clip = torch.arange(B, device=anchor.device).repeat_interleave(n)
        own = clip[:, None] == clip[None, :]  # (Bn, Bn): the anchor's own clip, itself included
        eye = torch.eye(B * n, dtype=torch.bool, device=anchor.device)
        cross = a @ o.T / tau
        terms = torch.cat([(a @ a.T / tau).masked_fill(own, float("-inf")),
                           cross.masked_fill(own & ~eye if positive_in_denominator else own, float("-inf"))], dim=-1)
        return (torch.logsumexp(terms, dim=-1) - cross.diagonal()).view(B, n)
    if negatives == "batch":
        B, n = anchor.shape[:2]
        flat = _anchor_loss(anchor.reshape(1, B * n, -1), other.reshape(1, B * n, -1), tau, positive_in_denominator)
        return flat.view(B, n)
    n = anchor.shape[1]
    same = anchor @ anchor.transpose(1, 2) / tau  # (B, n, n): cos(a_t1, a_t2) / tau
    cross = anchor @ other.transpose(1, 2) / tau  # (B, n, n): cos(a_t1, o_t2) / tau
    eye = torch.eye(n, dtype=torch.bool, device=anchor.device)
    neg_inf = float("-inf")
    denominator_terms = torch.cat(
        [
            same.masked_fill(eye, neg_inf),  # t2 != t1
            cross if positive_in_denominator else cross.masked_fill(eye, neg_inf),
        ],
        dim=-1,
    )  # (B, n, 2n)
    positive = cross.diagonal(dim1=1, dim2=2)  # (B, n)
    return torch.logsumexp(denominator_terms, dim=-1) - positive


def event_contrastive_loss(
    z: Tensor,
    z_aug: Tensor,
    tau: float = 0.1,
    *,
    positive_in_denominator: bool = False,
    symmetric: bool = False,
    reduction_over_frames: Reduction = "sum",
    negatives: Negatives = "clip",
) -> Tensor:
    """Event-contrastive loss of frame projections ``z`` and their augmented twins ``z_aug`` (B, n, D).

    Args:
        z, z_aug: projections ``P(F(x_t))`` of a clip and of its augmented twin, frame ``t`` of one
            matching frame ``t`` of the other.
        tau: temperature (> 0).
        positive_in_denominator: add ``h(z_t1, z~_t1)`` to the denominator (NT-Xent).
        symmetric: also anchor on ``z~`` (its denominator: ``z~_t2`` and ``z_t2``, ``t2 != t1``) and
            average the two directions.
        reduction_over_frames: ``"sum"`` over anchor frames (Eq. 2) or ``"mean"``.
        negatives: ``"clip"``: the other frames of the anchor's own clip and twin (Eq. 2); ``"batch"``:
            the frames of every clip in the batch and their twins; ``"other_clips"``: the frames of the
            batch's other clips and their twins (not the anchor's own clip; a batch of one clip then has no
            negatives: the loss is 0 with the positive in the denominator, undefined without).

    Returns:
        A scalar: the per-clip loss averaged over the batch. Computed in float32.
    """
    if z.ndim != 3 or z.shape != z_aug.shape:
        raise ValueError(
            f"z and z_aug must both have shape (B, n, D) and match, got {tuple(z.shape)} and {tuple(z_aug.shape)}"
        )
    if z.shape[1] < 2:
        raise ValueError(
            f"the event-contrastive loss needs n >= 2 frames per clip, got shape {tuple(z.shape)}"
        )
    if not tau > 0:
        raise ValueError(f"tau must be > 0, got {tau}")
    if reduction_over_frames not in ("sum", "mean"):
        raise ValueError(f"reduction_over_frames must be 'sum' or 'mean', got {reduction_over_frames!r}")
    if negatives not in NEGATIVES:
        raise ValueError(f"negatives must be one of {NEGATIVES}, got {negatives!r}")
    if negatives == "other_clips" and z.shape[0] < 2 and not positive_in_denominator:
        raise ValueError("negatives='other_clips' needs at least 2 clips in the batch (or the positive in the denominator)")
    with torch.autocast(device_type=z.device.type, enabled=False):
        a = F.normalize(z.float(), dim=-1)
        b = F.normalize(z_aug.float(), dim=-1)
        per_frame = _anchor_loss(a, b, tau, positive_in_denominator, negatives)  # (B, n)
        if symmetric:
            per_frame = 0.5 * (per_frame + _anchor_loss(b, a, tau, positive_in_denominator, negatives))
        per_clip = per_frame.sum(dim=1) if reduction_over_frames == "sum" else per_frame.mean(dim=1)
        return per_clip.mean()


class EventContrastiveLoss(nn.Module):
    """:func:`event_contrastive_loss` as a module; ``variant`` picks a preset of :data:`LOSS_VARIANTS`.

    Explicit keyword arguments override the preset.
    """

    def __init__(
        self,
        tau: float = 0.1,
        variant: str = "paper",
        positive_in_denominator: bool | None = None,
        symmetric: bool | None = None,
        reduction_over_frames: Reduction | None = None,
        negatives: Negatives | None = None,
    ) -> None:
        super().__init__()
        if variant not in LOSS_VARIANTS:
            raise ValueError(f"variant must be one of {sorted(LOSS_VARIANTS)}, got {variant!r}")
        if not tau > 0:
            raise ValueError(f"tau must be > 0, got {tau}")
        options = dict(LOSS_VARIANTS[variant])
        overrides = dict(
            positive_in_denominator=positive_in_denominator,
            symmetric=symmetric,
            reduction_over_frames=reduction_over_frames,
            negatives=negatives,
        )
        options.update({k: v for k, v in overrides.items() if v is not None})
        self.tau = tau
        self.variant = variant
        self.options = options

    def forward(self, z: Tensor, z_aug: Tensor) -> Tensor:
        return event_contrastive_loss(z, z_aug, self.tau, **self.options)

    def extra_repr(self) -> str:
        return f"tau={self.tau}, variant={self.variant!r}, " + ", ".join(
            f"{k}={v!r}" for k, v in self.options.items()
        )


def distillation_loss(student_logits: Tensor, teacher_logits: Tensor, temperature: float = 2.0) -> Tensor:
    """Knowledge distillation (Hinton et al., 2015): ``T^2 KL(softmax(t / T) || softmax(s / T))``, the mean over the
    batch; the ``T^2`` keeps its gradient on the scale of the cross-entropy's as ``T`` changes."""
    if temperature <= 0:
        raise ValueError(f"distillation temperature must be > 0, got {temperature}")
    if student_logits.shape != teacher_logits.shape:
        raise ValueError(f"student logits {tuple(student_logits.shape)} and teacher logits "
                         f"{tuple(teacher_logits.shape)} differ in shape")
    log_p_s = F.log_softmax(student_logits.float() / temperature, dim=-1)
    log_p_t = F.log_softmax(teacher_logits.float() / temperature, dim=-1)
    kl = F.kl_div(log_p_s, log_p_t, log_target=True, reduction="batchmean")
    return kl * temperature ** 2
