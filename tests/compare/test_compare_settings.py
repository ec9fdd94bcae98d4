"""``lerobot-sdn-compare``'s settings: ``--arms`` as lerobot-eval flags per arm, and every invalid setting ending the
command with one line that names it (the arm, for an arm's setting), before Ray starts."""

from pathlib import Path

import pytest

from lerobot_sdn.compare.arms import Arm, parse_arms, split_top_level
from lerobot_sdn.compare.cli import main
from lerobot_sdn.compare.config import parse_command_line
from lerobot_sdn.compare.shards import plan_shards, seed_ranges
from lerobot_sdn.core.methods import METHODS

ARMS_HELP = ("an arm is base (the policy alone) or a --policy.sdn.method with optional :key=value overrides of its "
             "--policy.sdn.* settings, e.g. --arms=base,sdn,sdn:num_samples=24,best_of_n_random")


def test_arms_become_sdn_flags_over_the_commands_own():
    arms = parse_arms("base, sdn,sdn:num_samples=24:ignore_action_dims=[6,13],best_of_n_random")
    assert [arm.label for arm in arms] == ["base", "sdn", "sdn:num_samples=24:ignore_action_dims=[6,13]",
                                           "best_of_n_random"]
    assert [arm.folder for arm in arms] == ["base", "sdn", "sdn_num_samples_24_ignore_action_dims__6_13_",
                                            "best_of_n_random"]
    shared = {"num_samples": "8", "masking.source": "simulator"}
    assert arms[0].flags(shared) == ["--policy.sdn.enable=false"]  # the policy alone: none of the SDN settings
    assert arms[2].flags(shared) == ["--policy.sdn.enable=true", "--policy.sdn.method=sdn",
                                     "--policy.sdn.num_samples=24", "--policy.sdn.masking.source=simulator",
                                     "--policy.sdn.ignore_action_dims=[6,13]"]
    assert arms[3].flags({}) == ["--policy.sdn.enable=true", "--policy.sdn.method=best_of_n_random"]
    assert split_top_level("a,b=[1,2],c", ",") == ["a", "b=[1,2]", "c"]


def test_every_arm_runs_the_same_seeds_in_shards_of_consecutive_seeds(tmp_path):
    assert seed_ranges(1000, 7, 3) == [(1000, 3), (1003, 3), (1006, 1)]
    config, flags = parse_command_line(["--policy.path=ckpt", "--arms=base,sdn:knn_k=4", "--n_episodes", "5",
                                        "--shard_size=2", f"--output_dir={tmp_path}", "--env.type", "aloha_fast",
                                        "--policy.sdn.num_samples=8"])
    shards = plan_shards(config, flags)
    assert [(s.arm, s.first_seed, s.n_episodes) for s in shards] == [
        ("base", 1000, 2), ("base", 1002, 2), ("base", 1004, 1),
        ("sdn:knn_k=4", 1000, 2), ("sdn:knn_k=4", 1002, 2), ("sdn:knn_k=4", 1004, 1)]
    base, sdn = shards[1], shards[4]
    assert base.folder == tmp_path.resolve() / "shards" / "base" / "s1002-1003"
    assert base.log == tmp_path.resolve() / "shards" / "base" / "s1002-1003.log"
    tail = ["--eval.batch_size=1", "--eval.n_episodes=2", "--seed=1002"]
    assert list(base.argv) == ["lerobot-eval", "--policy.path=ckpt", "--env.type=aloha_fast",
                               "--policy.sdn.enable=false", *tail, "--job_name=base", f"--output_dir={base.folder}"]
    assert list(sdn.argv) == ["lerobot-eval", "--policy.path=ckpt", "--env.type=aloha_fast", "--policy.sdn.enable=true",
                              "--policy.sdn.method=sdn", "--policy.sdn.num_samples=8", "--policy.sdn.knn_k=4", *tail,
                              "--job_name=sdn_knn_k_4", f"--output_dir={sdn.folder}"]


