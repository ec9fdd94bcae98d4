"""An SDN step's log line shows the scores that were computed and nothing else (NaN marks "not computed")."""

import torch

from lerobot_sdn.sdn import SDNStep
from lerobot_sdn.selection import SelectionResult

NAN = float("nan")


def step(grounding, smoothness, method="sdn"):
    b, n = len(grounding), len(grounding[0])
    selection = SelectionResult(index=torch.tensor([1] * b), grounding=torch.tensor(grounding),
                                smoothness=torch.tensor(smoothness), shortlist=torch.tensor([[1]] * b))
    chunks = torch.zeros(b, n, 4, 2)
    return SDNStep(chunk=chunks[:, 0], positives=chunks, negatives=None, selection=selection,
                   noise=chunks, seconds=0.25, method=method)


def test_both_stages():
    assert step([[0.1, 0.4123456]], [[NAN, 0.02]]).summary() == (
        "SDN picked [1] of 2 | grounding R=[0.4123] | smoothness S=[0.02] | 250 ms")


def test_grounding_alone_logs_no_smoothness():
    assert step([[0.1, 0.4], [0.3, 0.2]], [[NAN, NAN], [NAN, NAN]]).summary() == (
        "SDN picked [1, 1] of 2 | grounding R=[0.4, 0.2] | 250 ms")


def test_smoothness_alone_and_an_environment_without_grounding():
    assert step([[NAN, NAN]], [[0.5, 0.25]]).summary() == "SDN picked [1] of 2 | smoothness S=[0.25] | 250 ms"
    # the second environment's object was missing: its grounding was skipped for this step
    assert step([[0.1, 0.4], [NAN, NAN]], [[NAN, 0.3], [NAN, 0.6]]).summary() == (
        "SDN picked [1, 1] of 2 | grounding R=[0.4, -] | smoothness S=[0.3, 0.6] | 250 ms")


def test_a_baseline_without_scores_logs_its_pick():
    assert step([[NAN, NAN]], [[NAN, NAN]], method="best_of_n_random").summary() == (
        "BEST_OF_N_RANDOM picked [1] of 2 | 250 ms")
