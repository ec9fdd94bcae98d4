"""Adapter for lerobot's X-VLA: the Florence-2 encoder once, then X-VLA's own flow loop over its transformer.

X-VLA differs from the other flow-matching VLAs in three ways that shape this adapter:

* ``XVLAModel.generate_actions`` draws its noise itself and integrates with its own loop: ``t`` runs from 1
  down to ``1 / steps``, the action transformer predicts the clean chunk, and its next input is interpolated
  afresh between the initial noise and that prediction. The adapter brings that loop
  (:class:`~lerobot_sdn.adapters.base.SelfIntegratingSampler`), started from given noises, with lerobot's
  modules doing every model computation.
* Its Florence-2 encoder attends to every token position (``forward_vlm`` builds an all-ones attention
  mask and never reads the preprocessor's), so a token cannot be hidden from attention, only replaced. A
  token whose ``observation.language.attention_mask`` entry is 0 is read as the padding token, which is what
  X-VLA sees at every padded position anyway: on lerobot's own batch nothing changes, and the text
  corruption's all-zero mask turns the instruction into padding.
* Its preprocessor ImageNet-normalises the cameras before the policy sees them, so the mask corruption's zero
  fill is zero in that space: object pixels take the ImageNet mean colour.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.utils.constants import OBS_LANGUAGE_ATTENTION_MASK, OBS_LANGUAGE_TOKENS
from torch import Tensor

from lerobot_sdn.adapters.base import Prefix, refuse_rtc
from lerobot_sdn.core.capabilities import Capabilities, Capability


def hidden_tokens_as_padding(batch: dict[str, Any], pad_token_id: int) -> dict[str, Any]:
    """``batch`` whose instruction tokens are ``pad_token_id`` wherever the attention mask hides them.

    A row with visible tokens must already hold ``pad_token_id`` where it is hidden (lerobot's tokenizer pads
    that way), else the tokenizer and the model disagree on padding and X-VLA would read something else than
    lerobot feeds it.
    """
    if OBS_LANGUAGE_ATTENTION_MASK not in batch:
        return batch
    tokens, shown = batch[OBS_LANGUAGE_TOKENS], batch[OBS_LANGUAGE_ATTENTION_MASK].bool()
    padded = tokens[~shown & shown.any(dim=-1, keepdim=True)]
    if (padded != pad_token_id).any():
        raise ValueError(
            f"{OBS_LANGUAGE_TOKENS} pads with ids {sorted(set(padded.tolist()) - {pad_token_id})} where "
            f"X-VLA's Florence-2 text config has pad_token_id={pad_token_id}: policy.tokenizer_name and "
            "policy.florence_config must agree on the padding token"
        )
    return {**batch, OBS_LANGUAGE_TOKENS: tokens.masked_fill(~shown, pad_token_id)}


class XVLACandidateSampler:
    """lerobot's X-VLA seen as ``noise -> chunk``; the noise covers the chunk at the model's action width."""

    capabilities = Capabilities("xvla", frozenset({Capability.IMAGES, Capability.INSTRUCTION, Capability.STATE}), {
        Capability.EULER_VELOCITY: "X-VLA integrates with its own loop over the transformer's clean-chunk "
        "predictions",
        Capability.EXPERT_LAYERS: "X-VLA has no PaliGemma action expert whose layers or attention mask could be "
        "changed",
    })

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    @property
    def model(self) -> Any:
        return self.policy.model

    @property
    def chunk_size(self) -> int:
        return self.model.chunk_size

    @property
    def noise_dim(self) -> int:
        return self.model.dim_action

    @property
    def num_steps(self) -> int:
        return max(1, int(self.policy.config.num_denoising_steps))  # as generate_actions reads it

    def encode(self, batch: dict[str, Any]) -> Prefix:
        """Florence-2 over the cameras and the instruction, plus what the transformer reads beside them."""
        batch = hidden_tokens_as_padding(batch, self.model.vlm.config.text_config.pad_token_id)
        inputs = self.policy._build_model_inputs(batch)  # noqa: SLF001
        dtype = self.model._get_target_dtype()  # noqa: SLF001
        features = self.model.forward_vlm(inputs["input_ids"], inputs["image_input"].to(dtype),
                                          inputs["image_mask"])
        tensors = {**features, "domain_id": inputs["domain_id"], "proprio": inputs["proprio"].to(dtype)}
        return Prefix(tensors, inputs["input_ids"].shape[0])

    def clean_chunk(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        """The transformer's prediction of the clean chunk from noisy chunks ``x_t`` at times ``t``."""
        p = prefix.tensors
        proprio, x_t = self.model.action_space.preprocess(p["proprio"], x_t)
        return self.model.transformer(domain_id=p["domain_id"], vlm_features=p["vlm_features"],
                                      aux_visual_inputs=p["aux_visual_inputs"], action_with_noise=x_t,
                                      proprio=proprio, t=t)

    def integrate(
        self,
        prefix: Prefix,
        noise: Tensor,
        *,
        inference_delay: int | None,
        prev_chunk_left_over: Tensor | None,
        execution_horizon: int | None,
    ) -> Tensor:
        refuse_rtc("X-VLA", inference_delay, prev_chunk_left_over, execution_horizon)
        proprio = prefix.tensors["proprio"]
        x1 = noise.to(device=proprio.device, dtype=proprio.dtype)
        chunk = torch.zeros_like(x1)
        for i in range(self.num_steps, 0, -1):
            t = torch.full(x1.shape[:1], i / self.num_steps, device=x1.device, dtype=x1.dtype)
            chunk = self.clean_chunk(prefix, x1 * t.view(-1, 1, 1) + chunk * (1 - t).view(-1, 1, 1), t)
        return chunk

    def decode(self, x: Tensor) -> Tensor:
        """The action space's output transform (for ``auto``: the real action dims)."""
        return self.model.action_space.postprocess(x)