def one_line_error(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err.strip().splitlines()[-1]


@pytest.fixture
def command(tiny_diffusion, tmp_path):
    def argv(*flags: str) -> list[str]:
        return [f"--policy.path={tiny_diffusion['DDIM']}", "--env.type=aloha_fast", f"--output_dir={tmp_path}", *flags]

    return argv


@pytest.mark.parametrize("arms, message", [
    ("base,sdn:num_samples", f"--arms sdn:num_samples: override 'num_samples' is not key=value; {ARMS_HELP}"),
    ("base:knn_k=3,sdn", f"--arms base:knn_k=3: base is the policy alone and takes no --policy.sdn.* overrides; "
                         f"{ARMS_HELP}"),
    ("base,sdn:method=pcd", "--arms sdn:method=pcd: method is set by the arm itself"),
    ("base,sdn,base", f"--arms base: appears twice; {ARMS_HELP}"),
    ("sdn", f"--arms: a comparison needs at least two arms, got 'sdn'; {ARMS_HELP}"),
    # found where lerobot parses each arm's flags, as lerobot-eval would
    ("base,sdx", f"--arms sdx: sdn.method: 'sdx' is not one of {tuple(METHODS)}; set --policy.sdn.method to one of "
                 "them"),
    ("base,sdn:knn_k=40", "--arms sdn:knn_k=40: sdn.knn_k: must be in [1, num_samples - 1] = [1, 11], got 40; lower "
                          "--policy.sdn.knn_k or raise --policy.sdn.num_samples"),
    ("base,sdn:num_sample=4", "--arms sdn:num_sample=4: sdn: ['--sdn.num_sample=4'] names no SDN setting"),
])
def test_an_invalid_arm_ends_the_command_with_one_line_naming_it(capsys, command, arms, message):
    assert one_line_error(capsys, command(f"--arms={arms}")).startswith(f"error: {message}")


@pytest.mark.parametrize("flags, message", [
    (["--arms=base,sdn", "--eval.batch_size=2"], "error: --eval.batch_size: is 1 in every shard"),
    (["--arms=base,sdn", "--eval.n_episodes=9"], "error: --eval.n_episodes: is --n_episodes here"),
    (["--arms=base,sdn", "--policy.sdn.method=pcd"], "error: --policy.sdn.method: is set by each arm"),
    (["--arms=base,sdn", "--workers=0"], "error: --workers: must be at least 1, got 0"),
    (["--arms=base,sdn", "--workers=2", "--ray_address=auto"], "error: --workers: sizes the local Ray instance"),
    (["--arms=base,sdn", "--shard_size=zero"], "error: --shard_size: Couldn't parse 'zero' into an int"),
    (["--arms=base,sdn", "--env.no_such_flag=1"], "error: lerobot-eval flags: unrecognized arguments: "
                                                  "--env.no_such_flag=1; see lerobot-eval --help"),
])
def test_an_invalid_setting_ends_the_command_with_one_line(capsys, command, flags, message):
    assert one_line_error(capsys, command(*flags)).startswith(message)


def test_a_policy_on_a_gpu_needs_a_gpu_share_per_shard(capsys, command, monkeypatch):
    """lerobot turns --policy.device=cuda into cpu where torch sees no GPU, as on this machine: the parsed
    config stands in for one parsed where a GPU is."""
    from types import SimpleNamespace

    from lerobot_sdn.compare import cli

    monkeypatch.setattr(cli, "parsed_eval_config", lambda argv: SimpleNamespace(policy=SimpleNamespace(device="cuda")))
    assert one_line_error(capsys, command("--arms=base,sdn")) == (
        "error: --gpus_per_shard: is 0, so the shards get no GPU, but the policy runs on cuda (--policy.device, or "
        "the checkpoint's config); give each shard a GPU share, e.g. --gpus_per_shard=0.5, or pass "
        "--policy.device=cpu")


def test_nothing_is_written_before_the_settings_are_checked(capsys, tiny_diffusion, tmp_path):
    out = tmp_path / "never"
    one_line_error(capsys, [f"--policy.path={tiny_diffusion['DDIM']}", "--env.type=aloha_fast", f"--output_dir={out}",
                            "--arms=base,sdn:knn_k=40"])
    assert not out.exists()
    assert Arm("base", None).folder == "base"
    assert not Path("check").exists()  # the arms are parsed with a folder no one writes to


def test_every_shard_runs_one_torch_thread_and_one_renderer_thread():
    from lerobot_sdn.compare.engine import worker_env

    env = worker_env({"MUJOCO_GL": "osmesa", "HOME": "/root", "PYTHONPATH": "/hooks"})
    assert (env["OMP_NUM_THREADS"], env["MKL_NUM_THREADS"], env["LP_NUM_THREADS"]) == ("1", "1", "1")
    assert (env["MUJOCO_GL"], env["PYTHONPATH"]) == ("osmesa", "/hooks") and "HOME" not in env
