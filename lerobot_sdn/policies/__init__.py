"""lerobot policy types with SDN: importing this package takes over lerobot's registry slots."""

from lerobot_sdn.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot_sdn.policies.groot.configuration_groot import GrootConfig  # noqa: F401 - takes the groot slot
from lerobot_sdn.policies.pi0.configuration_pi0 import PI0Config
from lerobot_sdn.policies.pi05.configuration_pi05 import PI05Config
from lerobot_sdn.policies.smolvla.configuration_smolvla import SmolVLAConfig
from lerobot_sdn.policies.xvla.configuration_xvla import XVLAConfig  # noqa: F401 - takes the xvla slot

__all__ = ["DiffusionConfig", "PI0Config", "PI05Config", "SmolVLAConfig"]
