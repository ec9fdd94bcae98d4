"""``lerobot-rollout`` that also writes SDN's per-step diagnostics beside the recorded dataset.

    python -m lerobot_sdn.recording.rollout <the flags of lerobot-rollout>

It takes exactly lerobot-rollout's flags and runs lerobot's own rollout context, inference engine and
recording strategy; the only addition is a listener on the policy that appends every SDN step to
``<dataset root>/sdn/steps.jsonl`` (see :mod:`lerobot_sdn.recording.steps`). Plain ``lerobot-rollout`` runs
SDN just the same, without the file.
"""

import logging

from lerobot.configs import parser
from lerobot.rollout import (
    EpisodicStrategyConfig,
    RolloutConfig,
    SentryStrategyConfig,
    build_rollout_context,
    create_strategy,
)
from lerobot.utils.import_utils import register_third_party_plugins
from lerobot.utils.process import ProcessSignalHandler
from lerobot.utils.utils import init_logging
from lerobot.utils.visualization_utils import init_visualization, shutdown_visualization

from lerobot_sdn.plumbing.errors import SDNConfigError, reports_config_errors
from lerobot_sdn.recording.recorder import record_sdn_steps

logger = logging.getLogger("lerobot_sdn")

RECORDING_STRATEGIES = (EpisodicStrategyConfig, SentryStrategyConfig)
"""Strategies that add every executed frame to the dataset as it runs, so a step's frame index is exact."""


def check_recordable(cfg: RolloutConfig) -> None:
    """Refuse, before any hardware is touched, a run whose SDN steps could not be tied to dataset frames, and
    ``record_candidates``, which only lerobot-eval reads."""
    if not isinstance(cfg.strategy, RECORDING_STRATEGIES):
        raise SDNConfigError("strategy.type", f"--strategy.type={cfg.strategy.type} records no frame index that "
                             "SDN steps could be tied to", "record with --strategy.type=episodic or sentry, which "
                             "record every executed frame")
    sdn = getattr(cfg.policy, "sdn", None)
    if sdn is None or not sdn.enable:
        raise SDNConfigError("sdn.enable", "SDN steps are recorded only when SDN runs",
                             "add --policy.sdn.enable=true")
    if sdn.record_candidates:
        raise SDNConfigError("sdn.record_candidates", "only lerobot-eval writes sdn_candidates.jsonl; this command "
                             "records every step in <dataset root>/sdn/steps.jsonl",
                             "drop --policy.sdn.record_candidates")


@parser.wrap()
def rollout(cfg: RolloutConfig) -> None:
    """lerobot's rollout with the SDN step recorder attached to the policy."""
    init_logging()
    check_recordable(cfg)
    if cfg.display_data:
        init_visualization(cfg.display_mode, session_name="rollout", ip=cfg.display_ip, port=cfg.display_port)
    shutdown_event = ProcessSignalHandler(use_threads=True, display_pid=False).shutdown_event
    ctx = build_rollout_context(cfg, shutdown_event)
    recorder = record_sdn_steps(ctx.policy.policy, ctx.data.dataset)
    logger.info("recording SDN steps to %s", recorder.path)
    strategy = create_strategy(cfg.strategy)
    try:
        strategy.setup(ctx)
        strategy.run(ctx)
    except KeyboardInterrupt:
        logger.info("interrupted by the user")
    finally:
        strategy.teardown(ctx)
        recorder.close()
        if cfg.display_data:
            shutdown_visualization(cfg.display_mode)


@reports_config_errors
def main() -> None:
    """Console entry point (import the plugins, as lerobot's CLIs do, then run)."""
    register_third_party_plugins()
    rollout()


if __name__ == "__main__":
    main()
