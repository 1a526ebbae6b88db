"""One model as ``clip (B, n, C, H, W) -> logits (B, classes)``: what export and the ONNX backends trace."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from torch import Tensor, nn

__all__ = ["ClipLogits", "written_out_attention"]


@contextlib.contextmanager
def written_out_attention(model: nn.Module) -> Iterator[nn.Module]:
    """timm's attention blocks of ``model`` written out (``q * scale @ k^T``, softmax, ``@ v``) instead of fused
    SDPA while inside; restored after, also on an error. The same function to float32 rounding. Exported this
    way (ONNX, TorchScript), a block scales ``q`` alone (SDPA's export scales ``q`` and ``k`` by the square root
    each) and leaves the transpose of ``k`` to the matrix product, which ONNX Runtime and OpenVINO run with
    fewer kernels. Every exporter of this package traces under it."""
    fused = [m for m in model.modules() if getattr(m, "fused_attn", None) is True]
    for m in fused:
        m.fused_attn = False
    try:
        yield model
    finally:
        for m in fused:
            m.fused_attn = True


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
        emb = m.spatial.forward_frames(clip.reshape(-1, c, h, w), clip_frames=n).reshape(-1, n, m.embed_dim)  # (B, n, D)
        return m.forward_head(m.forward_temporal(emb))
