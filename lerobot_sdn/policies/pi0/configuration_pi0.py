"""``--policy.type=pi0`` with ``--policy.sdn.*``."""

from dataclasses import dataclass

from lerobot.policies.pi0.configuration_pi0 import PI0Config as LeRobotPI0Config

from lerobot_sdn.adapters.paligemma import PI0CandidateSampler
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot


@dataclass
class PI0Config(SDNConfigFields, LeRobotPI0Config):
    """lerobot's PI0 configuration plus ``sdn``."""

    sdn_adapter = PI0CandidateSampler


take_over_registry_slot(PI0Config, "pi0")
