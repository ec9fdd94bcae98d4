"""Every ``--env.*`` setting the plugin's envs own ends a bad value, of the right type or not, with one last line
naming the setting, the allowed values and what to do instead, and no traceback.

The lerobot-eval cases run one after another in one fresh interpreter (tests/cli_driver.py); each is refused while
the flags are parsed, before a policy or an env is built.
"""

import pytest
from cli_driver import assert_ends_with, run_commands
from draccus.utils import DecodingError

from lerobot_sdn.envs.configs import AlohaFastEnv
from lerobot_sdn.plumbing.errors import SDNConfigError, find_config_error

LEVELS = "must be one of 0, 1, 2, 3, 4"


def test_lerobot_eval_ends_each_bad_env_setting_with_one_line(tmp_path):
    cases = {
        "a level that does not exist": (["--env.table_shift=9"], ("env.table_shift", LEVELS, "got 9;")),
        "a level that is not a number": (["--env.light_shift=abc"], ("env.light_shift", LEVELS, "'abc'",
                                                                     "training scene")),
        "a half level": (["--env.table_shift=2.5"], ("env.table_shift", LEVELS, "'2.5'")),
        "a zoom below 1": (["--env.camera_zoom=0.5"], ("env.camera_zoom", "at least 1", "got 0.5;")),
        "a zoom that is not a number": (["--env.camera_zoom=wide"], ("env.camera_zoom", "at least 1", "'wide'")),
        "an unknown task": (["--env.task=AlohaTransferCubeDistracter-v0"],
                            ("env.task", "AlohaTransferCubeDistractor-v0", "got 'AlohaTransferCubeDistracter-v0'")),
        "an empty image": (["--env.observation_height=0"], ("env.observation_height", "positive", "got 0;")),
        "an image size that is not a number": (["--env.visualization_width=wide"],
                                               ("env.visualization_width", "positive", "'wide'")),
        "no cube in the instruction": (["--env.task=AlohaTransferCubeInstruction-v0",
                                        "--env.task_description=transfer the cube"],
                                       ("env.task_description", "'{cube}'", "add it")),
        "images the masks cannot use": (["--env.obs_type=pixels"], ("env.obs_type", "'pixels_agent_pos'",
                                                                    "got 'pixels'", "--env.type=aloha")),
    }
    commands = [(name, "lerobot.scripts.lerobot_eval:main",
                 ["lerobot-eval", "--env.type=aloha_fast_sdn", "--policy.type=diffusion", *flags])
                for name, (flags, _) in cases.items()]
    results = run_commands(commands, tmp_path, timeout=400)
    for name, (_, words) in cases.items():
        assert results[name]["code"] == 1, (name, results[name]["output"][-3000:])
        assert_ends_with(results[name]["output"], *words)


def test_an_undecodable_value_gets_its_settings_rule_and_other_fields_keep_draccus_message():
    found = find_config_error(DecodingError(["env", "light_shift"], "Couldn't parse 'x' into an int"))
    assert isinstance(found, SDNConfigError) and found.field == "env.light_shift"
    assert found.line() == ("env.light_shift: must be one of 0, 1, 2, 3, 4 (Couldn't parse 'x' into an int); leave "
                            "it out (or 0) for the training scene, or pick a level from docs/closed_loop.md, section 1")
    assert find_config_error(DecodingError(["env", "episode_length"], "Couldn't parse 'x' into an int")) is None


@pytest.mark.parametrize("settings, field", [({"task": "Insertion"}, "env.task"),
                                             ({"observation_width": -3}, "env.observation_width"),
                                             ({"visualization_height": 0}, "env.visualization_height")])
def test_the_config_refuses_with_the_settings_error(settings, field):
    with pytest.raises(SDNConfigError) as refused:
        AlohaFastEnv(**{"task": "AlohaTransferCube-v0", **settings})
    assert refused.value.field == field and f"got {next(iter(settings.values()))!r}" in refused.value.line()
