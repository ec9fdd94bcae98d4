"""lerobot's xvla processors, found here by lerobot's ``configuration_ -> processor_`` naming convention."""

from lerobot.policies.xvla.processor_xvla import make_xvla_pre_post_processors

__all__ = ["make_xvla_pre_post_processors"]
