"""Every input a command can check before its first episode (or the policy server at its start) ends it with
one last line that names the field, what is allowed and what to do, and no traceback (issue 28's probes).

All commands run one after another in one interpreter (tests/cli_driver.py), next to a second policy server
process that holds a port on 127.0.0.1. An eval probe that is refused has run no episode: no rollout progress
bar, no ``eval_info.json``.
"""

import json
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from cli_driver import ENV, last_line, run_commands

from lerobot_sdn.plumbing.persistence import SDN_CONFIG_NAME

CHECKPOINT = Path(__file__).resolve().parents[2] / "docs" / "closed_loop_results" / "dp_tc200" / "checkpoint"
"""The committed Diffusion Policy: 240x320 camera, fixed 128x160 centre crop."""
READ = f"(settings read from {CHECKPOINT / SDN_CONFIG_NAME} and the command line)"
EVAL = "lerobot.scripts.lerobot_eval:main"
SERVER = "lerobot_sdn.serving.policy_server:cli"
AT_ITS_SIZE = ["--env.observation_height=240", "--env.observation_width=320"]
SDN4 = ["--policy.sdn.enable=true", "--policy.sdn.num_samples=4", "--policy.sdn.knn_k=2", "--policy.sdn.top_m=2"]


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def lerobot_eval(out: Path, *flags: str, policy: Path = CHECKPOINT, env: str = "aloha_fast") -> list[str]:
    return ["lerobot-eval", f"--policy.path={policy}", f"--env.type={env}", "--policy.device=cpu",
            "--eval.n_episodes=1", "--eval.batch_size=1", "--env.episode_length=5", "--eval.use_async_envs=false",
            f"--output_dir={out}", *flags]


def checkpoint_with_settings(folder: Path, settings: str) -> Path:
    """The committed checkpoint's config.json with ``settings`` as its sdn_config.json."""
    folder.mkdir()
    shutil.copy(CHECKPOINT / "config.json", folder / "config.json")
    (folder / SDN_CONFIG_NAME).write_text(settings)
    return folder


