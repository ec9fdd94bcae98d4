"""Adaptive N on a tiny PI0 against fixed N on the same seeds: the same noise stream, one prefix per step, the
stopping rule replayed by hand on the fixed-N candidates."""

import torch
from test_policies import load, observation

from lerobot_sdn.core.selection import select

SDN = ("--sdn.enable=true", "--sdn.knn_k=3", "--sdn.top_m=2", "--sdn.seed=3", "--sdn.corruption=state")


def pair(folder, n, *adaptive):
    """A fixed-N and an adaptive policy with the same weights and the same SDN seed."""
    fixed, cfg = load(folder, *SDN, f"--sdn.num_samples={n}")
    flexible, _ = load(folder, *SDN, f"--sdn.num_samples={n}", "--sdn.adaptive=true", *adaptive)
    return fixed, flexible, cfg


def test_one_round_of_all_candidates_is_fixed_n_exactly(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    fixed, adaptive, cfg = pair(folder, 6, "--sdn.adaptive_round=6")
    batch = observation(folder, cfg)
    for _ in range(2):  # the seeded noise streams stay in step
        f, a = fixed.sdn_step(dict(batch)), adaptive.sdn_step(dict(batch))
        for name in ("chunk", "positives", "negatives", "noise"):
            assert torch.equal(getattr(a, name), getattr(f, name)), name
        assert torch.equal(a.selection.index, f.selection.index)


def expected_stop(positives, negatives, round_size, knn_k, top_m, horizons):
    """Candidates adaptive N samples (patience 1), replayed on fixed-N candidates: the first round count whose
    pick and shortlist set equal those of the round before, else all."""
    n = positives.shape[1]
    previous = None
    for m in range(round_size, n + 1, round_size):
        if m <= knn_k or m < top_m:
            continue
        s = select(positives[:, :m], negatives[:, :m], knn_k=knn_k, top_m=top_m, grounding_horizon=horizons[0],
                   smoothness_horizon=horizons[1])
        current = (s.index.tolist(), s.shortlist.sort(dim=-1).values.tolist())
        if current == previous:
            return m, s.index
        previous = current
    return n, s.index


def test_adaptive_rounds_use_a_prefix_of_the_fixed_noises_and_stop_where_the_rule_says(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    fixed, adaptive, cfg = pair(folder, 12, "--sdn.adaptive_round=2")
    sampler = adaptive.sdn_runner.sampler
    calls = []
    encode = sampler.encode
    sampler.encode = lambda batch: calls.append(1) or encode(batch)
    horizons = cfg.sdn_horizons()
    used = []
    for seed in range(4):
        batch = observation(folder, cfg, seed=seed)
        calls.clear()
        f, a = fixed.sdn_step(dict(batch)), adaptive.sdn_step(dict(batch))
        n = a.num_candidates
        used.append(n)
        assert len(calls) == 1  # one prefix pass over [real, negative], whatever the number of rounds
        assert torch.equal(a.noise, f.noise[:, :n]) and a.adaptive_limit == 12
        torch.testing.assert_close(a.positives, f.positives[:, :n], atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(a.negatives, f.negatives[:, :n], atol=1e-5, rtol=1e-4)
        stop, index = expected_stop(f.positives, f.negatives, 2, 3, 2, horizons)
        assert n == stop
        assert torch.equal(a.selection.index, index)
        torch.testing.assert_close(a.chunk, a.positives[torch.arange(2), a.selection.index])
    assert min(used) < 12  # the rule stopped early at least once


def test_adaptive_never_samples_beyond_num_samples(tiny_checkpoints):
    folder = tiny_checkpoints["pi0"]
    # 3 rounds of 2, comparable from the second (knn_k=3): at most one stable transition, never 5
    fixed, adaptive, cfg = pair(folder, 6, "--sdn.adaptive_round=2", "--sdn.adaptive_patience=5")
    batch = observation(folder, cfg)
    f, a = fixed.sdn_step(dict(batch)), adaptive.sdn_step(dict(batch))
    assert a.num_candidates == 6 and torch.equal(a.selection.index, f.selection.index)
