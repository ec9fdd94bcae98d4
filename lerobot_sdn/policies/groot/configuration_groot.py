"""``--policy.type=groot`` with ``--policy.sdn.*``."""

from dataclasses import dataclass
from typing import Any, ClassVar

from lerobot.policies.groot.configuration_groot import GrootConfig as LeRobotGrootConfig

from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot
from lerobot_sdn.policies.groot.processor_groot import with_sdn_inputs

_OWN_LOOP = ("the guided sampler runs lerobot's Euler loop over a velocity, and GR00T integrates its flow with "
             "its own loop over discretised time steps; use sdn, pcd or best_of_n_random")


@dataclass
class GrootConfig(SDNConfigFields, LeRobotGrootConfig):
    """lerobot's GR00T N1.7 configuration plus ``sdn``."""

    unsupported_methods: ClassVar[dict[str, str]] = {"cfg": _OWN_LOOP, "wng": _OWN_LOOP, "acg": _OWN_LOOP}

    def add_runtime_steps(self, preprocessor: Any) -> Any:
        """The masking step, and the step that keeps the raw cameras for the negative observations."""
        return with_sdn_inputs(super().add_runtime_steps(preprocessor), self)


take_over_registry_slot(GrootConfig, "groot")
