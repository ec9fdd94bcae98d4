"""Selected Diffusion Noise for LeRobot flow-matching policies.

Importing the package (lerobot's CLIs do it through the ``lerobot_policy_sdn`` shim) registers the SDN-enabled
policy types and makes checkpoints' ``sdn_config.json`` load with them.
"""

import lerobot_sdn.envs  # noqa: F401 - registers --env.type=aloha_fast
import lerobot_sdn.robots  # noqa: F401 - registers --robot.type=sim_aloha
from lerobot_sdn.config import SDNConfig
from lerobot_sdn.envs.xvla_processors import install_xvla_env_processors
from lerobot_sdn.evaluation.lerobot_eval_hook import install_eval_metrics
from lerobot_sdn.masking import install_masking_hooks
from lerobot_sdn.persistence import install_sidecar_loading
from lerobot_sdn.policies import PI0Config, PI05Config, SmolVLAConfig

install_sidecar_loading()
install_masking_hooks()  # the object-masking step joins SDN policies' preprocessors at run time
install_eval_metrics(only_if_loaded=True)  # lerobot-eval's eval_info.json gains sdn_metrics
install_xvla_env_processors()  # X-VLA outside LIBERO gets its env's processors, not LIBERO's

__all__ = ["PI05Config", "PI0Config", "SDNConfig", "SmolVLAConfig"]
