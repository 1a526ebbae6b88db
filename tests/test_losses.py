"""The event-contrastive loss against a naive loop implementation of Eq. 2 (and its NT-Xent variant)."""

from __future__ import annotations

import itertools
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from eventtransact.training.losses import LOSS_VARIANTS, EventContrastiveLoss, event_contrastive_loss


def _cos(u: list[float], v: list[float]) -> float:
    dot = sum(a * b for a, b in zip(u, v, strict=True))
    return dot / (math.sqrt(sum(a * a for a in u)) * math.sqrt(sum(b * b for b in v)))


def naive_loss(
    z: torch.Tensor,
    z_aug: torch.Tensor,
    tau: float,
    positive_in_denominator: bool = False,
    symmetric: bool = False,
    reduction_over_frames: str = "sum",
    negatives: str = "clip",
) -> float:
    """Eq. 2 straight from the formula, one clip and one anchor frame at a time (``negatives="batch"``:
    the whole batch's frames form the denominator, as if the batch were one long clip)."""

    def h(u: list[float], v: list[float]) -> float:
        return math.exp(_cos(u, v) / tau)

    def one_direction(anchor: list[list[float]], other: list[list[float]]) -> list[float]:
        n = len(anchor)
        losses = []
        for t1 in range(n):
            numerator = h(anchor[t1], other[t1])
            denominator = 0.0
            for t2 in range(n):
                if t2 != t1:
                    denominator += h(anchor[t1], anchor[t2]) + h(anchor[t1], other[t2])
            if positive_in_denominator:
                denominator += numerator
            losses.append(-math.log(numerator / denominator))
        return losses

    def frame_losses(clip: list, clip_aug: list) -> list[float]:
        frames = one_direction(clip, clip_aug)
        if symmetric:
            other_way = one_direction(clip_aug, clip)
            frames = [(a + b) / 2 for a, b in zip(frames, other_way, strict=True)]
        return frames

    n = z.shape[1]
    if negatives == "other_clips":  # anchor frame (c, t): positive its twin, negatives every frame of the other clips
        zs, zas = z.tolist(), z_aug.tolist()

        def direction(anchors: list, others: list) -> list[list[float]]:
            out = []
            for c, clip in enumerate(anchors):
                rest = [f for d in range(len(anchors)) if d != c for f in anchors[d] + others[d]]
                losses = []
                for t, a in enumerate(clip):
                    numerator = h(a, others[c][t])
                    denominator = sum(h(a, f) for f in rest) + (numerator if positive_in_denominator else 0.0)
                    losses.append(-math.log(numerator / denominator))
                out.append(losses)
            return out

        clips = direction(zs, zas)
        if symmetric:
            clips = [[(x + y) / 2 for x, y in zip(a, b, strict=True)] for a, b in zip(clips, direction(zas, zs), strict=True)]
    elif negatives == "batch":
        flat = frame_losses([f for c in z.tolist() for f in c], [f for c in z_aug.tolist() for f in c])
        clips = [flat[i : i + n] for i in range(0, len(flat), n)]
    else:
        clips = [frame_losses(c, ca) for c, ca in zip(z.tolist(), z_aug.tolist(), strict=True)]
    per_clip = []
    for frames in clips:
        total = sum(frames)
        per_clip.append(total if reduction_over_frames == "sum" else total / len(frames))
    return sum(per_clip) / len(per_clip)


SHAPES = [(1, 2, 3), (2, 5, 4), (3, 4, 16)]
OPTIONS = [
    dict(positive_in_denominator=p, symmetric=s, reduction_over_frames=r, negatives=g)
    for p, s, r, g in itertools.product([False, True], [False, True], ["sum", "mean"], ["clip", "batch", "other_clips"])
]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("variant", sorted(LOSS_VARIANTS))
def test_matches_naive_eq2_presets(shape: tuple[int, int, int], variant: str) -> None:
    gen = torch.Generator().manual_seed(0)
    z = torch.randn(shape, generator=gen, dtype=torch.float64)
    z_aug = z + 0.5 * torch.randn(shape, generator=gen, dtype=torch.float64)
    for tau in (0.1, 0.5):
        got = event_contrastive_loss(z, z_aug, tau, **LOSS_VARIANTS[variant])
        want = naive_loss(z, z_aug, tau, **LOSS_VARIANTS[variant])
        assert got.ndim == 0 and got.dtype == torch.float32
        assert math.isclose(got.item(), want, rel_tol=1e-5, abs_tol=1e-5), (variant, shape, tau, got, want)


