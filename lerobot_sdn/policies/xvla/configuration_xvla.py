"""``--policy.type=xvla`` with ``--policy.sdn.*``."""

from dataclasses import dataclass
from typing import ClassVar

from lerobot.policies.xvla.configuration_xvla import XVLAConfig as LeRobotXVLAConfig

from lerobot_sdn.errors import SDNConfigError
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot

_OWN_LOOP = ("the guided sampler runs lerobot's Euler loop over a velocity, and X-VLA integrates with its "
             "own loop over the transformer's clean-chunk predictions")
_USE_INSTEAD = "; use sdn, pcd or best_of_n_random"


@dataclass
class XVLAConfig(SDNConfigFields, LeRobotXVLAConfig):
    """lerobot's X-VLA configuration plus ``sdn``."""

    unsupported_methods: ClassVar[dict[str, str]] = {
        "cfg": _OWN_LOOP + _USE_INSTEAD,
        "wng": _OWN_LOOP + ", and WNG hooks the PaliGemma action expert's layers" + _USE_INSTEAD,
        "acg": _OWN_LOOP + ", and ACG rewires the PaliGemma action expert's attention mask (X-VLA's "
        "attention takes none)" + _USE_INSTEAD,
    }

    def check_sdn(self) -> None:
        super().check_sdn()
        if self.sdn.corruption == "state" and not self.use_proprio:
            raise SDNConfigError("sdn.corruption", "'state' needs a policy that reads the state, and this X-VLA "
                                 "has use_proprio=false", "use --policy.sdn.corruption=mask or text")


take_over_registry_slot(XVLAConfig, "xvla")
