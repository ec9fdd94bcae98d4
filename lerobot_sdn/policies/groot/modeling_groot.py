"""GR00T N1.7 policy whose ``predict_action_chunk`` runs SDN when ``config.sdn.enable`` is set."""

from typing import Any

import torch
from lerobot.policies.groot.modeling_groot import GrootPolicy as LeRobotGrootPolicy
from torch import Tensor

from lerobot_sdn.adapters.groot import sdn_observation
from lerobot_sdn.policies.common import SDNChunkPolicyMixin
from lerobot_sdn.policies.groot.configuration_groot import GrootConfig
from lerobot_sdn.policies.groot.model_card import sdn_model_card_section


class GrootPolicy(SDNChunkPolicyMixin, LeRobotGrootPolicy):
    """lerobot's GR00T; ``select_action`` fills its queue from ``predict_action_chunk``, so both get SDN.

    SDN runs on the observation that :func:`~lerobot_sdn.adapters.groot.sdn_observation` lays out, scores
    whole candidate chunks (``chunk_size`` steps) and returns the chosen one cut to the steps lerobot's GR00T
    returns (at most ``n_action_steps``).
    """

    config_class = GrootConfig
    name = "groot"

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        if not self.sdn_enabled:
            return super().predict_action_chunk(batch, **kwargs)
        self.eval()
        chunk = self.sdn_step(sdn_observation(batch), **kwargs).chunk
        return chunk[:, : self._resolve_prediction_horizon(chunk)]

    def generate_model_card(self, *args: Any, **kwargs: Any) -> Any:
        """lerobot's model card, with a section on the SDN settings that ``push_model_to_hub`` uploads."""
        card = super().generate_model_card(*args, **kwargs)
        sdn = getattr(self.config, "sdn", None)
        if sdn is not None:
            card.text += sdn_model_card_section(sdn, self.config.repo_id)
        return card
