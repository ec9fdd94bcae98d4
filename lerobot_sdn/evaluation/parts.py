"""One arm evaluated in parts on disk: each part a lerobot-eval output folder of consecutive seeds with its
``run_meta.json``; a finished part kept when it was evaluated with the command a run needs (and refused when it
was evaluated otherwise); the parts merged into the folder one lerobot-eval call would have written.

``scripts/closed_loop/run.py eval --part-size`` runs the parts one after the other as lerobot-eval processes
(:func:`evaluate_in_parts`); ``lerobot-sdn-compare`` runs them as Ray tasks
(:mod:`lerobot_sdn.compare`). Both merge with :func:`merge_run`, whose rules are
:mod:`lerobot_sdn.reporting.merge`'s.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from lerobot_sdn.evaluation.lerobot_eval_hook import CANDIDATES_FILE, FAN_FILE
from lerobot_sdn.reporting.merge import Part, merge_infos, merged_candidate_lines

RUN_META = "run_meta.json"
"""Written last into a finished part: the lerobot-eval argv it ran, wall seconds, host, start time."""

RECORD_FLAG = "--policy.sdn.record_candidates"
"""lerobot-eval's flag that writes ``sdn_candidates.jsonl``."""


class PartMismatchError(ValueError):
    """A finished part evaluated with another command than the run needs."""

    def __init__(self, folder: Path, ran: list[str], needed: list[str]) -> None:
        self.folder, self.ran, self.needed = folder, ran, needed
        super().__init__(f"{folder}: evaluated as {' '.join(ran)}, this run needs {' '.join(needed)}")


class UnevenCandidatesError(ValueError):
    """Some parts recorded every step's candidates and others did not."""


def run_meta(argv: list[str], wall_s: float, started_utc: str) -> dict[str, Any]:
    """The ``run_meta.json`` of a command that ran ``wall_s`` seconds from ``started_utc`` on this host."""
    return {"argv": argv, "wall_s": round(wall_s, 1), "started_utc": started_utc, "host": platform.node(),
            "cpus": os.cpu_count(), "omp_num_threads": os.environ.get("OMP_NUM_THREADS")}


def utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def _flags(argv: list[str]) -> list[str]:
    """``argv`` without the executable (its path may differ between machines)."""
    return argv[1:]


def kept_part(folder: Path, argv: list[str]) -> bool:
    """Whether ``folder`` holds a finished part evaluated as ``argv`` (its ``run_meta.json`` is written last);
    :class:`PartMismatchError` when it was evaluated with another command."""
    meta = folder / RUN_META
    if not meta.is_file():
        return False
    ran = json.loads(meta.read_text())["argv"]
    if _flags(ran) != _flags(argv):
        raise PartMismatchError(folder, _flags(ran), _flags(argv))
    return True


def evaluate_in_parts(parts: Sequence[tuple[list[str], Path]], out: Path, name: str,
                      run: Callable[[list[str], Path], float]) -> None:
    """Evaluate ``parts`` (lerobot-eval argv, output folder; consecutive seeds of one arm) one after the other
    with ``run`` (which writes the part's ``eval_info.json``, then its ``run_meta.json``, and returns its wall
    seconds) and merge them into ``out``. A part already evaluated with the same command is kept, so the
    same call goes on where a killed one stopped; an unfinished part starts again. Prints a line per part,
    naming it ``name`` and its seeds."""
    if (out / "eval_info.json").is_file():
        print(f"{name}: {out} is evaluated already; kept", flush=True)
        return
    for argv, folder in parts:
        first, count = int(flag_value(argv, "--seed")), int(flag_value(argv, "--eval.n_episodes"))
        seeds = f"seeds {first}-{first + count - 1}"
        if kept_part(folder, argv):
            print(f"{name} {seeds}: kept {folder}", flush=True)
            continue
        shutil.rmtree(folder, ignore_errors=True)
        print(f"{name} {seeds}: {run(argv, folder):.0f} s", flush=True)
    merge_run([folder for _, folder in parts], out)


