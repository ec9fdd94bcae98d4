"""The step record: one form of a step for every consumer, and the log line built from it."""

from __future__ import annotations

import json

import torch

from lerobot_sdn.core.selection import SelectionResult
from lerobot_sdn.core.step import SDNStep, StepRecord

NAN = float("nan")


def step(grounding, smoothness, density=None, adaptive_limit=None):
    b, n = grounding.shape
    selection = SelectionResult(index=torch.tensor([1] * b), grounding=grounding, smoothness=smoothness,
                                shortlist=torch.tensor([[1, 0]] * b), density=density)
    chunks = torch.arange(b * n * 4 * 2, dtype=torch.float32).reshape(b, n, 4, 2)
    return SDNStep(chunk=chunks[:, 1], positives=chunks, negatives=None, selection=selection,
                   noise=torch.zeros(b, n, 4, 2), seconds=0.25, method="sdn", adaptive_limit=adaptive_limit)


def test_a_record_round_trips_through_a_json_line():
    record = step(torch.tensor([[0.5, 2.0, -1.0], [NAN, NAN, NAN]]), torch.tensor([[0.125, 0.25, NAN]] * 2),
                  adaptive_limit=6).record(1)
    line = json.dumps(record.to_json(), allow_nan=False)
    assert StepRecord(**json.loads(line)) == record
    assert record.grounding == [None, None, None]  # skipped for this environment, computed for the step
    assert (record.smoothness, record.density, record.chosen, record.candidates) == ([0.125, 0.25, None], None, 1, 3)


def test_the_log_line_shows_only_the_scores_the_step_computed():
    nan = torch.full((2, 3), NAN)
    grounding_only = step(torch.tensor([[0.5, 2.0, -1.0]] * 2), nan)
    assert grounding_only.summary() == "SDN picked [1, 1] of 3 | grounding R=[2.0, 2.0] | 250 ms"
    both = step(torch.tensor([[0.5, 2.0, -1.0]] * 2), torch.tensor([[0.1, 0.25, NAN]] * 2))
    assert both.summary() == "SDN picked [1, 1] of 3 | grounding R=[2.0, 2.0] | smoothness S=[0.25, 0.25] | 250 ms"
    density = step(nan, nan, density=torch.tensor([[-1.0, -0.5, -2.0]] * 2), adaptive_limit=8)
    assert density.summary() == "SDN picked [1, 1] of 3 (adaptive, at most 8) | density D=[-0.5, -0.5] | 250 ms"
    # the second environment's object was missing: its grounding was skipped, the first's was computed
    skipped = step(torch.tensor([[0.1, 0.4123456, 0.0], [NAN, NAN, NAN]]), torch.tensor([[NAN, 0.3, NAN]] * 2))
    assert skipped.summary() == "SDN picked [1, 1] of 3 | grounding R=[0.4123, -] | smoothness S=[0.3, 0.3] | 250 ms"
