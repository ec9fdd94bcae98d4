"""The closed-loop experiment's committed checkpoints: intact, loadable by lerobot alone, unchanged by the plugin.

``dp_tc200`` is what `scripts/demo.sh` runs, ``dp_decoy40`` the decoy experiment's policy and ``dp_tcd200_wrong30``
the contaminated-demonstrations policy; all are what docs/closed_loop.md evaluated, and anyone re-running an
evaluation on new seeds loads exactly these files.
"""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy as LeRobotDiffusionPolicy
from lerobot.policies.factory import make_pre_post_processors

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "closed_loop_results"
CHECKPOINT = RESULTS / "dp_tc200" / "checkpoint"
COMMITTED = pytest.mark.parametrize(
    "checkpoint", [CHECKPOINT, *(RESULTS / name / "checkpoint" for name in ("dp_decoy40", "dp_tcd200_wrong30"))],
    ids=lambda path: path.parent.name)
IMAGE = "observation.images.top"
STATE = "observation.state"
MB = 1e6


@COMMITTED
def test_files_match_the_export_record_and_fit_the_size_limit(checkpoint):
    record = json.loads((checkpoint / "export.json").read_text())
    assert sorted(record["files"]) == sorted(p.name for p in checkpoint.iterdir() if p.name != "export.json")
    for name, digest in record["files"].items():
        assert hashlib.sha256((checkpoint / name).read_bytes()).hexdigest() == digest, name
    assert sum(p.stat().st_size for p in checkpoint.iterdir()) < 50 * MB


# lerobot alone, in a fresh interpreter: no plugin imported, so lerobot's own classes load the folder
LEROBOT_ALONE = """
import sys, torch
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
sys.path.insert(0, {tests!r})
from test_committed_checkpoint import actions
assert "lerobot_sdn" not in sys.modules
cfg = DiffusionConfig.from_pretrained({checkpoint!r})
assert type(cfg) is DiffusionConfig
policy = DiffusionPolicy.from_pretrained({checkpoint!r}, config=cfg).eval()
assert type(policy) is DiffusionPolicy
torch.save(actions(policy, cfg, {checkpoint!r}), {out!r})
"""


def observations(cfg, steps: int, seed: int = 0) -> list[dict]:
    g = torch.Generator().manual_seed(seed)
    c, h, w = cfg.input_features[IMAGE].shape
    return [{IMAGE: torch.rand(1, c, h, w, generator=g), STATE: 0.3 * torch.randn(1, 14, generator=g),
             "task": ["Transfer the cube"]} for _ in range(steps)]


def actions(policy, cfg, checkpoint) -> torch.Tensor:
    """Actions of ``policy`` over random observations that cross one replanning step, seeded."""
    torch.set_num_threads(1)
    preprocessor, postprocessor = make_pre_post_processors(cfg, pretrained_path=str(checkpoint))
    steps = observations(cfg, cfg.n_action_steps + 2)
    torch.manual_seed(3)
    policy.reset()
    with torch.no_grad():
        return torch.cat([postprocessor(policy.select_action(preprocessor(dict(obs)))) for obs in steps])


@COMMITTED
def test_lerobot_loads_it_alone_and_the_plugin_with_sdn_off_acts_bit_identically(tmp_path, checkpoint):
    out = tmp_path / "lerobot_actions.pt"
    script = LEROBOT_ALONE.format(tests=str(Path(__file__).parent), checkpoint=str(checkpoint), out=str(out))
    subprocess.run([sys.executable, "-c", script], check=True, cwd=tmp_path)
    expected = torch.load(out)

    import lerobot_sdn  # noqa: F401  (registers the SDN policy types, as lerobot's CLIs do)
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class

    cfg = PreTrainedConfig.from_pretrained(checkpoint)
    assert not cfg.sdn.enable
    plugin = get_policy_class(cfg.type).from_pretrained(checkpoint, config=cfg).eval()
    assert type(plugin) is not LeRobotDiffusionPolicy and isinstance(plugin, LeRobotDiffusionPolicy)
    got = actions(plugin, cfg, checkpoint)
    assert expected.shape == (cfg.n_action_steps + 2, 14) and expected.isfinite().all()
    assert torch.equal(got, expected)
    assert plugin.last_sdn_step is None


def test_the_demo_runs_it_on_its_training_task_and_camera():
    import demo  # scripts/demo.py

    args = demo.parse_args([])
    runs = demo.lerobot_eval_runs(args, str(CHECKPOINT), demo.trained_defaults(args))
    base, sdn = runs["lerobot's policy"], runs["with SDN"]
    train = json.loads((CHECKPOINT / "train_config.json").read_text())
    assert "tc200" in train["dataset"]["root"]  # the TransferCube demonstrations of docs/closed_loop.md section 2
    assert "--env.task=AlohaTransferCube-v0" in base
    _, height, width = json.loads((CHECKPOINT / "config.json").read_text())["input_features"][IMAGE]["shape"]
    assert {f"--env.observation_height={height}", f"--env.observation_width={width}"} <= set(base)
    assert sdn[: len(base)] == base and all(flag.startswith("--policy.sdn.") for flag in sdn[len(base):])
    assert "--policy.sdn.masking.source=simulator" in sdn

    user = demo.parse_args(["--policy", str(CHECKPOINT)])  # someone else's checkpoint: the env's own task
    assert not any(flag.startswith("--env.task") for flag in demo.lerobot_eval_runs(
        user, str(CHECKPOINT), demo.trained_defaults(user))["lerobot's policy"])
