"""Arms compared seed by seed. lerobot-eval runs episode ``i`` on seed ``--seed + i``, so two runs with the same
``--seed`` saw the same scene in the episodes with the same ``episode_ix``: their outcomes are paired."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lerobot_sdn.reporting.runs import Run
from lerobot_sdn.reporting.statistics import mcnemar_exact, minimum_detectable_difference, paired_difference


def by_episode(run: Run) -> dict[int, dict[str, Any]]:
    """The run's per-episode metrics rows keyed by ``episode_ix``."""
    rows: dict[int, dict[str, Any]] = {}
    for row in run.episodes:
        if row["episode_ix"] in rows:
            raise ValueError(f"{run.folder}: episode {row['episode_ix']} appears twice (a run of several tasks?); "
                             "pair runs of one task")
        rows[row["episode_ix"]] = row
    return rows


def paired_values(arm: Run, reference: Run, key: str) -> tuple[list[float], list[float]]:
    """``key`` of the episodes both runs have and both define (``None`` is undefined), in episode order, as
    ``(arm, reference)``; booleans count as 0/1."""
    mine, theirs = by_episode(arm), by_episode(reference)
    common = [ix for ix in sorted(mine.keys() & theirs.keys())
              if mine[ix][key] is not None and theirs[ix][key] is not None]
    return [float(mine[ix][key]) for ix in common], [float(theirs[ix][key]) for ix in common]


def paired_metric(arm: Run, reference: Run, key: str) -> tuple[float, float, float] | None:
    """Mean per-seed difference ``arm - reference`` of ``key`` with its 95% interval, ``None`` below two pairs."""
    treated, base = paired_values(arm, reference, key)
    return paired_difference(treated, base) if len(base) >= 2 else None


@dataclass(frozen=True)
class SuccessPairs:
    """Success of two arms over their common seeds.

    Attributes:
        pairs: seeds both arms ran.
        won: seeds where only the arm succeeded.
        lost: seeds where only the reference succeeded.
        difference: the arm's success rate minus the reference's (a share) with its 95% interval, ``None`` below
            two pairs.
    """

    pairs: int
    won: int
    lost: int
    difference: tuple[float, float, float] | None

    @property
    def p_value(self) -> float:
        """Two-sided exact McNemar p on the discordant seeds."""
        return mcnemar_exact(self.won, self.lost)

    @property
    def discordance(self) -> float:
        return (self.won + self.lost) / self.pairs if self.pairs else 0.0

    def detectable_difference(self, power: float = 0.8, alpha: float = 0.05) -> float | None:
        """The smallest difference (a share) the exact McNemar test at ``alpha`` detects with ``power`` over this
        many pairs at the discordance observed; ``None`` without discordant seeds or when none is detectable."""
        if self.won + self.lost == 0:
            return None
        return minimum_detectable_difference(self.pairs, self.discordance, power, alpha)


def success_pairs(arm: Run, reference: Run, outcome: str = "success") -> SuccessPairs:
    """The pairs of a yes/no per-episode ``outcome`` (``success``; ``wrong_object`` on the two-cube tasks, where
    "won" is then the arm's extra wrong objects)."""
    treated, base = paired_values(arm, reference, outcome)
    won = sum(t > b for t, b in zip(treated, base))
    lost = sum(b > t for t, b in zip(treated, base))
    return SuccessPairs(len(base), won, lost, paired_difference(treated, base) if len(base) >= 2 else None)