@pytest.mark.parametrize("options", OPTIONS, ids=lambda o: "-".join(str(v) for v in o.values()))
def test_matches_naive_every_option(options: dict) -> None:
    gen = torch.Generator().manual_seed(1)
    z, z_aug = torch.randn(2, 2, 2, 6, generator=gen, dtype=torch.float64).unbind(0)
    got = event_contrastive_loss(z, z_aug, 0.2, **options).item()
    assert math.isclose(got, naive_loss(z, z_aug, 0.2, **options), rel_tol=1e-5, abs_tol=1e-5)


def test_other_clips_never_pushes_frames_of_one_clip_apart() -> None:
    """With other clips' frames as the only negatives, making the frames of one clip alike costs nothing: the loss
    of a batch whose clips have identical frames (each its own direction) is lower than Eq. 2's pull allows."""
    directions = torch.eye(4)[:2]  # two clips, orthogonal
    z = directions[:, None, :].expand(2, 3, 4).clone()  # every frame of a clip the same
    loss = event_contrastive_loss(z, z.clone(), 0.1, **LOSS_VARIANTS["released_other_clips"])
    # per anchor: positive exp(10), negatives 6 frames at cos 0 (exp(0) = 1): -log(e^10 / (e^10 + 6))
    assert math.isclose(loss.item(), -math.log(math.exp(10) / (math.exp(10) + 6)), abs_tol=1e-6)  # float32
    clip_neg = event_contrastive_loss(z, z.clone(), 0.1, **LOSS_VARIANTS["released"])  # same-clip frames as negatives
    assert clip_neg.item() > 1.0  # there the identical frames are negatives at cos 1: a large loss
    one = torch.randn(1, 3, 4)
    assert event_contrastive_loss(one, one, 0.1, **LOSS_VARIANTS["released_other_clips"]).item() == 0.0
    with pytest.raises(ValueError, match="at least 2 clips"):
        event_contrastive_loss(one, one, 0.1, negatives="other_clips")
    with pytest.raises(ValueError, match="negatives must be one of"):
        event_contrastive_loss(one, one, 0.1, negatives="everything")


def test_paper_default_is_eq2() -> None:
    z, z_aug = torch.randn(2, 3, 4, 8).unbind(0)
    assert LOSS_VARIANTS["paper"] == dict(
        positive_in_denominator=False, symmetric=False, reduction_over_frames="sum", negatives="clip"
    )
    torch.testing.assert_close(
        event_contrastive_loss(z, z_aug), event_contrastive_loss(z, z_aug, 0.1, **LOSS_VARIANTS["paper"])
    )
    assert math.isclose(event_contrastive_loss(z, z_aug).item(), naive_loss(z, z_aug, 0.1), rel_tol=1e-5)


@settings(max_examples=25, deadline=None)
@given(
    b=st.integers(1, 3),
    n=st.integers(2, 6),
    d=st.integers(1, 8),
    tau=st.floats(0.05, 2.0),
    options=st.sampled_from(OPTIONS),
    seed=st.integers(0, 2**16),
)
def test_matches_naive_property(b: int, n: int, d: int, tau: float, options: dict, seed: int) -> None:
    if options["negatives"] == "other_clips" and not options["positive_in_denominator"]:
        b = max(b, 2)  # one clip has no other clips: no negatives and no positive in the denominator (refused)
    gen = torch.Generator().manual_seed(seed)
    z = torch.randn(b, n, d, generator=gen, dtype=torch.float64) + 0.1  # away from the zero vector
    z_aug = torch.randn(b, n, d, generator=gen, dtype=torch.float64) + 0.1
    got = event_contrastive_loss(z, z_aug, tau, **options).item()
    assert math.isclose(got, naive_loss(z, z_aug, tau, **options), rel_tol=1e-4, abs_tol=1e-4)


