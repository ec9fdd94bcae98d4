"""lerobot's diffusion processors, found here by lerobot's ``configuration_ -> processor_`` naming convention."""

from lerobot.policies.diffusion.processor_diffusion import make_diffusion_pre_post_processors

__all__ = ["make_diffusion_pre_post_processors"]
