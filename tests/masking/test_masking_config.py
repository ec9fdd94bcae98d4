import pytest

from lerobot_sdn.masking.config import MaskingConfig
from lerobot_sdn.plumbing.errors import SDNConfigError


def test_defaults_are_valid():
    config = MaskingConfig()
    assert config.source == "grounded_sam2"
    assert config.mask_type == "box"
    assert config.on_missing_object == "smoothness_only"


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"source": "oracle"}, "source"),
        ({"mask_type": "polygon"}, "mask_type"),
        ({"on_missing_object": "skip"}, "on_missing_object"),
        ({"detector": " "}, "detector"),
        ({"tracker": ""}, "tracker"),
        ({"phrases": ["carrot", ""]}, "phrases"),
        ({"phrases": ["carrot. plate"]}, "phrases"),
        ({"box_threshold": 1.5}, "box_threshold"),
        ({"text_threshold": -0.1}, "text_threshold"),
        ({"redetect_every": 0}, "redetect_every"),
        ({"replan_every": 0}, "replan_every"),
        ({"device": " "}, "device"),
        ({"source": "simulator", "objects": ["blue"]}, "objects"),
        ({"source": "simulator", "objects": []}, "objects"),
        ({"source": "simulator", "objects": ["target", "target"]}, "objects"),
        ({"source": "grounded_sam2", "objects": ["distractor"]}, "objects"),
    ],
)
def test_invalid_values_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"^sdn\.masking\.{field}:"):
        MaskingConfig(**kwargs)


def test_objects_name_roles_and_default_to_the_target():
    assert MaskingConfig().objects == ["target"]  # with any source: the task's objects, as before
    both = ["distractor", "target"]
    assert MaskingConfig(source="simulator", objects=both).objects == both
    with pytest.raises(ValueError, match=r"^sdn\.masking\.objects: \['blue'\] must name each of \('target', "
                       r"'distractor'\)"):
        MaskingConfig(source="simulator", objects=["blue"])


def test_simulator_source_needs_no_checkpoints_and_refuses_the_detectors_settings():
    MaskingConfig(source="simulator")  # the default checkpoints are never loaded (see test_masking_startup)
    with pytest.raises(SDNConfigError, match=r"^sdn\.masking\.detector: is set to \"\" but only applies with "
                       r"sdn\.masking\.source=grounded_sam2, and here source='simulator'"):
        MaskingConfig(source="simulator", detector="", tracker="")


def test_importing_masking_loads_no_model_code():
    import subprocess
    import sys

    code = (
        "import sys, lerobot_sdn.masking; "
        "heavy = [m for m in ('transformers.models.grounding_dino', 'transformers.models.sam2_video', "
        "'transformers.models.sam2') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
