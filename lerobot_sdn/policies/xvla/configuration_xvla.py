"""``--policy.type=xvla`` with ``--policy.sdn.*``."""

from dataclasses import dataclass

from lerobot.policies.xvla.configuration_xvla import XVLAConfig as LeRobotXVLAConfig

from lerobot_sdn.adapters.xvla import XVLACandidateSampler
from lerobot_sdn.core.capabilities import Capabilities, Capability
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot


@dataclass
class XVLAConfig(SDNConfigFields, LeRobotXVLAConfig):
    """lerobot's X-VLA configuration plus ``sdn``."""

    sdn_adapter = XVLACandidateSampler

    def sdn_capabilities(self) -> Capabilities:
        capabilities = super().sdn_capabilities()
        if self.use_proprio:
            return capabilities
        return capabilities.without(Capability.STATE, "this X-VLA has use_proprio=false")


take_over_registry_slot(XVLAConfig, "xvla")
