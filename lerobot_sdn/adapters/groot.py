"""Adapter for lerobot's GR00T N1.7: Qwen3-VL backbone and state encoder once, then the action head's flow.

GR00T differs from the PaliGemma/SmolVLA policies in two ways that shape this adapter:

* Its preprocessor packs and VLM-encodes the cameras and the instruction, and drops the raw images, so the
  policy batch cannot be corrupted the way the other policies' batches are. With SDN on, the plugin's GR00T
  preprocessor keeps the raw cameras and a handle on lerobot's own pack and encode steps
  (``GrootSDNInputs``); :func:`sdn_observation` lays them out as the observation the project's corruptions act
  on (float cameras in [0, 1] with their masks, the normalised state, the instruction), and
  :meth:`GrootCandidateSampler.encode` runs lerobot's encoding on every row, real and negative, in one pass.
* Its action head integrates t from 0 (noise) to 1 (data) in ``num_inference_timesteps`` steps of discretised
  time, with its own RTC (previous actions written into the start of the noise, velocity damped on the frozen
  steps). The adapter therefore brings its own loop
  (:class:`~lerobot_sdn.adapters.base.SelfIntegratingSampler`), the same arithmetic as
  ``GR00TN17ActionHead.get_action_with_features``, with the initial noise given.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from lerobot.policies.groot.configuration_groot import infer_groot_n1_7_action_horizon
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_LANGUAGE_ATTENTION_MASK, OBS_STATE
from torch import Tensor

from lerobot_sdn.adapters.base import Prefix
from lerobot_sdn.core.capabilities import Capabilities, Capability
from lerobot_sdn.masking.keys import MASKS_PREFIX

SDN_GROOT_INPUTS = "sdn_groot_inputs"
"""Key of :class:`GrootSDNInputs` in the GR00T policy batch, written by the plugin's GR00T preprocessor."""

TASKS = "task"
"""The instruction strings, one per environment, as lerobot's batches carry them."""

ENCODER = "sdn_groot_encoder"
"""Key of the :data:`ObservationEncoder` in the SDN observation (kept once when observations are stacked)."""

ObservationEncoder = Callable[[dict[str, Tensor], list[str]], dict[str, Tensor]]
"""``(cameras, instructions) -> VLM inputs`` (``input_ids``, ``attention_mask``, ``pixel_values``, ...)."""


@dataclass
class GrootSDNInputs:
    """What GR00T's SDN needs beside lerobot's packed inputs; the preprocessor puts it in the batch.

    Attributes:
        cameras: ``observation.images.<camera>`` float ``(B, 3, H, W)`` in [0, 1], as lerobot's batch step
            left them.
        encoder: lerobot's pack and VLM-encode steps of the same preprocessor, as one function.
    """

    cameras: dict[str, Tensor]
    encoder: ObservationEncoder


def sdn_observation(batch: dict[str, Any]) -> dict[str, Any]:
    """The observation SDN corrupts and :class:`GrootCandidateSampler` encodes, from a GR00T policy batch.

    Cameras and their ``observation.sdn_masks.*`` are the project's usual keys. ``observation.state`` is the
    state the model reads (lerobot's min-max normalised, zero-padded ``state``), so zeroing it zeroes the
    normalised state. GR00T reads its instruction as one text span of the VLM prompt:
    ``observation.language.attention_mask`` has one entry per environment, 1 while the instruction is shown.
    """
    inputs = batch.get(SDN_GROOT_INPUTS)
    if not isinstance(inputs, GrootSDNInputs):
        raise KeyError(
            f"SDN on GR00T needs {SDN_GROOT_INPUTS!r} in the batch: lerobot's GR00T preprocessor drops the "
            "raw cameras, and the plugin's keeps them only when it is built for inference with "
            "sdn.enable=true (build the processors after enabling SDN, through lerobot's "
            "make_pre_post_processors)"
        )
    state = batch["state"]
    rows = state.shape[0]
    tasks = batch.get(TASKS)
    if tasks is None:
        tasks = [""] * rows
    elif isinstance(tasks, str):
        tasks = [tasks] * rows
    return {
        OBS_STATE: state,  # first: SDN draws its noise on the device of the observation's first tensor
        OBS_LANGUAGE_ATTENTION_MASK: torch.ones(rows, 1, dtype=torch.long, device=state.device),
        "embodiment_id": batch["embodiment_id"],
        **inputs.cameras,
        **{key: value for key, value in batch.items() if key.startswith(MASKS_PREFIX)},
        TASKS: list(tasks),
        ENCODER: inputs.encoder,
    }


