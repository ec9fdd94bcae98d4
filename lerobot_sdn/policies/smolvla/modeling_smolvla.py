"""SmolVLA policy whose chunk sampler runs SDN when ``config.sdn.enable`` is set."""

from typing import Any

from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy as LeRobotSmolVLAPolicy
from torch import Tensor

from lerobot_sdn.policies.common import SDNPolicyMixin
from lerobot_sdn.policies.smolvla.configuration_smolvla import SmolVLAConfig


class SmolVLAPolicy(SDNPolicyMixin, LeRobotSmolVLAPolicy):
    """lerobot's SmolVLA; both ``select_action`` and ``predict_action_chunk`` go through ``_get_action_chunk``,
    after SmolVLA's own batch preparation, so SDN takes over there."""

    config_class = SmolVLAConfig
    name = "smolvla"

    def _get_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None, **kwargs: Any) -> Tensor:
        if not self.sdn_enabled:
            return super()._get_action_chunk(batch, noise, **kwargs)
        return self.sdn_step(batch, noise, **kwargs).chunk
