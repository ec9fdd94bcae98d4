"""``lerobot-sdn-compare``: arms of one policy evaluated on the same seeds, in shards run as Ray tasks, merged
per arm and reported paired per seed.

    lerobot-sdn-compare --policy.path=CKPT --env.type=aloha_fast_sdn --env.task=AlohaTransferCube-v0 \\
        --policy.sdn.masking.source=simulator --arms=base,sdn,sdn:num_samples=24 \\
        --n_episodes=20 --seed=1000 --output_dir=outputs/compare [--workers=2 | --ray_address=HOST:PORT]

Every setting is checked before Ray starts: the command's own, the arms, and each arm's lerobot-eval flags as
lerobot parses them (an invalid one ends the command with one line naming the arm). Run again, the command
keeps the shards it finished and refuses those evaluated otherwise.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import sys

from lerobot_sdn.compare.arms import Arm
from lerobot_sdn.compare.config import CompareConfig, parse_command_line
from lerobot_sdn.compare.engine import run_shards
from lerobot_sdn.compare.evaluate import command_line, write_finished
from lerobot_sdn.compare.report import write_report
from lerobot_sdn.compare.shards import Shard, pending_shards, plan_shards, shard_argv
from lerobot_sdn.evaluation.parts import merge_run
from lerobot_sdn.plumbing.errors import SDNConfigError, find_config_error, reports_config_errors

LEROBOT_HELP = "see lerobot-eval --help"


def parsed_eval_config(argv: list[str]):  # -> lerobot.configs.eval.EvalPipelineConfig
    """lerobot-eval's config of ``argv`` (``lerobot-eval`` and its flags), parsed as lerobot-eval parses it;
    :class:`SDNConfigError` when it does not parse."""
    from lerobot.configs import parser
    from lerobot.configs.eval import EvalPipelineConfig

    def config_of(cfg):  # lerobot's parser reads the class off the annotation
        return cfg

    config_of.__annotations__ = {"cfg": EvalPipelineConfig}
    parsed = parser.wrap()(config_of)
    printed = io.StringIO()
    try:
        with command_line(argv), contextlib.redirect_stderr(printed):
            return parsed()
    except BaseException as error:  # lerobot's parser prints its error and exits
        found = find_config_error(error)
        if found is not None:
            raise found from None
        if not isinstance(error, SystemExit):
            raise
        lines = printed.getvalue().strip().splitlines() or [f"exited with status {error.code}"]
        raise SDNConfigError("lerobot-eval flags", lines[-1].removeprefix("lerobot-eval: error: "),
                             LEROBOT_HELP) from None


def check_arm(arm: Arm, lerobot_flags: list[str], config: CompareConfig) -> None:
    """Parse ``arm``'s lerobot-eval command as a shard would run it; an invalid setting names the arm."""
    argv = list(shard_argv(arm, lerobot_flags, config.seed, 1, config.output_dir / "check"))
    try:
        cfg = parsed_eval_config(argv)
    except SDNConfigError as error:
        if error.field == "lerobot-eval flags":
            raise
        raise SDNConfigError(f"--arms {arm.label}: {error.field}", error.problem, error.fix, error.source) from None
    device = str(getattr(cfg.policy, "device", None) or "cpu")
    if device.startswith("cuda") and config.gpus_per_shard == 0:
        raise SDNConfigError("--gpus_per_shard", f"is 0, so the shards get no GPU, but the policy runs on {device} "
                             f"(--policy.device, or the checkpoint's config)",
                             "give each shard a GPU share, e.g. --gpus_per_shard=0.5, or pass --policy.device=cpu")


def merge_arms(arms: list[Arm], shards: list[Shard], config: CompareConfig) -> None:
    """Each arm's shards merged into ``<output_dir>/<arm folder>`` (written anew from the shards)."""
    for arm in arms:
        out = config.output_dir / arm.folder
        shutil.rmtree(out, ignore_errors=True)
        merge_run([shard.folder for shard in shards if shard.arm == arm.label], out)


def compare(argv: list[str]) -> int:
    """Run the comparison that ``argv`` (the command's flags) describes; returns the exit status."""
    from lerobot.utils.import_utils import register_third_party_plugins
    from tqdm import tqdm

    register_third_party_plugins()  # other plugins' policy and env types parse too, as in lerobot-eval
    config, lerobot_flags = parse_command_line(argv)
    arms = config.arm_list
    for arm in arms:
        check_arm(arm, lerobot_flags, config)
    shards = plan_shards(config, lerobot_flags)
    pending = pending_shards(shards)
    kept = sum(shard.n_episodes for shard in shards if shard not in pending)
    print(f"{len(arms)} arms x {config.n_episodes} episodes in {len(shards)} shards ({len(shards) - len(pending)} "
          f"finished before) -> {config.output_dir}", flush=True)
    with tqdm(total=len(arms) * config.n_episodes, initial=kept, unit="episode", desc="episodes, all arms",
              dynamic_ncols=True) as bar:
        failures = run_shards(pending, config, on_finished=write_finished,
                              on_progress=lambda done: bar.update(kept + done - bar.n)) if pending else []
    if failures:
        for failure in failures:
            print(f"error: {failure.line()}", file=sys.stderr)
        print(f"error: the comparison is incomplete ({len(failures)} failures, named above); run the same command "
              "again to evaluate the shards left, the finished ones are kept", file=sys.stderr)
        return 1
    merge_arms(arms, shards, config)
    report = write_report(arms, config, argv, len(shards))
    print(report.read_text())
    print(f"report: {report} (and {report.with_suffix('.png').name} beside it)")
    return 0


@reports_config_errors
def main(argv: list[str] | None = None) -> int:
    """The console script."""
    import draccus

    import lerobot_sdn  # noqa: F401  (the plugin's policy, env types and lerobot-eval hooks)

    argv = sys.argv[1:] if argv is None else argv
    if "--help" in argv or "-h" in argv:
        print(__doc__)
        print("Every other flag is lerobot-eval's (--policy.*, --env.*: " + LEROBOT_HELP + ").\n")
        draccus.parse(CompareConfig, args=["--help"])
    return compare(argv)


def cli() -> None:
    sys.exit(main())

