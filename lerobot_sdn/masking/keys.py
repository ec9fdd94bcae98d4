"""Batch keys through which masks travel from the environment to the masking step and on to the policy."""

from __future__ import annotations

from lerobot.utils.constants import OBS_IMAGES, OBS_STR

MASKS_PREFIX = f"{OBS_STR}.sdn_masks"
"""``observation.sdn_masks.<camera>``: final (B, 1, H, W) float masks in {0, 1}, 1 = zero-fill that pixel."""

MASKS_MISSING_KEY = f"{OBS_STR}.sdn_masks_missing"
"""(B,) bool: True where an object was not found, so that env's masks are all zero and the policy must run
the step without SDN's grounding stage."""

SEGMENTATION_FIELD = "sdn_segmentation"
"""Name of the per-camera label images an env publishes (``sdn_segmentation.<camera>`` in the gym observation,
``observation.sdn_segmentation.<camera>`` after lerobot's ``preprocess_observation``)."""

SEGMENTATION_PREFIX = f"{OBS_STR}.{SEGMENTATION_FIELD}"

OBJECT_ROLES = ("target", "distractor")
"""Roles a simulator task's object can have; an object of role ``OBJECT_ROLES[i]`` has role code ``i + 1``."""

ROLES_FIELD = "sdn_object_roles"
"""Name of the role codes an env publishes next to its label images: uint8 ``(K,)``, entry ``k`` the role code
of the object labelled ``k + 1`` in this episode."""

ROLES_KEY = f"{OBS_STR}.{ROLES_FIELD}"

ROBOT_LABEL = 255
"""Label of robot pixels in a segmentation image; 0 is everything else and 1..254 are the task objects."""

IMAGE_PREFIX = f"{OBS_IMAGES}."


def camera_name(image_key: str) -> str:
    """``top`` for ``observation.images.top``."""
    if not image_key.startswith(IMAGE_PREFIX):
        raise ValueError(f"{image_key!r} is not a camera key (expected the prefix {IMAGE_PREFIX!r})")
    return image_key[len(IMAGE_PREFIX) :]


def mask_key(image_key: str) -> str:
    """The final object mask's key that pairs with camera ``image_key`` (``observation.images.<camera>``).

    A mask is ``(B, 1, H, W)`` (or ``(B, H, W)``) at the camera's resolution; non-zero pixels are zero-filled.
    Masks arrive final, already padded and with robot pixels removed, as the masking step writes them.
    """
    return f"{MASKS_PREFIX}.{camera_name(image_key)}"


def segmentation_key(camera: str) -> str:
    """Key of the env-rendered label image of ``camera`` in the policy batch."""
    return f"{SEGMENTATION_PREFIX}.{camera}"
