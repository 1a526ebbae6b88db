"""One model as ``clip (B, n, C, H, W) -> logits (B, classes)``: what export and the ONNX backends trace."""

from __future__ import annotations

from torch import Tensor, nn

__all__ = ["ClipLogits"]


class ClipLogits(nn.Module):
    """The logits of ``model`` for a clip, as a plain tensor.

    A VTN (it has ``spatial``) runs its three parts with the frames folded into the batch by
    ``reshape(-1, ...)``, so that tracing keeps the batch size symbolic; any other model (a
    :class:`~eventtransact.models.VideoClassifier`, a torchvision video network) is called on the clip and
    its output's ``logits`` taken when it has them.
    """

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, clip: Tensor) -> Tensor:
        m = self.model
        if not hasattr(m, "spatial"):
            out = m(clip)
            return getattr(out, "logits", out)
        n, c, h, w = clip.shape[1:]
        emb = m.spatial.forward_frames(clip.reshape(-1, c, h, w)).reshape(-1, n, m.embed_dim)  # (B, n, D)
        return m.forward_head(m.forward_temporal(emb))
