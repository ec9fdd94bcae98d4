"""A detector or tracker that cannot be loaded stops the run when its first episode starts, in one line that
names the checkpoint and the alternatives."""

import pytest
from lerobot.configs.policies import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

from lerobot_sdn.masking import MaskingPipeline
from lerobot_sdn.plumbing.errors import SDNConfigError


@pytest.mark.parametrize("missing", ["detector", "tracker"])
def test_an_unloadable_model_fails_before_the_first_step(tiny_checkpoints, masking_models, tmp_path, missing):
    folder = tiny_checkpoints["pi0"]
    checkpoints = {"detector": str(masking_models.detector), "tracker": str(masking_models.tracker),
                   missing: str(tmp_path / "no-such-checkpoint")}
    config = PreTrainedConfig.from_pretrained(folder, cli_overrides=[
        "--sdn.enable=true", "--sdn.num_samples=4", "--sdn.knn_k=2", "--sdn.top_m=2",
        *(f"--sdn.masking.{name}={path}" for name, path in checkpoints.items())])
    config.device = "cpu"
    policy = get_policy_class("pi0").from_pretrained(folder, config=config)  # lerobot-eval's order
    preprocessor, _ = make_pre_post_processors(config, pretrained_path=str(folder))
    assert isinstance(preprocessor, MaskingPipeline)  # default corruption=mask, source=grounded_sam2
    for start_episode in (policy.reset, preprocessor.reset):  # lerobot-eval resets the policy, rollout both
        with pytest.raises(SDNConfigError) as caught:
            start_episode()
        message = caught.value.line()
        assert caught.value.field == f"sdn.masking.{missing}" and checkpoints[missing] in message
        assert "--policy.sdn.masking.source=simulator|observation" in message
        assert "--policy.sdn.corruption=text|state" in message and "\n" not in message
    assert preprocessor.masking_step.diagnostics.fresh_masks == 0  # nothing ran
