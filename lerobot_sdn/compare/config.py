"""``lerobot-sdn-compare``'s own settings, and the lerobot-eval flags it passes on to every arm.

The command line is lerobot-eval's (``--policy.path``, ``--env.*``, ``--policy.*`` ...) plus the flags of
:class:`CompareConfig`. The ``--policy.sdn.*`` flags given there apply to every arm with a method, under the
arm's own overrides; a few lerobot-eval flags belong to the command and are refused (:data:`OWNED_FLAGS`).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import draccus
from draccus.utils import DecodingError, ParsingError

from lerobot_sdn.compare.arms import SDN_FLAG, Arm, parse_arms
from lerobot_sdn.plumbing.errors import SDNConfigError, find_config_error


@dataclass
class CompareConfig:
    """What to compare, on which seeds, where, and on which machines."""

    arms: str
    """Comma-separated arms (``base,sdn,sdn:num_samples=24``, see :mod:`lerobot_sdn.compare.arms`); the first is
    the reference the others are paired with."""

    output_dir: Path
    """Where the shards, each arm's merged ``eval_info.json`` and the report go; the same command run again
    keeps the finished shards there."""

    n_episodes: int = 50
    """Episodes per arm, on seeds ``seed .. seed + n_episodes - 1`` (the same for every arm)."""

    seed: int = 1000
    """First episode seed (lerobot-eval's default)."""

    shard_size: int = 10
    """Consecutive seeds per shard, the unit of work of one Ray task (the last shard may be shorter)."""

    workers: int | None = None
    """CPUs of the local Ray instance, one shard on each (default: all of this machine's cores)."""

    ray_address: str | None = None
    """Join this running Ray cluster (``ray start --head`` prints it; ``auto`` finds a local one) instead of
    starting a local instance."""

    gpus_per_shard: float = 0.0
    """GPU share of each shard's task (``0.25``: four shards on a card); 0 runs every shard on the CPU."""

    def __post_init__(self) -> None:
        for name in ("n_episodes", "shard_size"):
            if getattr(self, name) < 1:
                raise SDNConfigError(f"--{name}", f"must be at least 1, got {getattr(self, name)}",
                                     f"give --{name} a positive number")
        if self.workers is not None and self.workers < 1:
            raise SDNConfigError("--workers", f"must be at least 1, got {self.workers}", "give it a positive number")
        if self.workers is not None and self.ray_address is not None:
            raise SDNConfigError("--workers", f"sizes the local Ray instance, but --ray_address={self.ray_address} "
                                 "joins a cluster, whose size is its own", "leave one of them out")
        if self.gpus_per_shard < 0:
            raise SDNConfigError("--gpus_per_shard", f"must be at least 0, got {self.gpus_per_shard}",
                                 "give a GPU share per shard (0.5: two shards on a card) or 0 for the CPU")
        parse_arms(self.arms)

    @property
    def arm_list(self) -> list[Arm]:
        return parse_arms(self.arms)

    @property
    def local_workers(self) -> int:
        """CPUs of the local Ray instance."""
        return self.workers or os.cpu_count() or 1


OWNED_FLAGS = {
    "--eval.n_episodes": "is --n_episodes here (every arm runs it, in shards)",
    "--eval.batch_size": "is 1 in every shard: episodes are seeded one by one and their latency pools exactly; "
                         "leave it out",
    f"{SDN_FLAG}enable": "is set by each arm (base: off; an arm with a method: on); name the arms in --arms",
    f"{SDN_FLAG}method": "is set by each arm; name the methods in --arms",
}
"""lerobot-eval flags that the command sets itself, with why."""


OWN_FLAGS = tuple(f"--{field.name}" for field in dataclasses.fields(CompareConfig))


def split_command_line(argv: list[str]) -> tuple[list[str], list[str]]:
    """``argv`` as (the command's own flags, lerobot-eval's), each in its order; an own flag is ``--name=value``
    or ``--name value``."""
    own, lerobot_flags = [], []
    args = iter(argv)
    for arg in args:
        name = arg.split("=", 1)[0]
        if name not in OWN_FLAGS:
            lerobot_flags.append(arg)
        elif "=" in arg:
            own.append(arg)
        else:
            own.append(f"{arg}={next(args, '')}")
    return own, lerobot_flags


def parse_command_line(argv: list[str]) -> tuple[CompareConfig, list[str]]:
    """The command's settings and the lerobot-eval flags in ``argv`` (in their order); an invalid setting raises
    :class:`SDNConfigError` naming the flag."""
    own, lerobot_flags = split_command_line(argv)
    for flag in lerobot_flags:
        name = flag.split("=", 1)[0]
        if name in OWNED_FLAGS:
            raise SDNConfigError(name, OWNED_FLAGS[name], HELP)
    try:
        config = draccus.parse(CompareConfig, args=own)
    except (DecodingError, ParsingError) as error:  # CompareConfig's own checks raise inside ParsingError
        found = find_config_error(error)
        if found is not None:
            raise found from None
        if not isinstance(error, DecodingError):
            raise
        field = f"--{'.'.join(error.key_path)}" if error.key_path else "lerobot-sdn-compare"
        raise SDNConfigError(field, " ".join(error.message.split()), HELP) from None
    return config, lerobot_flags


HELP = "see lerobot-sdn-compare --help"
