"""``--policy.type=diffusion`` with ``--policy.sdn.*``."""

from dataclasses import dataclass

from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig as LeRobotDiffusionConfig

from lerobot_sdn.adapters.diffusion import DiffusionCandidateSampler
from lerobot_sdn.policies.common import SDNConfigFields, take_over_registry_slot


@dataclass
class DiffusionConfig(SDNConfigFields, LeRobotDiffusionConfig):
    """lerobot's Diffusion Policy configuration plus ``sdn``."""

    sdn_adapter = DiffusionCandidateSampler

    @property
    def resizes_images(self) -> bool:
        """Only with ``resize_shape``; otherwise the crop (``crop_shape``) and the encoder see the camera's pixels
        as they come, and another camera size shows them another part of the scene, or fails in the encoder."""
        return self.resize_shape is not None

    @property
    def sdn_candidate_length(self) -> int:
        """The predicted horizon from the current step on: it starts ``n_obs_steps - 1`` steps in the past."""
        return self.horizon - self.n_obs_steps + 1


take_over_registry_slot(DiffusionConfig, "diffusion")