class GrootCandidateSampler:
    """GR00T N1.7 seen as ``noise -> chunk``; the noise covers the action head's whole horizon and width."""

    capabilities = Capabilities("groot", frozenset({Capability.IMAGES, Capability.INSTRUCTION, Capability.STATE}), {
        Capability.EULER_VELOCITY: "GR00T integrates its flow with its own loop over discretised time steps",
        Capability.EXPERT_LAYERS: "GR00T's DiT blocks are not hooked by the plugin",
    })

    def __init__(self, policy: Any) -> None:
        self.policy = policy

    @property
    def head(self) -> Any:
        return self.policy._groot_model.action_head  # noqa: SLF001

    @property
    def chunk_size(self) -> int:
        return self.head.action_horizon

    @property
    def noise_dim(self) -> int:
        return self.head.action_dim

    @property
    def num_steps(self) -> int:
        return self.head.num_inference_timesteps

    @property
    def candidate_length(self) -> int:
        """Steps of a candidate: the head's horizon cut as lerobot cuts it, but not to ``n_action_steps``."""
        config = self.policy.config
        lengths = [self.chunk_size, config.chunk_size]
        checkpoint = infer_groot_n1_7_action_horizon(config.base_model_path, config.embodiment_tag)
        if checkpoint is not None:
            lengths.append(checkpoint)
        return min(lengths)

    def _autocast(self) -> contextlib.AbstractContextManager:
        device = self.policy._groot_model.device  # noqa: SLF001
        enabled = self.policy.config.use_bf16
        return torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=enabled)

    def encode(self, batch: dict[str, Any]) -> Prefix:
        if self.candidate_length != self.policy.config.chunk_size:
            raise ValueError(f"sdn: GR00T predicts {self.candidate_length} steps but policy.chunk_size is "
                             f"{self.policy.config.chunk_size}; SDN scores chunk_size steps, so set "
                             f"--policy.chunk_size={self.candidate_length}")
        shown = batch[OBS_LANGUAGE_ATTENTION_MASK].bool().any(dim=-1).tolist()
        instructions = [task if visible else "" for task, visible in zip(batch[TASKS], shown, strict=True)]
        cameras = {key: value for key, value in batch.items() if key.startswith(f"{OBS_IMAGES}.")}
        inputs = {**batch[ENCODER](cameras, instructions), "state": batch[OBS_STATE],
                  "embodiment_id": batch["embodiment_id"]}
        model = self.policy._groot_model  # noqa: SLF001
        with self._autocast():
            backbone_inputs, action_inputs = model.prepare_input(inputs)
            backbone_output = model.backbone(backbone_inputs)
            features = self.head._encode_features(backbone_output, action_inputs)  # noqa: SLF001
        tensors = {
            "backbone_features": features.backbone_features,
            "state_features": features.state_features,
            "embodiment_id": action_inputs.embodiment_id,
            "image_mask": backbone_output.image_mask,
            "backbone_attention_mask": backbone_output.backbone_attention_mask,
        }
        return Prefix(tensors, features.backbone_features.shape[0])

    def velocity(self, prefix: Prefix, x_t: Tensor, t: Tensor) -> Tensor:
        """The head's prediction for chunks ``x_t`` at GR00T's discretised times ``t`` ``(rows,)``."""
        head, p = self.head, prefix.tensors
        action_features = head.action_encoder(x_t, t, p["embodiment_id"])
        if head.config.add_pos_embed:
            positions = torch.arange(action_features.shape[1], dtype=torch.long, device=x_t.device)
            action_features = action_features + head.position_embedding(positions).unsqueeze(0)
        tokens = torch.cat((p["state_features"], action_features), dim=1)
        inputs = {"hidden_states": tokens, "encoder_hidden_states": p["backbone_features"], "timestep": t}
        if head.config.use_alternate_vl_dit:
            inputs |= {"image_mask": p["image_mask"], "backbone_attention_mask": p["backbone_attention_mask"]}
        output = head.model(**inputs)
        return head.action_decoder(output, p["embodiment_id"])[:, -head.action_horizon :]

    def integrate(
        self,
        prefix: Prefix,
        noise: Tensor,
        *,
        inference_delay: int | None,
        prev_chunk_left_over: Tensor | None,
        execution_horizon: int | None,
    ) -> Tensor:
        if execution_horizon is not None:
            raise ValueError("GR00T takes its RTC execution horizon from policy.config.rtc_config, not per "
                             "call")
        head = self.head
        features = prefix.tensors["backbone_features"]
        x = noise.to(device=features.device, dtype=features.dtype)
        strength = torch.ones_like(x)
        if prev_chunk_left_over is not None:
            x, strength = self._rtc_start(x, strength, inference_delay, prev_chunk_left_over)
        dt = 1.0 / self.num_steps
        with self._autocast():
            for step in range(self.num_steps):
                bucket = int(step / float(self.num_steps) * head.num_timestep_buckets)
                t = torch.full((x.shape[0],), bucket, device=x.device)
                x = x + dt * self.velocity(prefix, x, t) * strength
        return x

    def _rtc_start(self, x: Tensor, strength: Tensor, inference_delay: int | None,
                   prev_chunk_left_over: Tensor) -> tuple[Tensor, Tensor]:
        """GR00T's native RTC: the leftover overwrites the overlapping start of the noise, whose velocity is
        zero on the frozen steps and ramps up over the rest of the overlap (lerobot's options, schedule)."""
        # lerobot reads only the rows, device and dtype of the (float32) packed state here
        rows = {"state": torch.empty(x.shape[0], 0, device=x.device)}
        inputs, options = self.policy._prepare_n1_7_rtc_inputs(  # noqa: SLF001
            rows, inference_delay=inference_delay, prev_chunk_left_over=prev_chunk_left_over)
        if options is None:
            return x, strength
        horizon, overlap = options["action_horizon"], options["rtc_overlap_steps"]
        frozen = options["rtc_frozen_steps"]
        x = x.clone()
        x[:, :overlap] = inputs["action"][:, horizon - overlap : horizon].to(x.dtype)
        strength[:, :frozen] = 0.0
        t = torch.linspace(0.0, 1.0, overlap - frozen + 2, device=x.device)
        ramp = 1 - torch.exp(-options["rtc_ramp_rate"] * t)
        ramp = ramp / ramp[-1].clamp_min(1e-8)
        strength[:, frozen:overlap] = ramp[1:-1][None, :, None]
        return x, strength

    def decode(self, x: Tensor) -> Tensor:
        return x[:, : self.candidate_length, : self.policy.config.output_features[ACTION].shape[0]]
