"""Candidate selection for Selected Diffusion Noise, as pure tensor functions.

Every function takes action chunks of shape ``(B, N, L, D)``: ``B`` environments, ``N`` candidates drawn from
``N`` initial noises, ``L`` time steps, ``D`` action dimensions. ``positives`` are sampled from the real
observation (the paper's set G), ``negatives`` from the corrupted observation (set B), with the same noises.

Two scorings exist because the paper text and the released experiment code disagree:

- ``paper``: grounding ``R_i = mean_{kNN in B} ||G_i - B_j|| - mean_{kNN in G without i} ||G_i - G_j||`` and
  smoothness ``JerkRMS = sqrt(mean_t ||a[t+3] - 3a[t+2] + 3a[t+1] - a[t]||^2)``.
- ``official``: grounding ``log(sum_{kNN in B} ||.||^2) - log(sum_{kNN in G without i} ||.||^2)`` and smoothness
  ``mean_t ||a[t+2] - 2a[t+1] + a[t]||^2 + energy_weight * mean_t ||a[t]||^2`` after dividing every action
  dimension by its standard deviation over the scored candidates and time steps.

Higher grounding is better (far from the negative set, inside a dense positive mode); lower smoothness is better.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

Stages = Literal["full", "grounding", "smoothness"]
Score = Literal["paper", "official"]

# Keeps the logs finite when two candidates coincide (the official code uses the same stabilisers).
_LOG_EPS = 1e-8
_STD_EPS = 1e-6


@dataclass
class SelectionResult:
    """The outcome of one selection, per environment.

    Attributes:
        index: ``(B,)`` chosen candidate per environment.
        grounding: ``(B, N)`` grounding score of every positive candidate (NaN when stage 1 is off).
        smoothness: ``(B, N)`` smoothness score of the candidates stage 2 compared (NaN for the others and
            when stage 2 is off).
        shortlist: ``(B, M)`` candidates kept by stage 1, best first (all ``N`` when stage 1 is off).
        density: ``(B, N)`` :func:`density_scores` of every candidate, for the density pick; ``None`` otherwise.
    """

    index: Tensor
    grounding: Tensor
    smoothness: Tensor
    shortlist: Tensor
    density: Tensor | None = None


def _flatten(chunks: Tensor) -> Tensor:
    return chunks.flatten(start_dim=2).float()


def _check_chunks(name: str, chunks: Tensor) -> None:
    if chunks.ndim != 4:
        raise ValueError(f"{name} must have shape (B, N, L, D), got {tuple(chunks.shape)}")


def _nearest_other_positives(pos: Tensor, k: int) -> Tensor:
    """``(B, N, k)`` ascending distances of each flattened positive to its ``k`` nearest other positives."""
    to_pos = torch.cdist(pos, pos)
    # A candidate is not its own neighbour.
    to_pos = to_pos.masked_fill(torch.eye(pos.shape[1], dtype=torch.bool, device=pos.device), float("inf"))
    return to_pos.topk(k, dim=-1, largest=False).values


def knn_distances(positives: Tensor, negatives: Tensor, k: int) -> tuple[Tensor, Tensor]:
    """Distances of each positive to its ``k`` nearest negatives and ``k`` nearest other positives.

    Returns:
        ``(to_negatives, to_positives)``, each ``(B, N, k)`` L2 distances between flattened chunks, ascending.
    """
    _check_chunks("positives", positives)
    _check_chunks("negatives", negatives)
    n_pos, n_neg = positives.shape[1], negatives.shape[1]
    if not 0 < k < n_pos or k > n_neg:
        raise ValueError(f"knn_k={k} must be in [1, {min(n_pos - 1, n_neg)}] for {n_pos} positive and {n_neg} "
                         "negative candidates")
    pos, neg = _flatten(positives), _flatten(negatives)
    return torch.cdist(pos, neg).topk(k, dim=-1, largest=False).values, _nearest_other_positives(pos, k)


def density_scores(positives: Tensor, k: int) -> Tensor:
    """``(B, N)`` how densely each positive's neighbourhood is populated: minus its mean L2 distance to its
    ``k`` nearest other positives (flattened chunks), so higher is denser. The term of the paper's grounding
    score that reads the positives alone; the density pick executes its argmax, with no negative set."""
    _check_chunks("positives", positives)
    if not 0 < k < positives.shape[1]:
        raise ValueError(f"knn_k={k} must be in [1, {positives.shape[1] - 1}] for {positives.shape[1]} candidates")
    return -_nearest_other_positives(_flatten(positives), k).mean(-1)


def grounding_scores(positives: Tensor, negatives: Tensor, k: int, score: Score = "paper") -> Tensor:
    """Stage-1 score ``(B, N)`` of every positive candidate; higher means better grounded."""
    to_neg, to_pos = knn_distances(positives, negatives, k)
    if score == "paper":
        return to_neg.mean(-1) - to_pos.mean(-1)
    if score == "official":
        return torch.log(to_neg.square().sum(-1) + _LOG_EPS) - torch.log(to_pos.square().sum(-1) + _LOG_EPS)
    raise ValueError(f"unknown score {score!r}; expected 'paper' or 'official'")


def _keep_dims(chunks: Tensor, ignore_dims: Sequence[int]) -> Tensor:
    if not ignore_dims:
        return chunks
    dim = chunks.shape[-1]
    if any(not -dim <= d < dim for d in ignore_dims):
        raise ValueError(f"ignore_action_dims={list(ignore_dims)} names dimensions outside the {dim} action "
                         f"dims (indices in [{-dim}, {dim - 1}])")
    ignored = {d % dim for d in ignore_dims}
    keep = [d for d in range(dim) if d not in ignored]
    if not keep:
        raise ValueError(f"ignore_action_dims={list(ignore_dims)} leaves no action dimension to score")
    return chunks[..., keep]


def jerk_rms(chunks: Tensor, ignore_dims: Sequence[int] = ()) -> Tensor:
    """JerkRMS ``(...)`` of chunks ``(..., L, D)``: RMS over time of the third finite difference's norm.

    The difference is taken per control step (no division by the period), so the value is in action units.
    """
    if chunks.shape[-2] < 4:
        raise ValueError(f"JerkRMS needs at least 4 time steps, got {chunks.shape[-2]}")
    a = _keep_dims(chunks.float(), ignore_dims)
    jerk = a[..., 3:, :] - 3 * a[..., 2:-1, :] + 3 * a[..., 1:-2, :] - a[..., :-3, :]
    return jerk.square().sum(-1).mean(-1).sqrt()


def official_smoothness(chunks: Tensor, ignore_dims: Sequence[int] = (), energy_weight: float = 0.05) -> Tensor:
    """The released code's stage-2 score ``(B, N)`` for chunks ``(B, N, L, D)``, lower is smoother.

    Each dimension is divided by its standard deviation over the ``N`` candidates and ``L`` steps given, so the
    result depends on which candidates are scored together.
    """
    _check_chunks("chunks", chunks)
    if chunks.shape[2] < 3:
        raise ValueError(f"the official smoothness needs at least 3 time steps, got {chunks.shape[2]}")
    a = _keep_dims(chunks.float(), ignore_dims)
    a = a / (a.std(dim=(1, 2), keepdim=True) + _STD_EPS)
    accel = a[:, :, 2:] - 2 * a[:, :, 1:-1] + a[:, :, :-2]
    return accel.square().sum(-1).mean(-1) + energy_weight * a.square().sum(-1).mean(-1)


def smoothness_scores(
    chunks: Tensor, score: Score = "paper", ignore_dims: Sequence[int] = (), energy_weight: float = 0.05
) -> Tensor:
    """Stage-2 score ``(B, N)`` of chunks ``(B, N, L, D)`` under the chosen scoring; lower is smoother."""
    if score == "paper":
        return jerk_rms(chunks, ignore_dims)
    if score == "official":
        return official_smoothness(chunks, ignore_dims, energy_weight)
    raise ValueError(f"unknown score {score!r}; expected 'paper' or 'official'")


def select(
    positives: Tensor,
    negatives: Tensor | None,
    *,
    stages: Stages = "full",
    score: Score = "paper",
    knn_k: int = 6,
    top_m: int = 3,
    grounding_horizon: int | None = None,
    smoothness_horizon: int | None = None,
    ignore_dims: Sequence[int] = (),
    energy_weight: float = 0.05,
) -> SelectionResult:
    """Two-stage SDN pick per environment.

    Stage 1 scores the first ``grounding_horizon`` steps and keeps the ``top_m`` best grounded positives; stage 2
    picks the smoothest of those on the first ``smoothness_horizon`` steps. ``stages="grounding"`` returns the
    argmax of stage 1 over all ``N``; ``stages="smoothness"`` the argmin of stage 2 over all ``N`` (no negatives
    needed). Horizons default to the whole chunk.
    """
    _check_chunks("positives", positives)
    b, n, length, _ = positives.shape
    device = positives.device
    nan = torch.full((b, n), float("nan"), device=device)
    g_len = grounding_horizon or length
    s_len = smoothness_horizon or length
    for name, value in (("grounding_horizon", g_len), ("smoothness_horizon", s_len)):
        if not 0 < value <= length:
            raise ValueError(f"{name}={value} must be in [1, {length}] (the chunk length)")

    if stages == "smoothness":
        shortlist = torch.arange(n, device=device).expand(b, n)
        grounding = nan
    elif stages in ("full", "grounding"):
        if negatives is None:
            raise ValueError(f"stages={stages!r} needs negative candidates")
        if negatives.shape[0] != b:
            raise ValueError(f"negatives cover {negatives.shape[0]} environments, positives {b}")
        grounding = grounding_scores(positives[:, :, :g_len], negatives[:, :, :g_len], knn_k, score)
        keep = 1 if stages == "grounding" else top_m
        if not 0 < keep <= n:
            raise ValueError(f"top_m={top_m} must be in [1, {n}]")
        shortlist = grounding.topk(keep, dim=-1).indices
    else:
        raise ValueError(f"unknown stages {stages!r}; expected 'full', 'grounding' or 'smoothness'")

    if stages == "grounding":
        return SelectionResult(index=shortlist[:, 0], grounding=grounding, smoothness=nan, shortlist=shortlist)

    pool = torch.gather(positives[:, :, :s_len], 1, shortlist[:, :, None, None].expand(-1, -1, s_len,
                                                                                      positives.shape[-1]))
    pool_scores = smoothness_scores(pool, score, ignore_dims, energy_weight)
    index = torch.gather(shortlist, 1, pool_scores.argmin(-1, keepdim=True))[:, 0]
    smoothness = nan.scatter(1, shortlist, pool_scores)
    return SelectionResult(index=index, grounding=grounding, smoothness=smoothness, shortlist=shortlist)


def stable_picks(previous: SelectionResult, current: SelectionResult) -> Tensor:
    """``(B,)`` whether each environment's pick and stage-1 shortlist are the same in ``current`` as in
    ``previous``, the selection over fewer candidates (a prefix of ``current``'s).

    The shortlist is compared as a set (its order is stage 1's ranking, which stage 2 does not read). Without
    stage 1 the shortlist is every candidate so far, which grows with each round: only the pick is compared.
    """
    same = previous.index == current.index
    if previous.shortlist.shape == current.shortlist.shape:
        same &= (previous.shortlist.sort(dim=-1).values == current.shortlist.sort(dim=-1).values).all(dim=-1)
    return same


def pick_settled(rounds: Sequence[SelectionResult], patience: int = 1) -> bool:
    """Adaptive N's stopping rule over the selections after each round so far (oldest first): further
    candidates are taken to be unlikely to change the pick once, in every environment, each of the last
    ``patience`` rounds left the pick and stage 1's shortlist unchanged (:func:`stable_picks`).

    New candidates can change the pick only by changing stage 1's shortlist, by entering it (better grounded
    than one kept) or by moving the others' kNN distances enough to swap one out; stage 2 then scores another
    set (with stage 1 off, by being smoother). A round that changed neither the shortlist nor the pick,
    ``patience`` times in a row, is the evidence that more candidates would not either.
    """
    if patience < 1:
        raise ValueError(f"patience must be at least 1, got {patience}")
    if len(rounds) <= patience:
        return False
    return all(bool(stable_picks(a, b).all()) for a, b in itertools.pairwise(rounds[-patience - 1 :]))
