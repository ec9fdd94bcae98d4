"""Policy contrastive decoding (PCD), the paper's selecting baseline, as pure tensor functions.

Every element ``(t, d)`` of the chunk is decoded on its own. Over the ``N`` real candidates ``x_1..x_N`` of
that element (set G) and the ``N`` negative ones ``y_1..y_N`` (set B, same noises), Gaussian kernel density
estimates with Scott's bandwidth ``h = factor * 1.06 * std * N^(-1/5)`` give

    p(x_i)   = 1 / (N h_G sqrt(2 pi)) * sum_j exp(-((x_i - x_j) / h_G)^2 / 2)
    p_c(x_i) = 1 / (N h_B sqrt(2 pi)) * sum_j exp(-((x_i - y_j) / h_B)^2 / 2)

and the element takes the real value ``x_i`` maximising ``p * (p / p_c)^alpha`` among those with
``p >= keep_threshold * max p``. ``base_dims`` (the grippers) take the plain mode ``argmax p``. Densities are
computed in log space, so a value far from every negative gets a large finite score instead of ``inf``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

# Keeps the densities finite when all candidates agree on an element (zero spread).
_MIN_BANDWIDTH = 1e-6


@dataclass
class PCDResult:
    """A contrast-decoded chunk.

    Attributes:
        chunk: ``(B, L, D)`` the composed chunk.
        picks: ``(B, L, D)`` index of the real candidate each element was taken from.
    """

    chunk: Tensor
    picks: Tensor


def scott_bandwidth(samples: Tensor, factor: float = 1.0) -> Tensor:
    """Bandwidth ``(...)`` of samples ``(..., N)``: ``factor * 1.06 * std * N^(-1/5)`` (unbiased std)."""
    n = samples.shape[-1]
    return (factor * 1.06 * samples.std(dim=-1) * n ** (-1 / 5)).clamp_min(_MIN_BANDWIDTH)


def log_kde(points: Tensor, samples: Tensor, bandwidth: Tensor) -> Tensor:
    """Log Gaussian kernel density ``(..., M)`` of ``samples`` ``(..., N)`` at ``points`` ``(..., M)``."""
    z = (points[..., :, None] - samples[..., None, :]) / bandwidth[..., None, None]
    n = samples.shape[-1]
    return torch.logsumexp(-0.5 * z.square(), dim=-1) - torch.log(
        bandwidth[..., None] * n * math.sqrt(2 * math.pi)
    )


def contrast_scores(
    positives: Tensor,
    negatives: Tensor,
    alpha: float,
    bandwidth_factor: float = 1.0,
    keep_threshold: float = 0.5,
) -> tuple[Tensor, Tensor]:
    """Per-element log densities of the real values: ``(log p, log p + alpha log(p / p_c))`` masked to
    ``-inf`` where ``p < keep_threshold * max p``; inputs and outputs ``(..., N)``."""
    log_p = log_kde(positives, positives, scott_bandwidth(positives, bandwidth_factor))
    log_pc = log_kde(positives, negatives, scott_bandwidth(negatives, bandwidth_factor))
    contrast = log_p + alpha * (log_p - log_pc)
    floor = math.log(keep_threshold) if keep_threshold > 0 else -math.inf
    unlikely = log_p < floor + log_p.max(dim=-1, keepdim=True).values
    return log_p, contrast.masked_fill(unlikely, -math.inf)


def contrast_decode(
    positives: Tensor,
    negatives: Tensor,
    *,
    alpha: float,
    bandwidth_factor: float = 1.0,
    keep_threshold: float = 0.5,
    base_dims: Sequence[int] = (),
) -> PCDResult:
    """PCD's chunk from real and negative candidates ``(B, N, L, D)`` drawn with the same noises."""
    if positives.ndim != 4 or positives.shape != negatives.shape:
        raise ValueError(
            f"positives and negatives must both be (B, N, L, D), got {tuple(positives.shape)} and "
            f"{tuple(negatives.shape)}"
        )
    if positives.shape[1] < 2:
        raise ValueError(f"PCD estimates densities over candidates: needs N >= 2, got {positives.shape[1]}")
    pos = positives.float().permute(0, 2, 3, 1)  # (B, L, D, N): one density estimate per element
    neg = negatives.float().permute(0, 2, 3, 1)
    log_p, contrast = contrast_scores(pos, neg, alpha, bandwidth_factor, keep_threshold)
    picks = contrast.argmax(-1)
    dim = positives.shape[-1]
    if any(not -dim <= d < dim for d in base_dims):
        raise ValueError(
            f"sdn.pcd.base_dims={list(base_dims)} names dimensions outside the {dim} action dims"
        )
    base = sorted({d % dim for d in base_dims})
    picks[..., base] = log_p[..., base, :].argmax(-1)
    chunk = torch.gather(positives.permute(0, 2, 3, 1), -1, picks[..., None])[
        ..., 0
    ]  # exact candidate values
    return PCDResult(chunk=chunk, picks=picks)