def flag_value(argv: list[str], flag: str) -> str | None:
    """The value of ``flag`` (``--seed``) in ``argv``: its last ``flag=value``, ``None`` without one."""
    values = [arg.split("=", 1)[1] for arg in argv if arg.startswith(f"{flag}=")]
    return values[-1] if values else None


def run_flag(run_dir: Path, flag: str) -> str:
    """The value of lerobot-eval's ``flag`` (``--seed``, ``--policy.path``) in the run's ``run_meta.json``."""
    value = flag_value(json.loads((run_dir / RUN_META).read_text())["argv"], flag)
    if value is None:
        raise ValueError(f"{run_dir}/{RUN_META}: lerobot-eval ran without {flag}=")
    return value


def with_flags(argv: list[str], flags: dict[str, str]) -> list[str]:
    """``argv`` with each ``flag=`` argument's value replaced by ``flags[flag]``."""
    replaced = []
    for arg in argv:
        name = arg.split("=", 1)[0]
        replaced.append(f"{name}={flags[name]}" if name in flags else arg)
    return replaced


def merge_run(part_dirs: list[Path], out: Path) -> dict:
    """Write the run that ``part_dirs`` (finished parts of one arm on consecutive seed ranges) make together into
    ``out``, which must not exist (:mod:`lerobot_sdn.reporting.merge`): ``eval_info.json``, the candidates when
    every part has them, the first part's candidate fan, and ``run_meta.json`` whose ``argv`` is the one
    lerobot-eval call the parts stand for, with each part's own metadata under ``parts`` (and under
    ``candidates_not_kept`` the parts that recorded candidates whose file is gone: parts restored from a commit,
    which keeps the small results and not the candidates). Returns the merged ``overall``. Parts that do not make
    one run raise ``ValueError`` (:class:`UnevenCandidatesError` when only some were evaluated recording their
    candidates)."""
    parts = [Part(str(folder), int(run_flag(folder, "--seed")), json.loads((folder / "eval_info.json").read_text()))
             for folder in part_dirs]  # a part's name is its folder
    metas = {folder: json.loads((folder / RUN_META).read_text()) for folder in part_dirs}
    recorded = [(folder / CANDIDATES_FILE).is_file() for folder in part_dirs]
    asked = [flag_value(metas[folder]["argv"], RECORD_FLAG) == "true" for folder in part_dirs]
    if any(recorded) and not all(recorded) and not all(asked):
        missing = [str(folder) for folder, has in zip(part_dirs, recorded) if not has]
        raise UnevenCandidatesError(f"{', '.join(missing)} recorded no {CANDIDATES_FILE} but the other parts did")
    info = merge_infos(parts)
    out.mkdir(parents=True)
    (out / "eval_info.json").write_text(json.dumps(info, indent=2) + "\n")
    if all(recorded):
        def lines_of(part: Part) -> Iterator[dict]:
            with open(Path(part.name) / CANDIDATES_FILE) as lines:
                yield from (json.loads(line) for line in lines)

        with open(out / CANDIDATES_FILE, "w") as merged:
            merged.writelines(json.dumps(line) + "\n" for line in merged_candidate_lines(parts, lines_of))
    if (part_dirs[0] / FAN_FILE).is_file():
        shutil.copy(part_dirs[0] / FAN_FILE, out / FAN_FILE)
    first = min(parts, key=lambda part: part.seed)
    meta = metas[Path(first.name)]
    argv = with_flags(meta["argv"], {"--seed": str(first.seed), "--output_dir": str(out),
                                     "--eval.n_episodes": str(info["overall"]["n_episodes"])})
    merged_meta = {**meta, "argv": argv, "wall_s": round(sum(m["wall_s"] for m in metas.values()), 1),
                   "parts": [{"folder": str(folder), **m} for folder, m in metas.items()]}
    if not all(recorded) and all(asked):
        merged_meta["candidates_not_kept"] = [str(folder) for folder, has in zip(part_dirs, recorded) if not has]
    (out / RUN_META).write_text(json.dumps(merged_meta, indent=2) + "\n")
    return info["overall"]
