"""Adapter for lerobot's SmolVLA: SmolVLM prefix (images, language, state) once, expert per Euler step."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.common.vla_utils import make_att_2d_masks
from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS
from torch import Tensor

from lerobot_sdn.adapters.base import LeRobotFlowMatchingSampler, Prefix
from lerobot_sdn.core.capabilities import Capabilities, Capability


class SmolVLACandidateSampler(LeRobotFlowMatchingSampler):
    """SmolVLA seen as ``noise -> chunk``; the state is a prefix token, so only the cache is carried."""

    capabilities = Capabilities(
        "smolvla", frozenset(Capability) - {Capability.EXPERT_LAYERS},
        {Capability.EXPERT_LAYERS: "SmolVLA computes its expert layers inline, not as modules hooks can change"})

    @property
    def num_steps(self) -> int:
        return self.policy.config.num_steps

    def encode(self, batch: dict[str, Any]) -> Prefix:
        model = self.policy.model
        images, img_masks = self.policy.prepare_images(batch)
        state = self.policy.prepare_state(batch)
        embs, pad_masks, att_masks = model.embed_prefix(
            images, img_masks, batch[OBS_LANGUAGE_TOKENS], batch[OBS_LANGUAGE_ATTENTION_MASK], state=state
        )
        _, past_key_values = model.vlm_with_expert.forward(
            attention_mask=make_att_2d_masks(pad_masks, att_masks),
            position_ids=torch.cumsum(pad_masks, dim=1) - 1,
            past_key_values=None,
            inputs_embeds=[embs, None],
            use_cache=self.policy.config.use_cache,
        )
        return Prefix({"prefix_pad_masks": pad_masks, "past_key_values": past_key_values}, pad_masks.shape[0])

    def decode(self, x: Tensor) -> Tensor:
        actions = x[..., : self.policy.config.action_feature.shape[0]]
        if self.policy.config.adapt_to_pi_aloha:
            actions = self.policy._pi_aloha_encode_actions(actions)  # noqa: SLF001
        return actions
