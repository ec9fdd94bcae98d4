"""One replanning step: the tensors it produced (:class:`SDNStep`) and its record (:class:`StepRecord`).

The record is the one form of a step that is written or shown anywhere: the log line, lerobot-eval's
``sdn_candidates.jsonl`` and candidate fan, the dataset's ``sdn/steps.jsonl`` beside a recorded rollout. Each of
those adds where the step happened (episode, frame) and, where it keeps them, the chunks.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from torch import Tensor

from lerobot_sdn.core.selection import SelectionResult

SCORES = ("grounding", "smoothness", "density")
"""The per-candidate scores a method may compute (:class:`~lerobot_sdn.core.selection.SelectionResult`)."""


def defined(values: Tensor) -> list[float | None]:
    """``values`` as floats, ``None`` where NaN (a score that was not computed for that candidate)."""
    return [None if math.isnan(v) else v for v in values.float().cpu().tolist()]


@dataclass(kw_only=True)
class StepRecord:
    """What one step sampled, scored and chose for one environment."""

    method: str
    """The ``sdn.method`` that chose (``sdn``, a baseline or a control)."""

    chosen: int
    """Index of the executed candidate (for ``pcd``: the one that supplied most chunk elements)."""

    candidates: int
    """Candidates sampled per observation (fewer than ``num_samples`` when adaptive N stopped early)."""

    adaptive_limit: int | None
    """With adaptive N, the most candidates the step could have sampled; ``None`` without."""

    shortlist: list[int]
    """Candidates that stage 1 passed to stage 2, best first (all of them when stage 1 did not run)."""

    grounding: list[float | None] | None
    """Stage 1's score of every candidate; ``None`` when no stage 1 ran in the step (``None`` entries: an
    environment whose stage 1 was skipped)."""

    smoothness: list[float | None] | None
    """Stage 2's score of the candidates it compared (``None`` for the others); ``None`` when it did not run."""

    density: list[float | None] | None
    """The density pick's score of every candidate; ``None`` for other methods."""

    seconds: float
    """Wall time of the whole step (sampling every candidate and choosing), shared by its environments."""

    def to_json(self) -> dict[str, Any]:
        """The record as JSON values (the one serialisation every file uses)."""
        return asdict(self)

    @property
    def computed_scores(self) -> dict[str, list[float | None]]:
        """The scores the step computed, by name."""
        return {name: getattr(self, name) for name in SCORES if getattr(self, name) is not None}


@dataclass
class SDNStep:
    """Everything one replanning step produced, kept on the policy as ``last_sdn_step``.

    Attributes:
        chunk: ``(B, L, D)`` the selected chunk per environment.
        positives: ``(B, N, L, D)`` the candidates the chunk was chosen from (from the real observation, or
            from the negative one for ``masked_input``).
        negatives: ``(B, N, L, D)`` candidates from the negative observation beside them, or ``None``.
        selection: scores and the chosen index.
        noise: ``(B, N, L, noise_dim)`` the initial noises, shared by both sets.
        seconds: wall time of the step (sampling and selection).
        method: the ``sdn.method`` that ran (see :mod:`lerobot_sdn.core.methods`).
        adaptive_limit: with adaptive N, ``num_samples``, the most candidates the step could have sampled (the
            candidates it did sample are ``positives.shape[1]``, their noises ``noise``); ``None`` without.
    """

    chunk: Tensor
    positives: Tensor
    negatives: Tensor | None
    selection: SelectionResult
    noise: Tensor
    seconds: float
    method: str = "sdn"
    adaptive_limit: int | None = None

    @property
    def num_candidates(self) -> int:
        """Candidates sampled per environment and observation."""
        return self.positives.shape[1]

    def record(self, env: int) -> StepRecord:
        """Environment ``env``'s record of this step."""
        scores = {}
        for name in SCORES:
            values: Tensor | None = getattr(self.selection, name)
            computed = values is not None and not bool(values.isnan().all())
            scores[name] = defined(values[env]) if computed else None
        return StepRecord(method=self.method, chosen=int(self.selection.index[env]), candidates=self.num_candidates,
                          adaptive_limit=self.adaptive_limit, shortlist=self.selection.shortlist[env].tolist(),
                          seconds=self.seconds, **scores)

    def records(self) -> list[StepRecord]:
        """Every environment's record, in batch order."""
        return [self.record(env) for env in range(self.chunk.shape[0])]

    def summary(self) -> str:
        """One log line: each environment's pick and the scores the step computed for it."""
        records = self.records()
        adaptive = "" if self.adaptive_limit is None else f" (adaptive, at most {self.adaptive_limit})"
        parts = [f"{self.method.upper()} picked {[r.chosen for r in records]} of {self.num_candidates}{adaptive}"]
        letters = {"grounding": "R", "smoothness": "S", "density": "D"}
        for name in records[0].computed_scores:
            picked = [getattr(r, name)[r.chosen] for r in records]
            shown = ", ".join("-" if v is None else str(round(v, 4)) for v in picked)  # -: skipped for this env
            parts.append(f"{name} {letters[name]}=[{shown}]")
        parts.append(f"{self.seconds * 1000:.0f} ms")
        return " | ".join(parts)

