"""Adapters for lerobot's PaliGemma-based policies, PI0 and PI05.

Both run SigLIP + Gemma over ``[images, language]`` once into a KV cache and then a Gemma action expert per
Euler step; they differ in that PI0 feeds the state to the expert and PI05 has it in the prompt.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.common.vla_utils import make_att_2d_masks, prepare_attention_masks_4d
from lerobot.utils.constants import ACTION, OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS
from torch import Tensor, nn

from lerobot_sdn.adapters.base import LeRobotFlowMatchingSampler, Prefix
from lerobot_sdn.core.capabilities import Capabilities, Capability


def _prefill(model: Any, prefix_embs: Tensor, pad_masks: Tensor, att_masks: Tensor) -> Any:
    """KV cache of the PaliGemma prefix, computed as lerobot's ``sample_actions`` does before its Euler loop."""
    att_4d = prepare_attention_masks_4d(make_att_2d_masks(pad_masks, att_masks))
    position_ids = torch.cumsum(pad_masks, dim=1) - 1
    model.paligemma_with_expert.paligemma.model.language_model.config._attn_implementation = "eager"  # noqa: SLF001
    _, past_key_values = model.paligemma_with_expert.forward(
        attention_mask=att_4d,
        position_ids=position_ids,
        past_key_values=None,
        inputs_embeds=[prefix_embs, None],
        use_cache=True,
    )
    return past_key_values


class PaliGemmaCandidateSampler(LeRobotFlowMatchingSampler):
    """Shared by PI0 and PI05: prefix over images and tokens, velocity from the model's ``denoise_step``."""

    passes_state: bool = False
    """Whether the action expert takes the state as an argument (PI0) rather than reading it from the prompt."""

    @property
    def num_steps(self) -> int:
        return self.policy.config.num_inference_steps

    def encode(self, batch: dict[str, Any]) -> Prefix:
        model = self.policy.model
        images, img_masks = self.policy._preprocess_images(batch)  # noqa: SLF001
        embs, pad_masks, att_masks = model.embed_prefix(
            images, img_masks, batch[OBS_LANGUAGE_TOKENS], batch[OBS_LANGUAGE_ATTENTION_MASK]
        )
        tensors = {"prefix_pad_masks": pad_masks, "past_key_values": _prefill(model, embs, pad_masks, att_masks)}
        if self.passes_state:
            tensors["state"] = self.policy.prepare_state(batch)
        return Prefix(tensors, pad_masks.shape[0])

    def decode(self, x: Tensor) -> Tensor:
        return x[..., : self.policy.config.output_features[ACTION].shape[0]]

    def expert_layers(self) -> nn.ModuleList:
        """The Gemma action expert's decoder layers, which the WNG and ACG branches hook into."""
        return self.policy.model.paligemma_with_expert.gemma_expert.model.layers


class PI0CandidateSampler(PaliGemmaCandidateSampler):
    """PI0: the padded state goes to the action expert with every denoising step."""

    passes_state = True
    capabilities = Capabilities("pi0", frozenset(Capability))


class PI05CandidateSampler(PaliGemmaCandidateSampler):
    """PI05: the discretised state is part of the prompt, so the prefix alone conditions the expert."""

    capabilities = Capabilities(
        "pi05", frozenset({Capability.IMAGES, Capability.EULER_VELOCITY, Capability.EXPERT_LAYERS}), {
            Capability.INSTRUCTION: "PI05 tokenises the state into the same prompt as the instruction, so hiding "
            "the instruction would hide the state too",
            Capability.STATE: "PI05 reads the state only as prompt tokens, written before the policy sees the batch",
        })
