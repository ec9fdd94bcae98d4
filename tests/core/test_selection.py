"""Selection math against hand-computed values, a slow loop reference, and properties that must hold."""

import math

import pytest
import torch

from lerobot_sdn.core.config import SDNConfig
from lerobot_sdn.core.methods import METHODS
from lerobot_sdn.core.selection import (
    SelectionResult,
    density_scores,
    grounding_scores,
    jerk_rms,
    official_smoothness,
    pick_settled,
    select,
    stable_picks,
)


def chunks(values):
    """(B=1, N, L=1, D=1) chunks from a list of scalars."""
    return torch.tensor(values, dtype=torch.float32).reshape(1, -1, 1, 1)


def loop_grounding(pos, neg, k, score):
    """Reference: one candidate at a time, python sorting, no cdist/topk."""
    out = torch.empty(pos.shape[:2])
    for b in range(pos.shape[0]):
        for i in range(pos.shape[1]):
            to_neg = sorted(float((pos[b, i] - neg[b, j]).pow(2).sum().sqrt()) for j in range(neg.shape[1]))[:k]
            to_pos = sorted(float((pos[b, i] - pos[b, j]).pow(2).sum().sqrt()) for j in range(pos.shape[1])
                            if j != i)[:k]
            if score == "paper":
                out[b, i] = sum(to_neg) / k - sum(to_pos) / k
            else:
                out[b, i] = math.log(sum(d * d for d in to_neg) + 1e-8) - math.log(sum(d * d for d in to_pos) + 1e-8)
    return out


def loop_jerk(chunk):
    length = chunk.shape[0]
    total = 0.0
    for t in range(length - 3):
        jerk = chunk[t + 3] - 3 * chunk[t + 2] + 3 * chunk[t + 1] - chunk[t]
        total += float(jerk.pow(2).sum())
    return math.sqrt(total / (length - 3))


def test_paper_grounding_by_hand():
    # positives 0, 1, 3; negatives 10, 11, 12; k=1: nearest negative minus nearest other positive
    r = grounding_scores(chunks([0, 1, 3]), chunks([10, 11, 12]), k=1, score="paper")
    assert r.tolist() == [[9.0, 8.0, 5.0]]


def test_official_grounding_by_hand():
    r = grounding_scores(chunks([0, 1, 3]), chunks([10, 11, 12]), k=1, score="official")
    expected = [math.log(100) - math.log(1), math.log(81) - math.log(1), math.log(49) - math.log(4)]
    assert r[0].tolist() == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("score", ["paper", "official"])
@pytest.mark.parametrize("k", [1, 3, 5])
def test_grounding_matches_loop_reference(score, k):
    g = torch.Generator().manual_seed(k)
    pos, neg = torch.randn(2, 6, 5, 3, generator=g), torch.randn(2, 6, 5, 3, generator=g) + 0.5
    assert torch.allclose(grounding_scores(pos, neg, k, score), loop_grounding(pos, neg, k, score), atol=1e-5)


def test_jerk_of_a_cubic_is_its_constant_third_difference():
    t = torch.arange(6, dtype=torch.float32)
    chunk = torch.stack([t**3, torch.zeros(6)], dim=-1)  # third difference of t^3 is 6 everywhere
    assert jerk_rms(chunk).item() == pytest.approx(6.0)
    assert jerk_rms(torch.stack([2 * t**2 + t, 5 + 0 * t], -1)).item() == pytest.approx(0.0, abs=1e-4)


def test_jerk_matches_loop_and_ignores_dims():
    c = torch.randn(3, 7, 4, generator=torch.Generator().manual_seed(0))
    assert jerk_rms(c).tolist() == pytest.approx([loop_jerk(x) for x in c], rel=1e-5)
    assert jerk_rms(c, ignore_dims=[1, -1]).tolist() == pytest.approx([loop_jerk(x[:, [0, 2]]) for x in c], rel=1e-5)
    with pytest.raises(ValueError, match="leaves no action dimension"):
        jerk_rms(c, ignore_dims=[0, 1, 2, 3])


def test_official_smoothness_by_hand():
    # One dimension, two candidates: a = [0, 1, 4] and b = [0, 0, 0]; std over all six values (unbiased)
    c = torch.tensor([[0.0, 1.0, 4.0], [0.0, 0.0, 0.0]]).reshape(1, 2, 3, 1)
    std = torch.tensor([0.0, 1.0, 4.0, 0.0, 0.0, 0.0]).std().item() + 1e-6
    accel_a = (4 - 2 * 1 + 0) / std
    energy_a = (0 + 1 + 16) / 3 / std**2
    s = official_smoothness(c, energy_weight=0.05)
    assert s[0].tolist() == pytest.approx([accel_a**2 + 0.05 * energy_a, 0.0], rel=1e-5)


