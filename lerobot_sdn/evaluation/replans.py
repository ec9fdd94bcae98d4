"""What a policy records about its own replanning steps while a :class:`ReplanRecorder` listens to it.

With the recorder in ``policy.sdn_step_listeners``, the policy mixin hands it every SDN step, times every
``select_action`` call and tells the recorder whether the call computed a new chunk (its action queue was
empty). For those calls the recorder keeps the latency and, when a method of
``sdn.method`` ran, per-environment diagnostics of the choice; the first such step's candidates are kept as
the "candidate fan" for plots. Everything here is in the policy's output space (normalised actions).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from lerobot_sdn.core.methods import METHODS
from lerobot_sdn.core.step import SDNStep, StepRecord, defined
from lerobot_sdn.evaluation.trajectory import candidate_spread, grounding_margin


@dataclass
class StepDiagnostics:
    """How one step of ``sdn.method`` chose, one entry per environment of the batch.

    Attributes:
        grounding_margin: see :func:`lerobot_sdn.evaluation.trajectory.grounding_margin`; ``None`` without grounding scores.
        stage1_changed: whether SDN's pick differs from what stage 2 alone picks among all candidates;
            ``None`` unless ``sdn.method=sdn`` with ``stages=full``.
        candidate_spread: see :func:`lerobot_sdn.evaluation.trajectory.candidate_spread`; ``None`` with a single candidate.
    """

    grounding_margin: list[float | None]
    stage1_changed: list[bool | None]
    candidate_spread: list[float | None]


@dataclass
class ReplanRecord:
    """One ``select_action`` call that computed a chunk, for all environments of the batch.

    Attributes:
        step: index of the call within the rollout (= the environment step it acted on).
        seconds: wall time of the call (the whole ``select_action``, GPU work included).
        diagnostics: how the chunk was chosen, ``None`` when lerobot's own sampler ran (SDN disabled).
        candidates: candidates the step sampled per environment and observation (fewer than ``num_samples``
            when adaptive N stopped early), ``None`` when lerobot's own sampler ran.
        sdn_step: the step itself, kept when the policy's ``sdn.record_candidates`` is set.
    """

    step: int
    seconds: float
    diagnostics: StepDiagnostics | None
    candidates: int | None = None
    sdn_step: SDNStep | None = None


@dataclass
class CandidateFan:
    """All candidates of one replanning step for one environment, in the policy's output space.

    Attributes:
        step: the environment step the chunk was computed at.
        record: the step's record for that environment (method, pick, scores).
        positives: ``N x L x D`` the candidates the chunk was chosen from.
        negatives: ``N x L x D`` candidates from the negative observation, or ``None``.
        chunk: ``L x D`` the chunk that ran.
    """

    step: int
    record: StepRecord
    positives: list
    negatives: list | None
    chunk: list

    def to_json(self) -> dict[str, Any]:
        return {"space": "policy output (normalised actions)", "step": self.step, **self.record.to_json(),
                "positives": self.positives, "negatives": self.negatives, "chunk": self.chunk}


def step_diagnostics(step: SDNStep, policy_config: Any) -> StepDiagnostics:
    """The diagnostics of one step of ``policy_config.sdn.method``."""
    sdn = policy_config.sdn
    b, n = step.positives.shape[:2]
    none = [None] * b
    spread = defined(candidate_spread(step.positives)) if n > 1 else none
    if not sdn.uses_grounding:
        return StepDiagnostics(none, none, spread)
    margin = defined(grounding_margin(step.selection.grounding, step.selection.index))
    if not sdn.uses_smoothness:
        return StepDiagnostics(margin, none, spread)
    without_stage1 = METHODS["sdn"].smoothest(step.positives, sdn, policy_config.sdn_horizons()).selection.index
    return StepDiagnostics(margin, (step.selection.index != without_stage1).tolist(), spread)


@dataclass
class ReplanRecorder:
    """Collects the replanning steps of one rollout; ``start_rollout`` clears it, the fan is kept once."""

    replans: list[ReplanRecord] = field(default_factory=list)
    fan: CandidateFan | None = None
    calls: int = 0
    _step: SDNStep | None = field(default=None, repr=False)
    """The SDN step of the ``select_action`` call in progress (none when lerobot's sampler ran)."""

    def start_rollout(self) -> None:
        self.replans = []
        self.calls = 0

    def __call__(self, step: SDNStep) -> None:
        self._step = step

    def after_select_action(self, policy: Any, replanned: bool, seconds: float) -> None:
        """Called by the policy after each ``select_action``; ``replanned`` when the call computed a chunk."""
        step, self._step = self._step, None
        if replanned:
            diagnostics = None if step is None else step_diagnostics(step, policy.config)
            candidates = None if step is None else step.num_candidates
            kept = step if step is not None and policy.config.sdn.record_candidates else None
            self.replans.append(ReplanRecord(self.calls, seconds, diagnostics, candidates, kept))
            if step is not None and self.fan is None:
                self.fan = _fan_of(step, self.calls)
        self.calls += 1


def _fan_of(step: SDNStep, call: int) -> CandidateFan:
    negatives = None if step.negatives is None else step.negatives[0].tolist()
    return CandidateFan(step=call, record=step.record(0), positives=step.positives[0].tolist(), negatives=negatives,
                        chunk=step.chunk[0].tolist())


def candidate_lines(replans: list[ReplanRecord], first_episode: int, task: tuple[str, int]) -> list[dict]:
    """``sdn_candidates.jsonl`` lines of one rollout's kept steps, one per step and environment; environment
    ``b`` of the batch is episode ``first_episode + b`` of ``task`` (group, id)."""
    lines = []
    for replan in replans:
        step = replan.sdn_step
        if step is None:
            continue
        for env in range(step.positives.shape[0]):
            lines.append({
                "task_group": task[0],
                "task_id": task[1],
                "episode_ix": first_episode + env,
                "step": replan.step,
                **step.record(env).to_json(),
                "positives": step.positives[env].float().cpu().numpy().round(5).tolist(),
            })
    return lines