def test_scale_invariant() -> None:
    z, z_aug = torch.randn(2, 2, 5, 8).unbind(0)
    torch.testing.assert_close(
        event_contrastive_loss(z, z_aug), event_contrastive_loss(7.0 * z, 0.01 * z_aug)
    )


@pytest.mark.parametrize("variant", sorted(LOSS_VARIANTS))
def test_stable_with_small_tau_and_large_norms(variant: str) -> None:
    z = (1e6 * torch.randn(4, 16, 128)).requires_grad_()
    z_aug = (1e6 * torch.randn(4, 16, 128)).requires_grad_()
    for tau in (0.01, 1e-3):
        for a, b in ((z, z_aug), (z, z), (z, torch.zeros_like(z))):  # random, perfect positives, zero vectors
            loss = event_contrastive_loss(a, b, tau, **LOSS_VARIANTS[variant])
            assert torch.isfinite(loss)
            (grad,) = torch.autograd.grad(loss, z)
            assert torch.isfinite(grad).all()


def test_gradient_finite_and_nonzero_for_both_views() -> None:
    z = torch.randn(3, 4, 16, requires_grad=True)
    z_aug = torch.randn(3, 4, 16, requires_grad=True)
    event_contrastive_loss(z, z_aug, 0.1, **LOSS_VARIANTS["released"]).backward()
    for g in (z.grad, z_aug.grad):
        assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0


def test_low_precision_inputs_are_computed_in_float32() -> None:
    z, z_aug = torch.randn(2, 2, 4, 32).unbind(0)
    full = event_contrastive_loss(z, z_aug)
    half = event_contrastive_loss(z.bfloat16(), z_aug.bfloat16())
    assert half.dtype == torch.float32
    torch.testing.assert_close(half, full, rtol=0.05, atol=0.05)


def test_positive_pairs_lower_the_loss() -> None:
    z = torch.randn(2, 8, 32)
    aligned = event_contrastive_loss(z, z + 0.01 * torch.randn_like(z))
    shuffled = event_contrastive_loss(z, z[:, torch.randperm(8)] + 0.01 * torch.randn_like(z))
    assert aligned < shuffled


def test_validation() -> None:
    z = torch.randn(2, 4, 8)
    with pytest.raises(ValueError, match=r"\(2, 4, 8\).*\(2, 3, 8\)"):
        event_contrastive_loss(z, torch.randn(2, 3, 8))
    with pytest.raises(ValueError, match=r"\(4, 8\)"):
        event_contrastive_loss(z[0], z[0])
    with pytest.raises(ValueError, match="n >= 2"):
        event_contrastive_loss(z[:, :1], z[:, :1])
    for tau in (0.0, -0.1, float("nan")):
        with pytest.raises(ValueError, match="tau"):
            event_contrastive_loss(z, z, tau)
    with pytest.raises(ValueError, match="reduction_over_frames"):
        event_contrastive_loss(z, z, reduction_over_frames="max")  # type: ignore[arg-type]


def test_module_presets_and_overrides() -> None:
    z, z_aug = torch.randn(2, 2, 4, 8).unbind(0)
    released = EventContrastiveLoss(tau=0.2, variant="released")
    torch.testing.assert_close(
        released(z, z_aug), event_contrastive_loss(z, z_aug, 0.2, **LOSS_VARIANTS["released"])
    )
    summed = EventContrastiveLoss(variant="released", reduction_over_frames="sum")
    torch.testing.assert_close(summed(z, z_aug), 4 * EventContrastiveLoss(variant="released")(z, z_aug))
    assert "released" in repr(released)
    with pytest.raises(ValueError, match="variant"):
        EventContrastiveLoss(variant="simclr")