def test_official_smoothness_drops_ignored_dims_before_standardising():
    c = torch.randn(1, 4, 6, 3, generator=torch.Generator().manual_seed(1))
    scaled = c.clone()
    scaled[..., 2] *= 1000  # the ignored gripper dimension must not change anything
    assert torch.allclose(official_smoothness(c, [2]), official_smoothness(scaled, [2]))
    assert torch.allclose(official_smoothness(c, [2]), official_smoothness(c[..., :2]))


def hallucination_case(seed):
    """9 candidates near an expert mode, 3 near the negative set's mode and perfectly smooth."""
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, 10)[:, None]
    expert = 1 + torch.sin(3 * t) + 0.05 * torch.randn(9, 10, 2, generator=g)
    failure = torch.zeros(3, 10, 2)  # idle chunks: no jerk and no energy, the "smoothest" choice
    positives = torch.cat([expert, failure])[None]
    negatives = (0.05 * torch.randn(12, 10, 2, generator=g))[None]
    return positives, negatives


@pytest.mark.parametrize("score", ["paper", "official"])
@pytest.mark.parametrize("seed", range(5))
def test_hallucinating_cluster_is_never_chosen(score, seed):
    positives, negatives = hallucination_case(seed)
    smooth_only = select(positives, None, stages="smoothness", score=score)
    assert smooth_only.index.item() >= 9  # without grounding the failure mode wins on smoothness
    for stages in ("full", "grounding"):
        result = select(positives, negatives, stages=stages, score=score, knn_k=6, top_m=3)
        assert result.index.item() < 9
        assert (result.shortlist < 9).all()


def test_full_selection_equals_two_explicit_stages():
    g = torch.Generator().manual_seed(3)
    pos, neg = torch.randn(1, 12, 8, 3, generator=g), torch.randn(1, 12, 8, 3, generator=g)
    result = select(pos, neg, knn_k=6, top_m=3, grounding_horizon=4, smoothness_horizon=8)
    r = loop_grounding(pos[:, :, :4], neg[:, :, :4], 6, "paper")[0]
    top3 = sorted(range(12), key=lambda i: -r[i].item())[:3]
    expected = min(top3, key=lambda i: loop_jerk(pos[0, i]))
    assert result.index.item() == expected
    assert sorted(result.shortlist[0].tolist()) == sorted(top3)
    assert torch.isnan(result.smoothness[0, [i for i in range(12) if i not in top3]]).all()


def test_permuting_candidates_permutes_scores_and_keeps_the_pick():
    g = torch.Generator().manual_seed(4)
    pos, neg = torch.randn(1, 10, 6, 2, generator=g), torch.randn(1, 10, 6, 2, generator=g)
    perm, neg_perm = torch.randperm(10, generator=g), torch.randperm(10, generator=g)
    a = select(pos, neg, knn_k=4, top_m=3)
    b = select(pos[:, perm], neg[:, neg_perm], knn_k=4, top_m=3)
    assert torch.allclose(a.grounding[0, perm], b.grounding[0])
    assert perm[b.index.item()].item() == a.index.item()


def test_top_m_edge_cases():
    g = torch.Generator().manual_seed(5)
    pos, neg = torch.randn(1, 6, 6, 2, generator=g), torch.randn(1, 6, 6, 2, generator=g)
    assert select(pos, neg, knn_k=2, top_m=1).index == select(pos, neg, stages="grounding", knn_k=2).index
    assert select(pos, neg, knn_k=2, top_m=6).index == select(pos, None, stages="smoothness").index
    assert select(pos, neg, knn_k=5, top_m=2).index.shape == (1,)  # k = N - 1 is the largest valid k
    with pytest.raises(ValueError, match="knn_k=6"):
        select(pos, neg, knn_k=6, top_m=2)
    with pytest.raises(ValueError, match="top_m=7"):
        select(pos, neg, knn_k=2, top_m=7)
    with pytest.raises(ValueError, match="smoothness_horizon=9"):
        select(pos, neg, smoothness_horizon=9, knn_k=2)


def test_batched_selection_equals_one_environment_at_a_time():
    g = torch.Generator().manual_seed(6)
    pos, neg = torch.randn(4, 8, 6, 3, generator=g), torch.randn(4, 8, 6, 3, generator=g)
    for score in ("paper", "official"):
        batched = select(pos, neg, score=score, knn_k=3, top_m=3, ignore_dims=[2])
        for b in range(4):
            single = select(pos[b : b + 1], neg[b : b + 1], score=score, knn_k=3, top_m=3, ignore_dims=[2])
            assert single.index.item() == batched.index[b].item()
            assert torch.allclose(single.grounding[0], batched.grounding[b])


