"""``--policy.type=smolvla`` with ``--policy.sdn.*``."""

from dataclasses import dataclass

from lerobot.policies.smolvla.configuration_smolvla import SmolVLAConfig as LeRobotSmolVLAConfig

from lerobot_sdn.adapters.smolvla import SmolVLACandidateSampler
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot


@dataclass
class SmolVLAConfig(SDNConfigFields, LeRobotSmolVLAConfig):
    """lerobot's SmolVLA configuration plus ``sdn``."""

    sdn_adapter = SmolVLACandidateSampler


take_over_registry_slot(SmolVLAConfig, "smolvla")
