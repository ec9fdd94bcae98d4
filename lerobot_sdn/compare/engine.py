"""The shards run as Ray tasks: a local Ray instance with ``--workers`` CPUs by default, or a running cluster
(``--ray_address``).

Each shard is one task on 1 CPU (and ``--gpus_per_shard`` of a GPU) in a worker process of its own
(``max_calls=1``: a fresh process per shard, as a lerobot-eval command would have, so a native crash or a leak
ends with its shard), with one torch thread and MuJoCo on EGL unless the caller's environment says otherwise. Ray
retries a task once when it raises or its worker dies (``max_retries=1``); a shard that fails again is
returned as a :class:`ShardFailure`, the others go on. Workers report their finished episodes to a small actor
that the driver polls for the progress bar. A Ray connection this process already has is used as it is.
"""

from __future__ import annotations

import contextlib
import faulthandler
import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from lerobot_sdn.compare.config import CompareConfig
from lerobot_sdn.compare.evaluate import ShardResult, evaluate_shard
from lerobot_sdn.compare.shards import Shard
from lerobot_sdn.plumbing.errors import SDNConfigError

PASSED_ON = ("MUJOCO_GL", "HF_HUB_OFFLINE", "HF_HOME", "HF_LEROBOT_HOME", "PYTHONPATH")
"""Variables of the command's environment that every shard gets (a cluster's workers start with their own)."""

POLL_S = 1.0
"""How often the driver reads the episodes done."""


def worker_env(environ: dict[str, str]) -> dict[str, str]:
    """The environment variables of every shard's worker."""
    passed = {name: environ[name] for name in PASSED_ON if name in environ}
    # one thread each for torch and for Mesa's software renderer (llvmpipe, EGL without a GPU), which otherwise
    # starts a thread per core in every shard
    return {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "LP_NUM_THREADS": "1", "TQDM_DISABLE": "1",
            "MUJOCO_GL": "egl", **passed}


@dataclass
class ShardFailure:
    """A shard that failed on its retry too, or whose settings only building the policy found invalid."""

    shard: Shard
    reason: str
    """One line: the exception, or how its worker died."""

    retried: bool = True

    def line(self) -> str:
        if not self.retried:
            return f"--arms {self.shard.arm}: {self.reason} (found by {self.shard.name}; log: {self.shard.log})"
        return f"shard {self.shard.name} failed twice: {self.reason}; log: {self.shard.log}"


def failure_reason(error: BaseException) -> str:
    """One line about a task that Ray gave up on."""
    from ray.exceptions import RayTaskError, WorkerCrashedError

    if isinstance(error, RayTaskError) and getattr(error, "cause", None) is not None:
        cause = error.cause
        message = str(cause).strip().splitlines()
        return f"{type(cause).__name__}: {message[0] if message else ''}".rstrip(": ")
    if isinstance(error, WorkerCrashedError):
        return "its worker process died (killed, out of memory, or a native crash, whose stack the log holds)"
    lines = str(error).strip().splitlines()
    return f"{type(error).__name__}: {lines[0] if lines else ''}".rstrip(": ")


class EpisodeCounter:
    """Ray actor: the episodes each shard's latest attempt has finished."""

    def __init__(self) -> None:
        self.done: dict[str, int] = {}

    def report(self, shard: str, done: int) -> None:
        self.done[shard] = done

    def counts(self) -> dict[str, int]:
        return self.done


Evaluate = Callable[[Shard, Callable[[int], None]], ShardResult]
"""Runs one shard, telling the callable the episodes it finished so far."""


def use_python_sigint() -> None:
    """Give this (worker) process Python's SIGINT handler. Ray stops a running task (a refused arm's other
    shards) with a KeyboardInterrupt, which needs that handler; a comparison started in the background
    (``nohup ... &``) passes Ray and its workers SIGINT ignored, and a stopped shard then runs on to its end, or
    fails with a TypeError where the stop comes while Ray defers SIGINT around the task's start. As the worker
    setup hook of the sessions :func:`ray_session` starts, it runs before any task; :func:`_run` calls it too,
    for a connection the process already had."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)


def _run(evaluate: Evaluate, shard: Shard, counter: Any) -> ShardResult:
    """The Ray task of one shard, in a worker process of its own: a native crash writes its Python stack to the
    shard's log (the file stays open until the process ends)."""
    use_python_sigint()
    shard.log.parent.mkdir(parents=True, exist_ok=True)
    faulthandler.enable(file=open(shard.log, "a"))  # noqa: SIM115
    return evaluate(shard, lambda done: counter.report.remote(shard.name, done))


@contextlib.contextmanager
def ray_session(config: CompareConfig) -> Iterator[None]:
    """Ray for the comparison: the connection this process has, else the cluster at ``--ray_address``, else a
    local instance of ``--workers`` CPUs (shut down at the end)."""
    import ray

    if ray.is_initialized():
        yield
        return
    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING,
                               "runtime_env": {"worker_process_setup_hook": use_python_sigint}}
    try:
        if config.ray_address is not None:
            ray.init(address=config.ray_address, **options)
        else:
            ray.init(num_cpus=config.local_workers, **options)
    except (ConnectionError, RuntimeError, ValueError) as error:
        if config.ray_address is None:
            raise
        raise SDNConfigError(f"--ray_address {config.ray_address}", f"no Ray cluster could be joined there "
                             f"({' '.join(str(error).split())[:200]})", "start one with `ray start --head` and "
                             "pass the address it prints, or leave --ray_address out for a local instance") from None
    try:
        yield
    finally:
        ray.shutdown()


def run_shards(shards: list[Shard], config: CompareConfig, on_finished: Callable[[Shard, ShardResult], None],
               on_progress: Callable[[int], None], evaluate: Evaluate = evaluate_shard) -> list[ShardFailure]:
    """Run ``shards`` as Ray tasks with ``evaluate`` (the tests' seam); ``on_finished`` gets each finished shard
    in the order they finish, ``on_progress`` the episodes of ``shards`` finished so far whenever it grows.
    Returns the failures: a shard whose settings turn out invalid stops the other shards of its arm, which
    would find the same."""
    import ray
    from ray.exceptions import RayError, TaskCancelledError

    failures: list[ShardFailure] = []
    with ray_session(config):
        counter = ray.remote(num_cpus=0)(EpisodeCounter).remote()
        task = ray.remote(max_calls=1)(_run)
        options = {"num_cpus": 1, "num_gpus": config.gpus_per_shard, "max_retries": 1, "retry_exceptions": True,
                   "runtime_env": {"env_vars": worker_env(dict(os.environ))}}
        running = {task.options(name=shard.name, **options).remote(evaluate, shard, counter): shard
                   for shard in shards}
        waiting, finished, refused, shown = list(running), {}, set(), 0
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1, timeout=POLL_S)
            for ref in ready:
                shard = running[ref]
                try:
                    result = ray.get(ref)
                except TaskCancelledError:
                    continue
                except RayError as error:
                    failures.append(ShardFailure(shard, failure_reason(error)))
                    continue
                if result.config_error is None:
                    on_finished(shard, result)
                    finished[shard.name] = shard.n_episodes
                elif shard.arm not in refused:
                    refused.add(shard.arm)
                    failures.append(ShardFailure(shard, result.config_error, retried=False))
                    for other in waiting:
                        if running[other].arm == shard.arm:
                            ray.cancel(other)
            done = sum({**ray.get(counter.counts.remote()), **finished}.values())
            if done > shown:
                on_progress(done)
                shown = done
        ray.kill(counter)
    return failures