def probes(root: Path, port: int) -> dict[str, tuple[str, list[str], str]]:
    """name -> (entry point, argv, the last line it must end with)."""
    a_file = root / "a_file"
    a_file.write_text("not a folder")
    infinite = checkpoint_with_settings(root / "infinite",
                                        '{"enable": true, "method": "pcd", "pcd": {"alpha": Infinity}}')
    null = checkpoint_with_settings(root / "null", '{"num_samples": null}')
    camera = ("error: observation.images.top: the env renders 3x480x640 images, and this diffusion checkpoint takes "
              "3x240x320 and does not resize them (it would see another part of the scene, or fail); pass "
              "--env.observation_height=240 --env.observation_width=320 (to an env that renders that size, such as "
              "--env.type=aloha_fast), or evaluate a checkpoint trained at 480x640")
    in_use = ("the port is in use on 127.0.0.1 (another policy server?); stop the process that holds it, or choose "
              "another --port")
    null_line = ("error: sdn.num_samples: must be an int, got null; set --policy.sdn.num_samples to an int, or leave "
                 "it out for the default 12")
    return {
        "1 camera size, SDN off": (EVAL, lerobot_eval(root / "1a"), camera),
        "1 camera size, SDN on": (EVAL, lerobot_eval(root / "1b", *SDN4, "--policy.sdn.corruption=state"), camera),
        "2 nan flag": (
            EVAL, lerobot_eval(root / "2a", "--policy.sdn.enable=true", "--policy.sdn.energy_weight=nan"),
            ("error: sdn.energy_weight: must be a finite number, got nan; set --policy.sdn.energy_weight to a "
             f"finite number {READ}")),
        "2 inf in sdn_config.json": (
            EVAL, lerobot_eval(root / "2b", policy=infinite),
            ("error: sdn.pcd.alpha: must be a finite number, got inf; set --policy.sdn.pcd.alpha to a finite number "
             f"(settings read from {infinite / SDN_CONFIG_NAME} and the command line)")),
        "3 localhost while 127.0.0.1 is served": (
            SERVER, ["lerobot-sdn-policy-server", "--host=localhost", f"--port={port}"],
            f"error: port: cannot bind the policy server to localhost:{port}: {in_use}"),
        "3 127.0.0.1 while it is served": (
            SERVER, ["lerobot-sdn-policy-server", "--host=127.0.0.1", f"--port={port}", "--sdn.enable=true"],
            f"error: port: cannot bind the policy server to 127.0.0.1:{port}: {in_use}"),
        "4 null flag": (EVAL, lerobot_eval(root / "4a", "--policy.sdn.num_samples=null"), f"{null_line} {READ}"),
        "4 null in sdn_config.json": (
            EVAL, lerobot_eval(root / "4b", policy=null),
            f"{null_line} (settings read from {null / SDN_CONFIG_NAME} and the command line)"),
        "5 simulator masks without labels": (
            EVAL, lerobot_eval(root / "5a", *AT_ITS_SIZE, *SDN4, "--policy.sdn.masking.source=simulator"),
            ("error: sdn.masking.source: 'simulator' reads the segmentation render that the env publishes beside "
             "each camera (sdn_segmentation.<camera>), and this env publishes none for ['top']; use an env that "
             "renders it (--env.type=aloha_fast_sdn or aloha_sdn), or take the masks from "
             "--policy.sdn.masking.source=grounded_sam2|observation")),
        "5 debug_dir under a file": (
            EVAL, lerobot_eval(root / "5b", *AT_ITS_SIZE, *SDN4, "--policy.sdn.masking.source=simulator",
                               f"--policy.sdn.masking.debug_dir={a_file / 'views'}", env="aloha_fast_sdn"),
            (f"error: sdn.masking.debug_dir: cannot write into {a_file / 'views'} (NotADirectoryError: Not a "
             "directory); name a writable folder with --policy.sdn.masking.debug_dir, or leave it out")),
        "5 record_candidates into a file": (
            EVAL, lerobot_eval(a_file / "out", *AT_ITS_SIZE, *SDN4, "--policy.sdn.corruption=state",
                               "--policy.sdn.record_candidates=true"),
            (f"error: sdn.record_candidates: cannot write {a_file / 'out' / 'sdn_candidates.jsonl'} "
             "(NotADirectoryError: Not a directory); choose a writable --output_dir, or drop "
             "--policy.sdn.record_candidates")),
        "6 server hints name its own flags": (
            SERVER, ["lerobot-sdn-policy-server", f"--port={port}", "--sdn.num_samples=4", "--sdn.knn_k=9"],
            ("error: sdn.knn_k: must be in [1, num_samples - 1] = [1, 3], got 9; lower --sdn.knn_k or raise "
             "--sdn.num_samples")),
        "6 server flag nan": (
            SERVER, ["lerobot-sdn-policy-server", f"--port={port}", "--inference_latency=nan"],
            "error: inference_latency: must be a finite number, got nan; set --inference_latency to a finite number"),
        "7 phrases with simulator masks": (
            EVAL, lerobot_eval(root / "7a", "--policy.sdn.enable=true", "--policy.sdn.masking.source=simulator",
                               '--policy.sdn.masking.phrases=["cube"]'),
            ('error: sdn.masking.phrases: is set to ["cube"] but only applies with sdn.masking.source=grounded_sam2, '
             "and here source='simulator', so it would be ignored; add --policy.sdn.masking.source=grounded_sam2 or "
             f"drop --policy.sdn.masking.phrases {READ}")),
        "7 record_candidates without enable": (
            EVAL, lerobot_eval(root / "7b", "--policy.sdn.record_candidates=true"),
            ("error: sdn.record_candidates: is set to true but only applies with sdn.enable=true, and here "
             "enable=false, so it would be ignored; add --policy.sdn.enable=true or drop "
             f"--policy.sdn.record_candidates {READ}")),
        "8 act with sdn": (
            EVAL, ["lerobot-eval", "--env.type=aloha", "--policy.type=act", "--policy.sdn.enable=true",
                   f"--output_dir={root / '8'}"],
            ("error: sdn: policy type 'act' has no SDN settings (given --policy.sdn.* flags); SDN runs with "
             "diffusion, groot, pi0, pi05, smolvla, xvla; drop the --policy.sdn.* flags")),
    }


