"""Selected Diffusion Noise for LeRobot flow-matching policies.

Importing the package (lerobot's CLIs do it through the ``lerobot_policy_sdn`` shim) registers the SDN-enabled
policy types, the plugin's env and robot types, and applies the plugin's patches of lerobot
(:mod:`lerobot_sdn.plumbing.integration`). It imports no simulator and no detector: those load when used.
"""

from lerobot_sdn.plumbing import integration

integration.check_lerobot_version()  # before any lerobot internal is touched

import lerobot_sdn.envs  # noqa: E402, F401 - registers --env.type=aloha_fast
import lerobot_sdn.masking  # noqa: E402, F401 - registers --env.type=aloha_sdn|aloha_fast_sdn, its step
import lerobot_sdn.robots  # noqa: E402, F401 - registers --robot.type=sim_aloha
from lerobot_sdn.core.config import SDNConfig  # noqa: E402
from lerobot_sdn.policies import PI0Config, PI05Config, SmolVLAConfig  # noqa: E402 - takes the registry slots

integration.install()

__all__ = ["PI05Config", "PI0Config", "SDNConfig", "SmolVLAConfig"]
