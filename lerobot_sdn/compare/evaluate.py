"""One shard evaluated in this process: lerobot-eval's own ``eval_main`` on the shard's command line, with
every episode seeded by its own seed.

lerobot-eval seeds torch, numpy and ``random`` once, with ``--seed``, so its episode ``i`` draws the policy's
noise from a stream that the episodes before it used: a shard started at another seed would see other noise in
the same scenes. Here :class:`EpisodeSeeding` calls lerobot's ``set_seed`` with each episode's own seed right
before its rollout (and restarts SDN's own generator from ``sdn.seed`` when one is set), so an episode's result
depends on its seed and the settings only, never on the shard it ran in: shards merge into exactly what one
shard over all the seeds gives.

This runs inside a Ray worker process of its own (one per shard, see :mod:`lerobot_sdn.compare.engine`), but
needs no Ray: the tests call it directly.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from lerobot_sdn.compare.shards import Shard
from lerobot_sdn.evaluation.parts import RUN_META, run_meta, utc_now
from lerobot_sdn.plumbing import integration
from lerobot_sdn.plumbing.errors import find_config_error

SEEDING = "each episode: set_seed(its seed) before its rollout; SDN's own generator restarted from sdn.seed"
"""How the shards seed their episodes, recorded in every shard's ``run_meta.json``."""


@dataclass
class ShardResult:
    """What a finished shard hands back: lerobot-eval's ``eval_info.json`` and the shard's ``run_meta.json``, or
    the one line of an invalid setting that only building the policy found (then nothing is worth a retry)."""

    info: dict[str, Any] | None = None
    meta: dict[str, Any] | None = None
    config_error: str | None = None


class EpisodeSeeding:
    """A rollout observer of lerobot-eval (:data:`~lerobot_sdn.evaluation.lerobot_eval_hook.rollout_observers`):
    seeds every episode by its own seed and counts the episodes done."""

    def __init__(self, progress: Callable[[int], None]) -> None:
        self.progress = progress
        """Told the episodes finished so far."""
        self.done = 0

    def before_rollout(self, policy: Any, seeds: Sequence[int] | None) -> None:
        from lerobot.utils.random_utils import set_seed

        if seeds is None or len(seeds) != 1:
            raise RuntimeError(f"a shard runs one seeded environment per rollout, lerobot-eval gave seeds {seeds}")
        set_seed(seeds[0])
        sdn = getattr(policy.config, "sdn", None)
        generator = getattr(getattr(policy, "sdn_runner", None), "generator", None)
        if generator is not None:  # SDN draws from its own generator, not torch's, when sdn.seed is set
            generator.manual_seed(sdn.seed)

    def after_rollout(self, data: dict[str, Any]) -> None:
        self.done += 1
        self.progress(self.done)


@contextlib.contextmanager
def logging_to(log: TextIO) -> Iterator[None]:
    """Everything the shard prints and logs written to ``log``."""
    handler = logging.StreamHandler(log)
    handler.setFormatter(logging.Formatter("%(levelname)s %(asctime)s %(name)s: %(message)s"))
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    try:
        with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
            yield
    finally:
        root.removeHandler(handler)
        root.setLevel(level)


@contextlib.contextmanager
def command_line(argv: Sequence[str]) -> Iterator[None]:
    """``sys.argv`` as a console script would see it: lerobot's parser reads it (``--policy.path`` among
    others) rather than taking arguments."""
    before = sys.argv
    sys.argv = list(argv)
    try:
        yield
    finally:
        sys.argv = before


@contextlib.contextmanager
def observing_rollouts(observer: Any) -> Iterator[None]:
    from lerobot_sdn.evaluation.lerobot_eval_hook import rollout_observers

    rollout_observers.append(observer)
    try:
        yield
    finally:
        rollout_observers.remove(observer)


def evaluate_shard(shard: Shard, progress: Callable[[int], None]) -> ShardResult:
    """Run ``shard`` with lerobot-eval's ``eval_main`` in this process (its output folder emptied first), its log
    appended to ``shard.log``; ``progress`` is told the episodes done."""
    import torch

    shutil.rmtree(shard.folder, ignore_errors=True)
    shard.folder.parent.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # one thread per shard: the shards share the machine's cores
    with open(shard.log, "a", buffering=1) as log, logging_to(log):
        print(f"=== {shard.name}: {' '.join(shard.argv)} ({utc_now()})", flush=True)
        from lerobot.utils.import_utils import register_third_party_plugins

        register_third_party_plugins()  # as lerobot-eval's main: this plugin (its patches) and any other
        from lerobot.scripts import lerobot_eval

        started, start = utc_now(), time.perf_counter()
        with observing_rollouts(EpisodeSeeding(progress)), command_line(shard.argv):
            try:
                integration.original(lerobot_eval.eval_main)()
            except BaseException as error:  # lerobot's parser ends with SystemExit, its cause chained
                found = find_config_error(error)
                if found is not None:
                    return ShardResult(config_error=found.line())
                if isinstance(error, SystemExit):
                    raise RuntimeError(f"lerobot-eval exited with status {error.code}") from error
                raise
        seconds = time.perf_counter() - start
    info = json.loads((shard.folder / "eval_info.json").read_text())
    return ShardResult(info, {**run_meta(list(shard.argv), seconds, started), "episode_seeding": SEEDING})


def write_finished(shard: Shard, result: ShardResult) -> None:
    """Write a finished shard's files where the command that planned it reads them (the worker may have run on
    another machine): ``eval_info.json``, then ``run_meta.json``, which marks the shard finished."""
    shard.folder.mkdir(parents=True, exist_ok=True)
    (shard.folder / "eval_info.json").write_text(json.dumps(result.info, indent=2))
    (shard.folder / RUN_META).write_text(json.dumps(result.meta, indent=2) + "\n")