@pytest.fixture(scope="module")
def results(tiny_checkpoints, tmp_path_factory):
    """Every probe's exit code and output, and the output of a PI0 run on a camera size it was not trained at."""
    root = tmp_path_factory.mktemp("startup_checks")
    port = free_port()
    table = probes(root, port)
    pi0 = ("9 pi0 resizes, stages=grounding", EVAL, lerobot_eval(
        root / "9", *SDN4, "--policy.sdn.corruption=state", "--policy.sdn.stages=grounding",
        policy=tiny_checkpoints["pi0"]))  # trained at 96x128, evaluated on the env's 480x640
    commands = [(name, entry, argv, port if entry == SERVER else None) for name, (entry, argv, _) in table.items()]
    with (root / "server.log").open("w") as log:  # the other server, on 127.0.0.1 only
        holder = subprocess.Popen([sys.executable, "-m", "lerobot_sdn.serving.policy_server", "--host=127.0.0.1",
                                   f"--port={port}"], env=ENV, cwd=root, stdout=log, stderr=subprocess.STDOUT)
    try:
        outcome = run_commands([*commands, pi0], root, timeout=900)
    finally:
        holder.terminate()
        holder.wait(timeout=30)
    return {"root": root, "table": table, "outcome": outcome, "holder": (root / "server.log").read_text()}


NAMES = [
    "1 camera size, SDN off", "1 camera size, SDN on", "2 nan flag", "2 inf in sdn_config.json",
    "3 localhost while 127.0.0.1 is served", "3 127.0.0.1 while it is served", "4 null flag",
    "4 null in sdn_config.json", "5 simulator masks without labels", "5 debug_dir under a file",
    "5 record_candidates into a file", "6 server hints name its own flags", "6 server flag nan",
    "7 phrases with simulator masks", "7 record_candidates without enable", "8 act with sdn",
]
"""The probes' names, known before the table (which needs the run's folder and port) is built."""


@pytest.mark.parametrize("name", NAMES)
def test_the_probe_ends_with_one_line_before_anything_runs(results, name):
    _, argv, expected = results["table"][name]
    ran = results["outcome"][name]
    output = ran["output"]
    assert ran["code"] == 1 and last_line(output) == expected, output[-3000:]
    assert "Traceback" not in output
    assert "Running rollout" not in output and "Stepping through eval batches" not in output  # no episode
    assert "SDN policy server on" not in output  # no second server
    out = next((arg.split("=", 1)[1] for arg in argv if arg.startswith("--output_dir=")), None)
    assert out is None or not (Path(out) / "eval_info.json").exists()


def test_the_probes_table_is_the_list_of_names(results):
    assert list(results["table"]) == NAMES
    assert "SDN policy server on 127.0.0.1" in results["holder"]  # the port was held by a real server


def test_a_resizing_family_runs_on_another_camera_size_and_logs_only_the_scores_it_computed(results):
    ran = results["outcome"]["9 pi0 resizes, stages=grounding"]
    output = ran["output"]
    assert ran["code"] == 0, output[-3000:]
    info = json.loads((results["root"] / "9" / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 1
    steps = re.findall(r"SDN picked .*", output)
    assert len(steps) == 1 and re.fullmatch(r"SDN picked \[\d\] of 4 \| grounding R=\[-?\d+\.\d+\] \| \d+ ms",
                                            steps[0]), steps
    assert "smoothness S=" not in output
