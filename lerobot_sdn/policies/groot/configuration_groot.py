"""``--policy.type=groot`` with ``--policy.sdn.*``."""

from dataclasses import dataclass
from typing import Any

from lerobot.policies.groot.configuration_groot import GrootConfig as LeRobotGrootConfig

from lerobot_sdn.adapters.groot import GrootCandidateSampler
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot
from lerobot_sdn.policies.groot.processor_groot import with_sdn_inputs


@dataclass
class GrootConfig(SDNConfigFields, LeRobotGrootConfig):
    """lerobot's GR00T N1.7 configuration plus ``sdn``."""

    sdn_adapter = GrootCandidateSampler

    def add_runtime_steps(self, preprocessor: Any) -> Any:
        """The masking step, and the step that keeps the raw cameras for the negative observations."""
        return with_sdn_inputs(super().add_runtime_steps(preprocessor), self)


take_over_registry_slot(GrootConfig, "groot")
