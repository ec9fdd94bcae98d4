"""``--policy.type=pi05`` with ``--policy.sdn.*``."""

from dataclasses import dataclass

from lerobot.policies.pi05.configuration_pi05 import PI05Config as LeRobotPI05Config

from lerobot_sdn.adapters.paligemma import PI05CandidateSampler
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot


@dataclass
class PI05Config(SDNConfigFields, LeRobotPI05Config):
    """lerobot's PI05 configuration plus ``sdn``."""

    sdn_adapter = PI05CandidateSampler


take_over_registry_slot(PI05Config, "pi05")
