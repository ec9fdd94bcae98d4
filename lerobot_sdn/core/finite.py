"""Refusing non-finite numbers before SDN ranks anything.

A NaN or inf in the observation makes every candidate NaN, and a NaN compares false with everything, so the
selection would still "pick" one with scores ``R=[nan] S=[nan]``: an arbitrary chunk presented as a choice.
SDN stops instead, naming what was not finite and for which environments.
"""

from __future__ import annotations

from typing import Any

from torch import Tensor


class NonFiniteError(ValueError):
    """An observation or the candidates sampled from it hold NaN or inf."""


def _bad_rows(value: Tensor) -> list[int]:
    finite = value.isfinite().reshape(value.shape[0], -1).all(dim=1) if value.ndim else value.isfinite()[None]
    return (~finite).nonzero().flatten().tolist()


def check_observation(batch: dict[str, Any]) -> None:
    """Raise :class:`NonFiniteError` naming every floating-point entry of ``batch`` that holds NaN or inf."""
    bad = {key: _bad_rows(value) for key, value in batch.items()
           if isinstance(value, Tensor) and value.is_floating_point()}
    bad = {key: rows for key, rows in bad.items() if rows}
    if bad:
        where = "; ".join(f"{key} in environments {rows}" for key, rows in bad.items())
        raise NonFiniteError(f"SDN: the observation holds NaN or inf ({where}), so every candidate would "
                             "too; fix the observation source (robot, env or preprocessor) before running "
                             "the policy")


def check_candidates(name: str, candidates: Tensor, first: int = 0) -> None:
    """Raise :class:`NonFiniteError` if the ``(B, n, L, D)`` ``candidates`` hold NaN or inf; they are the
    step's candidates ``first`` to ``first + n - 1`` (a round of adaptive N starts past 0)."""
    bad = (~candidates.isfinite()).flatten(2).any(dim=2)  # (B, n)
    if bad.any():
        envs = bad.any(dim=1).nonzero().flatten().tolist()
        where = {env: (bad[env].nonzero().flatten() + first).tolist() for env in envs}
        raise NonFiniteError(f"SDN: candidates sampled from the {name} observation hold NaN or inf "
                             f"(environment: candidates {where}) although the observation is finite; the "
                             "policy's sampler diverged (check its weights and dtype), nothing can be ranked")
