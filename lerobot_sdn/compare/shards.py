"""The shards of a comparison: each arm's seeds in consecutive ranges, each range one lerobot-eval command with
its own output folder, and which of them a previous run of the same command already finished.

Layout under ``--output_dir``::

    shards/<arm folder>/s<first seed>-<last seed>/      lerobot-eval's output of the shard (+ run_meta.json)
    shards/<arm folder>/s<first seed>-<last seed>.log   the shard's log (every attempt)
    <arm folder>/                                       the arm's shards merged (eval_info.json, run_meta.json)
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from lerobot_sdn.compare.arms import SDN_FLAG, Arm
from lerobot_sdn.compare.config import CompareConfig
from lerobot_sdn.evaluation.parts import RUN_META, PartMismatchError, kept_part
from lerobot_sdn.plumbing.errors import SDNConfigError

SHARDS = "shards"
SHARD_FOLDER = re.compile(r"s(\d+)-(\d+)")


@dataclass(frozen=True)
class Shard:
    """One Ray task's work: one arm on consecutive seeds."""

    arm: str
    """The arm's label."""

    first_seed: int
    """Seed of its first episode."""

    n_episodes: int
    """Episodes, on seeds ``first_seed ..``."""

    folder: Path
    """lerobot-eval's ``--output_dir`` for it."""

    argv: tuple[str, ...]
    """The lerobot-eval command line it runs (``lerobot-eval`` and its flags)."""

    @property
    def last_seed(self) -> int:
        return self.first_seed + self.n_episodes - 1

    @property
    def name(self) -> str:
        return f"{self.arm} seeds {self.first_seed}-{self.last_seed}"

    @property
    def log(self) -> Path:
        return self.folder.with_name(f"{self.folder.name}.log")


def seed_ranges(seed: int, n_episodes: int, shard_size: int) -> list[tuple[int, int]]:
    """``(first seed, episodes)`` of consecutive shards of ``shard_size`` covering ``n_episodes`` from ``seed``
    (the last one shorter when it does not divide)."""
    end = seed + n_episodes
    return [(first, min(shard_size, end - first)) for first in range(seed, end, shard_size)]


def joined_flags(flags: list[str]) -> list[str]:
    """``flags`` with every ``--name value`` pair written ``--name=value``."""
    joined: list[str] = []
    for flag in flags:
        if joined and joined[-1].startswith("--") and "=" not in joined[-1] and not flag.startswith("--"):
            joined[-1] = f"{joined[-1]}={flag}"
        else:
            joined.append(flag)
    return joined


def shared_flags(lerobot_flags: list[str]) -> tuple[list[str], dict[str, str]]:
    """The command's lerobot-eval flags as (those every arm runs with, the ``--policy.sdn.*`` settings of the arms
    with a method)."""
    plain, sdn = [], {}
    for flag in joined_flags(lerobot_flags):
        if flag.startswith(SDN_FLAG):
            key, _, value = flag.removeprefix(SDN_FLAG).partition("=")
            sdn[key] = value
        else:
            plain.append(flag)
    return plain, sdn


def arm_flags(arm: Arm, lerobot_flags: list[str]) -> list[str]:
    """The lerobot-eval flags of ``arm``: the command's own, then the arm's ``--policy.sdn.*`` settings."""
    plain, sdn = shared_flags(lerobot_flags)
    return [*plain, *arm.flags(sdn)]


def shard_argv(arm: Arm, lerobot_flags: list[str], first_seed: int, n_episodes: int, folder: Path) -> tuple[str, ...]:
    """The lerobot-eval command of one shard of ``arm``."""
    return ("lerobot-eval", *arm_flags(arm, lerobot_flags), "--eval.batch_size=1", f"--eval.n_episodes={n_episodes}",
            f"--seed={first_seed}", f"--job_name={arm.folder}", f"--output_dir={folder}")


def plan_shards(config: CompareConfig, lerobot_flags: list[str]) -> list[Shard]:
    """Every shard of every arm, arm by arm in ``--arms`` order, seeds ascending."""
    root = config.output_dir.resolve()
    shards = []
    for arm in config.arm_list:
        for first, count in seed_ranges(config.seed, config.n_episodes, config.shard_size):
            folder = root / SHARDS / arm.folder / f"s{first}-{first + count - 1}"
            shards.append(Shard(arm.label, first, count, folder, shard_argv(arm, lerobot_flags, first, count, folder)))
    return shards


def _difference(ran: list[str], needed: list[str]) -> str:
    before = [flag for flag in ran if flag not in needed]
    after = [flag for flag in needed if flag not in ran]
    return f"it ran with {' '.join(before) or 'nothing else'}, this run needs {' '.join(after) or 'nothing else'}"


def pending_shards(shards: list[Shard]) -> list[Shard]:
    """The shards a previous run did not finish (a finished one has its ``run_meta.json``). A finished shard
    evaluated with another command, or a finished folder that overlaps this run's seeds in another range, is
    refused with :class:`SDNConfigError`: its episodes are not this run's."""
    pending = []
    for shard in shards:
        try:
            if not kept_part(shard.folder, list(shard.argv)):
                pending.append(shard)
        except PartMismatchError as mismatch:
            raise SDNConfigError(
                f"--output_dir: {shard.folder}", f"was evaluated with other settings: "
                f"{_difference(mismatch.ran, mismatch.needed)}", "remove that shard to evaluate it again with "
                "this run's settings, or choose another --output_dir") from None
    planned: dict[Path, set[tuple[int, int]]] = {}
    for shard in shards:
        planned.setdefault(shard.folder.parent, set()).add((shard.first_seed, shard.last_seed))
    for arm_dir, ranges in planned.items():
        low, high = min(first for first, _ in ranges), max(last for _, last in ranges)
        for folder in sorted(arm_dir.glob("s*-*")):
            match = SHARD_FOLDER.fullmatch(folder.name)
            if match is None or not (folder / RUN_META).is_file():
                continue
            first, last = int(match[1]), int(match[2])
            if (first, last) not in ranges and first <= high and last >= low:
                raise SDNConfigError(
                    f"--output_dir: {folder}", f"is a finished shard of seeds {first}-{last}, which this run's "
                    f"shards (seeds {low}-{high} by --shard_size) do not tile",
                    "run with the --seed and --shard_size it was evaluated with, remove it, or choose another "
                    "--output_dir")
    return pending
