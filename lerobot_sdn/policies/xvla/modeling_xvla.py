"""X-VLA policy whose chunk sampler runs SDN when ``config.sdn.enable`` is set."""

import torch
from lerobot.policies.xvla.modeling_xvla import XVLAPolicy as LeRobotXVLAPolicy
from torch import Tensor

from lerobot_sdn.policies.common import SDNPolicyMixin
from lerobot_sdn.policies.xvla.configuration_xvla import XVLAConfig


class XVLAPolicy(SDNPolicyMixin, LeRobotXVLAPolicy):
    """lerobot's X-VLA; ``select_action`` and ``predict_action_chunk`` both sample through
    ``_get_action_chunk``, so SDN takes over there. lerobot's ``predict_action_chunk`` ignores ``noise``; with
    SDN on it is passed on as the candidates' noises ``(B, sdn.num_candidates, chunk_size, dim_action)``."""

    config_class = XVLAConfig
    name = "xvla"

    def _get_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        if not self.sdn_enabled:
            return super()._get_action_chunk(batch)
        return self.sdn_step(batch, noise).chunk

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        if not self.sdn_enabled:
            return super().predict_action_chunk(batch, noise)
        # lerobot's version also refills the observation queues, which X-VLA does not keep (its only queue
        # holds actions, which it leaves out)
        self.eval()
        return self._get_action_chunk(batch, noise)
