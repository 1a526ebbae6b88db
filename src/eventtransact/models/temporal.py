"""Longformer-style temporal encoder E of the VTN.

The sequence is ``[CLS, f_1, ..., f_n]`` (one token per frame embedding). Attention is Longformer's
pattern written as a dense boolean mask for ``torch.nn.functional.scaled_dot_product_attention``:

* **sliding window among frame tokens**: with ``window`` the *full* window size (Longformer's
  ``attention_window``, an even number), frame token ``i`` attends to frame token ``j`` iff
  ``|i - j| <= window // 2`` (``window // 2`` neighbours on each side, itself included);
* **global attention for [CLS]**: [CLS] attends to every token and every token attends to [CLS].

``window=None`` means full attention. The default ``window=18`` is the ``ATTENTION_WINDOW`` of the
released VTN configuration; with ``n = 16`` frames a frame then sees the frames at most 9 steps away.

Differences from the Hugging Face Longformer used by VTN, chosen deliberately: pre-norm blocks with a
final LayerNorm (Longformer is post-norm, RoBERTa-style), one set of Q/K/V projections shared by local
and global attention (Longformer has separate global projections), and a dense mask instead of banded
chunked matmuls (for ``n <= a few hundred`` frames the dense form is faster and exact).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["LongformerTemporalEncoder", "TemporalBlock", "longformer_attention_mask"]


def longformer_attention_mask(
    num_frames: int, window: int | None, device: torch.device | str | None = None
) -> Tensor:
    """Boolean attention mask ``(n + 1, n + 1)`` for the sequence ``[CLS, f_1..f_n]``.

    ``mask[q, k]`` is True where query ``q`` may attend to key ``k`` (the SDPA convention). Row/column 0
    is [CLS] (global); frame tokens ``i, j`` (sequence indices ``1 + i``, ``1 + j``) see each other iff
    ``|i - j| <= window // 2``. ``window=None`` gives an all-True mask (full attention).
    """
    if num_frames < 1:
        raise ValueError(f"num_frames must be >= 1, got {num_frames}")
    _check_window(window)
    length = num_frames + 1
    if window is None:
        return torch.ones(length, length, dtype=torch.bool, device=device)
    idx = torch.arange(num_frames, device=device)
    local = (idx[:, None] - idx[None, :]).abs() <= window // 2  # (n, n)
    mask = torch.ones(length, length, dtype=torch.bool, device=device)
    mask[1:, 1:] = local
    return mask


def _check_window(window: int | None) -> None:
    if window is None:
        return
    if isinstance(window, bool) or not isinstance(window, int) or window < 2 or window % 2:
        raise ValueError(
            f"attention_window must be a positive even integer (Longformer's full window size) "
            f"or None for full attention, got {window!r}"
        )


class _MaskedSelfAttention(nn.Module):
    def __init__(self, dim: int, num_heads: int, dropout: float) -> None:
        super().__init__()
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.attn_dropout = dropout
        self.proj_drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor | None) -> Tensor:
        b, length, dim = x.shape
        qkv = self.qkv(x).reshape(b, length, 3, self.num_heads, dim // self.num_heads)
        q, k, v = qkv.permute(2, 0, 3, 1, 4).unbind(0)  # each (B, heads, L, head_dim)
        out = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.attn_dropout if self.training else 0.0
        )
        out = out.transpose(1, 2).reshape(b, length, dim)
        return self.proj_drop(self.proj(out))


class TemporalBlock(nn.Module):
    """Pre-norm transformer block: ``x + Attn(LN(x))``, then ``x + MLP(LN(x))``."""

    def __init__(self, dim: int, num_heads: int, mlp_ratio: float = 4.0, dropout: float = 0.1) -> None:
        super().__init__()
        hidden = int(dim * mlp_ratio)
        self.norm1 = nn.LayerNorm(dim)
        self.attn = _MaskedSelfAttention(dim, num_heads, dropout)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(
            nn.Linear(dim, hidden),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(hidden, dim),
            nn.Dropout(dropout),
        )

    def forward(self, x: Tensor, mask: Tensor | None) -> Tensor:
        x = x + self.attn(self.norm1(x), mask)
        return x + self.mlp(self.norm2(x))


class LongformerTemporalEncoder(nn.Module):
    """Temporal encoder E: frame embeddings ``(B, n, D)`` -> [CLS] output ``(B, D)``.

    Args:
        embed_dim: token width D (must be divisible by ``num_heads``).
        depth: number of transformer blocks (paper: 3).
        num_heads: attention heads (paper: 8; the released VTN configuration: 12).
        window: Longformer ``attention_window`` (full window, even), or None for full attention.
        max_frames: longest clip; the positional table has ``max_frames + 1`` rows, row 0 for [CLS].
        mlp_ratio: MLP hidden width as a multiple of D.
        dropout: dropout on attention weights, residual branches and after the positional embedding.
        pos_std: standard deviation of the positional table's (and [CLS] token's) initial values. Frame order
            reaches the blocks only through this table, so it must not be drowned by the frame embeddings: with
            standardised embeddings (the VTN's ``frame_norm``, about 1 per dimension) 1.0 puts the two on one
            scale; the default 0.02 (ViT's) is 50 times smaller.
    """

    def __init__(
        self,
        embed_dim: int,
        depth: int = 3,
        num_heads: int = 8,
        window: int | None = 18,
        max_frames: int = 16,
        mlp_ratio: float = 4.0,
        dropout: float = 0.1,
        pos_std: float = 0.02,
    ) -> None:
        super().__init__()
        if not pos_std > 0:
            raise ValueError(f"pos_std must be > 0, got {pos_std}")
        if embed_dim % num_heads:
            raise ValueError(
                f"embed_dim {embed_dim} is not divisible by num_heads {num_heads}; choose another number "
                f"of heads or set the VTN's temporal_dim to project the frame embeddings first"
            )
        if depth < 1 or max_frames < 1:
            raise ValueError(f"depth and max_frames must be >= 1, got depth={depth}, max_frames={max_frames}")
        _check_window(window)
        self.embed_dim = embed_dim
        self.window = window
        self.max_frames = max_frames
        self.pos_std = pos_std
        self.cls_token = nn.Parameter(torch.zeros(1, 1, embed_dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, max_frames + 1, embed_dim))  # row 0: [CLS]
        self.pos_drop = nn.Dropout(dropout)
        self.blocks = nn.ModuleList(
            TemporalBlock(embed_dim, num_heads, mlp_ratio, dropout) for _ in range(depth)
        )
        self.norm = nn.LayerNorm(embed_dim)
        self._mask_cache: dict[tuple[int, torch.device], Tensor | None] = {}
        self.reset_parameters()

    def reset_parameters(self) -> None:
        nn.init.trunc_normal_(self.cls_token, std=self.pos_std)  # truncated at +-2 (absolute), as timm's
        nn.init.trunc_normal_(self.pos_embed, std=self.pos_std)
        for m in self.blocks.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                nn.init.zeros_(m.bias)

    def attention_mask(self, num_frames: int, device: torch.device) -> Tensor | None:
        """The cached boolean mask for ``num_frames`` frames on ``device`` (None: full attention)."""
        key = (num_frames, torch.device(device))
        if key not in self._mask_cache:
            covers_all = self.window is None or self.window // 2 >= num_frames - 1
            self._mask_cache[key] = (
                None if covers_all else longformer_attention_mask(num_frames, self.window, device)
            )
        return self._mask_cache[key]

    def forward(
        self, x: Tensor, positions: Tensor | None = None, return_tokens: bool = False
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Encode frame embeddings ``x`` (B, n, D).

        Args:
            x: frame embeddings, ``n <= max_frames``.
            positions: optional frame positions in ``[0, max_frames)``, shape (n,) or (B, n); default
                ``0..n-1``. They only select positional-table rows; the attention window always works on
                the order of the tokens in ``x``.
            return_tokens: also return all outputs (B, n + 1, D), [CLS] first.

        Returns:
            The [CLS] output (B, D), or ``(cls, tokens)`` when ``return_tokens``.
        """
        if x.ndim != 3 or x.shape[-1] != self.embed_dim:
            raise ValueError(f"expected frame embeddings (B, n, {self.embed_dim}), got {tuple(x.shape)}")
        b, n, _ = x.shape
        if n > self.max_frames:
            raise ValueError(
                f"clip has {n} frames but the temporal encoder was built for at most max_frames="
                f"{self.max_frames} (the VTN's num_frames); build it with num_frames >= {n}"
            )
        if positions is None:
            pos = self.pos_embed[:, : n + 1]  # (1, n + 1, D)
        else:
            positions = torch.as_tensor(positions, device=x.device, dtype=torch.long)
            if positions.shape[-1] != n or positions.ndim not in (1, 2):
                raise ValueError(
                    f"positions must have shape ({n},) or (B, {n}), got {tuple(positions.shape)}"
                )
            if positions.numel() and (positions.min() < 0 or positions.max() >= self.max_frames):
                raise ValueError(f"positions must lie in [0, {self.max_frames}), got {positions.tolist()}")
            frame_pos = self.pos_embed[0, 1:][positions]  # (n, D) or (B, n, D)
            frame_pos = frame_pos.expand(b, n, -1)
            pos = torch.cat([self.pos_embed[:, :1].expand(b, -1, -1), frame_pos], dim=1)
        tokens = torch.cat([self.cls_token.expand(b, -1, -1), x], dim=1) + pos  # (B, n + 1, D)
        tokens = self.pos_drop(tokens)
        mask = self.attention_mask(n, tokens.device)
        for block in self.blocks:
            tokens = block(tokens, mask)
        tokens = self.norm(tokens)
        cls = tokens[:, 0]
        return (cls, tokens) if return_tokens else cls
