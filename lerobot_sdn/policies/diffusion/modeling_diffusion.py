"""Diffusion Policy whose ``predict_action_chunk`` runs SDN when ``config.sdn.enable`` is set."""

from collections import deque
from typing import Any

import torch
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy as LeRobotDiffusionPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE
from torch import Tensor

from lerobot_sdn.adapters.diffusion import with_history
from lerobot_sdn.masking.keys import MASKS_MISSING_KEY, mask_key
from lerobot_sdn.policies.common import SDNPolicyMixin
from lerobot_sdn.policies.diffusion.configuration_diffusion import DiffusionConfig


class DiffusionPolicy(SDNPolicyMixin, LeRobotDiffusionPolicy):
    """lerobot's Diffusion Policy; ``select_action`` fills its queue from ``predict_action_chunk``.

    With SDN on, the object masks of every observed frame are queued beside lerobot's image and state queues,
    so the negative observation masks each frame of the history with its own mask.
    """

    config_class = DiffusionConfig
    name = "diffusion"

    @property
    def _mask_keys(self) -> list[str]:
        return [mask_key(key) for key in self.config.image_features]

    def reset(self) -> None:
        super().reset()
        if self.sdn_enabled:
            for key in (*self._mask_keys, MASKS_MISSING_KEY):
                self._queues[key] = deque(maxlen=self.config.n_obs_steps)

    def _sdn_observation(self, batch: dict[str, Any]) -> dict[str, Any]:
        """The observation history as SDN corrupts and encodes it: per-camera ``(B, n_obs_steps, 3, H, W)``."""
        if not any(len(queue) for queue in self._queues.values()):
            frame_ndims = {OBS_STATE: 2, OBS_ENV_STATE: 2, **{key: 4 for key in self.config.image_features},
                           **{key: 4 for key in self._mask_keys}}
            return with_history(batch, frame_ndims, self.config.n_obs_steps)
        observation = {key: torch.stack(list(queue), dim=1) for key, queue in self._queues.items()
                       if key not in (ACTION, OBS_IMAGES) and len(queue)}
        if OBS_IMAGES in self._queues:
            stacked = torch.stack(list(self._queues[OBS_IMAGES]), dim=1)  # (B, n_obs_steps, cameras, 3, H, W)
            observation |= {key: stacked[:, :, i] for i, key in enumerate(self.config.image_features)}
        if MASKS_MISSING_KEY in observation:
            observation[MASKS_MISSING_KEY] = observation[MASKS_MISSING_KEY].any(dim=1)  # a frame went unmasked
        return observation

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], noise: Tensor | None = None) -> Tensor:
        if not self.sdn_enabled:
            return super().predict_action_chunk(batch, noise=noise)
        self.eval()
        return self.sdn_step(self._sdn_observation(batch), noise).chunk[:, : self.config.n_action_steps]
