"""Object masks for SDN's negative observation: detection, tracking, simulator ground truth.

Importing this package registers the ``sdn_object_masking`` processor step and the ``aloha_sdn`` and
``aloha_fast_sdn`` env types; heavy dependencies (transformers models, MuJoCo) load only when used.
"""

from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.masking.detection.phrases import parse_phrases
from lerobot_sdn.masking.episode_starts import notify_episode_start
from lerobot_sdn.masking.keys import MASKS_MISSING_KEY, MASKS_PREFIX, mask_key
from lerobot_sdn.masking.pipeline import MaskingPipeline, insert_masking_step, with_masking_step
from lerobot_sdn.masking.simulator.labels import AlohaFastSdnEnv, AlohaSdnEnv
from lerobot_sdn.masking.step import STEP_NAME, MaskingDiagnostics, ObjectMaskingStep
from lerobot_sdn.masking.visualize import save_masked_views

__all__ = [
    "MASKS_MISSING_KEY",
    "MASKS_PREFIX",
    "STEP_NAME",
    "AlohaFastSdnEnv",
    "AlohaSdnEnv",
    "MaskingConfig",
    "MaskingDiagnostics",
    "MaskingPipeline",
    "ObjectMaskingStep",
    "insert_masking_step",
    "mask_key",
    "notify_episode_start",
    "parse_phrases",
    "save_masked_views",
    "with_masking_step",
]
