"""PCD's per-element kernel density contrast against hand values and a plain-Python reference."""

import math
import sys
from pathlib import Path

import pytest
import torch

from lerobot_sdn.core.baselines.pcd import contrast_decode, log_kde, scott_bandwidth

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # tests/: reuse the policy-test helpers
from test_policies import load, observation


def reference_element(real, contrast, alpha, factor, keep):
    """One element as the seed writes it: densities, ratio, threshold, argmax (lists in, indices out)."""

    def bandwidth(xs):
        mean = sum(xs) / len(xs)
        std = math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1))
        return factor * 1.06 * std * len(xs) ** (-1 / 5)

    def density(x, xs, h):
        return sum(math.exp(-0.5 * ((x - y) / h) ** 2) for y in xs) / (len(xs) * h * math.sqrt(2 * math.pi))

    h, hc = bandwidth(real), bandwidth(contrast)
    p = [density(x, real, h) for x in real]
    pc = [density(x, contrast, hc) for x in real]
    final = [pi * (pi / ci) ** alpha if pi >= keep * max(p) else 0.0 for pi, ci in zip(p, pc, strict=True)]
    return max(range(len(real)), key=lambda i: final[i]), max(range(len(real)), key=lambda i: p[i])


def test_hand_computed_element():
    # a cluster of four real values and an outlier; the contrast set sits on the cluster's low end
    real = torch.tensor([0.0, 0.05, 0.1, 0.15, 2.0]).view(1, 5, 1, 1)
    negatives = torch.tensor([0.0, 0.05, -0.05, 0.0, 0.05]).view(1, 5, 1, 1)
    plain = contrast_decode(real, negatives, alpha=0.0, keep_threshold=0.0)
    assert plain.picks.item() in (1, 2)  # the cluster's centre is the mode
    contrasted = contrast_decode(real, negatives, alpha=1.0, keep_threshold=0.0)
    assert contrasted.picks.item() == 4 and contrasted.chunk.item() == 2.0  # nowhere near the contrast set
    # keep_threshold forbids values the policy finds unlikely: 2.0 has less than half the mode's density
    kept = contrast_decode(real, negatives, alpha=1.0, keep_threshold=0.5)
    assert kept.picks.item() == 3  # of the likely values, the one farthest from the contrast set


def test_bandwidth_and_density_match_the_formulas():
    samples = torch.tensor([[0.0, 1.0, 3.0]])
    std = math.sqrt(((0 - 4 / 3) ** 2 + (1 - 4 / 3) ** 2 + (3 - 4 / 3) ** 2) / 2)
    h = 1.06 * std * 3 ** (-1 / 5)
    assert scott_bandwidth(samples).item() == pytest.approx(h)
    expected = sum(math.exp(-0.5 * ((1.0 - y) / h) ** 2) for y in (0, 1, 3)) / (
        3 * h * math.sqrt(2 * math.pi)
    )
    assert log_kde(torch.tensor([[1.0]]), samples, torch.tensor([h])).exp().item() == pytest.approx(expected)


@pytest.mark.parametrize(("alpha", "keep"), [(0.2, 0.5), (0.1, 0.0), (1.0, 0.3)])
def test_matches_the_reference_on_random_candidates(alpha, keep):
    g = torch.Generator().manual_seed(0)
    positives = torch.randn(2, 6, 3, 4, generator=g, dtype=torch.float64)
    negatives = positives + 0.5 * torch.randn(2, 6, 3, 4, generator=g, dtype=torch.float64)
    result = contrast_decode(
        positives, negatives, alpha=alpha, bandwidth_factor=0.8, keep_threshold=keep, base_dims=[-1]
    )
    for b in range(2):
        for t in range(3):
            for d in range(4):
                contrasted, mode = reference_element(
                    positives[b, :, t, d].tolist(), negatives[b, :, t, d].tolist(), alpha, 0.8, keep
                )
                expected = mode if d == 3 else contrasted  # the last dim is a base dim: plain mode
                assert result.picks[b, t, d].item() == expected
                assert result.chunk[b, t, d].item() == positives[b, expected, t, d].item()


def test_bad_inputs_are_refused():
    x = torch.zeros(1, 3, 2, 2)
    with pytest.raises(ValueError, match="N >= 2"):
        contrast_decode(x[:, :1], x[:, :1], alpha=0.2)
    with pytest.raises(ValueError, match="both be"):
        contrast_decode(x, x[:, :2], alpha=0.2)
    with pytest.raises(ValueError, match="base_dims"):
        contrast_decode(x, x, alpha=0.2, base_dims=[2])


def test_pcd_method_decodes_the_step_candidates(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    policy, cfg = load(
        folder,
        "--sdn.enable=true",
        "--sdn.method=pcd",
        "--sdn.num_samples=5",
        "--sdn.pcd.alpha=0.1",
        "--sdn.pcd.base_dims=[6,13]",
    )
    with torch.no_grad():
        chunk = policy.predict_action_chunk(observation(folder, cfg))
    step = policy.last_sdn_step
    expected = contrast_decode(step.positives, step.negatives, alpha=0.1, base_dims=[6, 13])
    assert torch.equal(chunk, expected.chunk)
    assert not torch.allclose(step.positives, step.negatives)  # the negative observation reached the model
    assert step.selection.index.tolist() == [int(p.flatten().mode().values) for p in expected.picks]