def picked(index, shortlist):
    """A selection record with only what the stopping rule reads (one entry per environment)."""
    index, shortlist = torch.tensor(index), torch.tensor(shortlist)
    nan = torch.full((len(index), 1), float("nan"))
    return SelectionResult(index=index, grounding=nan, smoothness=nan, shortlist=shortlist)


def test_stable_picks_compares_the_pick_and_the_shortlist_as_a_set():
    before = picked([4, 1], [[4, 2, 0], [1, 3, 5]])
    assert stable_picks(before, picked([4, 1], [[0, 4, 2], [1, 3, 5]])).tolist() == [True, True]  # reordered
    assert stable_picks(before, picked([4, 1], [[4, 2, 7], [1, 3, 5]])).tolist() == [False, True]  # 7 came in
    assert stable_picks(before, picked([2, 1], [[4, 2, 0], [5, 3, 1]])).tolist() == [False, True]  # new pick
    # without stage 1 the "shortlist" is every candidate so far, and grows: only the pick counts
    assert stable_picks(picked([3], [[0, 1, 2, 3]]), picked([3], [[0, 1, 2, 3, 4, 5]])).tolist() == [True]
    assert stable_picks(picked([3], [[0, 1, 2, 3]]), picked([5], [[0, 1, 2, 3, 4, 5]])).tolist() == [False]


def test_pick_settled_by_hand():
    a, a_reordered = picked([4], [[4, 2, 0]]), picked([4], [[2, 0, 4]])
    b = picked([2], [[4, 2, 0]])
    assert not pick_settled([a])  # one round has nothing to compare with
    assert pick_settled([a, a_reordered])
    assert not pick_settled([a, b])
    assert not pick_settled([b, a, a], patience=2)  # only one stable round in a row
    assert pick_settled([b, a, a, a], patience=2)
    assert not pick_settled([a, a, b], patience=1)  # the last round changed the pick
    # every environment must have settled
    two = [picked([4, 1], [[4, 2], [1, 3]]), picked([4, 3], [[4, 2], [1, 3]])]
    assert not pick_settled(two)
    with pytest.raises(ValueError, match="patience"):
        pick_settled([a, a], patience=0)


def test_pick_settled_on_constructed_candidates_in_rounds_of_one():
    # a[t] = c t^3 / 6 has third difference c: candidate i's JerkRMS is jerks[i]; the smoothest comes last
    t = torch.arange(5, dtype=torch.float32)
    jerks = [3.0, 1.0, 2.0, 0.5]
    candidates = torch.stack([c * t**3 / 6 for c in jerks])[None, :, :, None]  # (1, 4, 5, 1)
    rounds = [select(candidates[:, :n], None, stages="smoothness") for n in range(1, 5)]
    assert [r.index.item() for r in rounds] == [0, 1, 1, 3]
    assert not pick_settled(rounds[:2])  # the second candidate took over
    assert pick_settled(rounds[:3])  # the third left the pick alone: patience 1 stops at 3 candidates...
    assert not pick_settled(rounds[:3], patience=2) and not pick_settled(rounds, patience=2)  # ...2 does not


def test_density_pick_by_hand():
    # 1-D candidates 0, 1, 3, 10 with k = 2: mean distance to the two nearest others 2, 1.5, 2.5, 8
    positives = chunks([0.0, 1.0, 3.0, 10.0])
    torch.testing.assert_close(density_scores(positives, 2), -torch.tensor([[2.0, 1.5, 2.5, 8.0]]))
    choice = METHODS["density"].choose(positives, None, SDNConfig(num_samples=4, knn_k=2), (1, 1), None)
    assert int(choice.selection.index) == 1 and float(choice.chunk) == 1.0
    assert choice.selection.grounding.isnan().all() and choice.selection.smoothness.isnan().all()


@pytest.mark.parametrize("k", [1, 3])
def test_density_matches_loop_reference_on_the_grounding_horizon(k):
    positives = torch.randn(2, 6, 5, 3, generator=torch.Generator().manual_seed(k))
    choice = METHODS["density"].choose(positives, None, SDNConfig(num_samples=6, knn_k=k), (3, 5), None)
    head = positives[:, :, :3]
    reference = torch.tensor([[-sum(sorted(float((head[b, i] - head[b, j]).pow(2).sum().sqrt())
                                           for j in range(6) if j != i)[:k]) / k for i in range(6)]
                              for b in range(2)])
    torch.testing.assert_close(choice.selection.density, reference)
    assert torch.equal(choice.selection.index, reference.argmax(-1))
