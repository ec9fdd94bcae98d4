"""The SDN policy server entry point with lerobot's own async robot client, on loopback.

lerobot's async-inference modules open ``logs/<name>_<time>.log`` in the working directory when imported, so
every test imports them from inside its temporary directory.
"""

import importlib
import os
import pickle
import re
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest
from gym_aloha.constants import JOINTS

import lerobot_sdn  # noqa: F401  (registers the robot and policy types, as lerobot's CLIs do)
from lerobot_sdn.robots import SimAlohaConfig

HOOKS = Path(__file__).resolve().parents[2] / "scripts" / "offline_tiny"
SDN_FLAGS = ["--sdn.enable=true", "--sdn.corruption=state", "--sdn.num_samples=4", "--sdn.knn_k=2",
             "--sdn.top_m=2"]
ACTIONS = 12  # executed by the robot before the client stops
DEADLINE_S = 180  # the server's start-up (imports) dominates: tens of seconds on a busy 2-core machine


def loopback_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def import_in(directory: Path, monkeypatch, module: str):
    monkeypatch.chdir(directory)
    return importlib.import_module(module)


def test_lerobot_client_executes_sdn_chunks_from_the_server(tiny_checkpoints, tmp_path, monkeypatch):
    port = loopback_port()
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1",
           "PYTHONPATH": str(HOOKS)}  # the test-only tiny-model hooks, see scripts/offline_tiny
    log_path = tmp_path / "server.log"
    with log_path.open("w") as log:
        server = subprocess.Popen(
            [sys.executable, "-m", "lerobot_sdn.serving.policy_server", "--host=127.0.0.1", f"--port={port}",
             "--fps=10", "--inference_latency=0", "--obs_queue_timeout=1", *SDN_FLAGS],
            env=env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    try:
        client_module = import_in(tmp_path, monkeypatch, "lerobot.async_inference.robot_client")
        from lerobot.async_inference.configs import RobotClientConfig
        import grpc

        grpc.channel_ready_future(grpc.insecure_channel(f"127.0.0.1:{port}")).result(timeout=DEADLINE_S)

        class CountingClient(client_module.RobotClient):
            def __init__(self, config):
                super().__init__(config)
                self.performed: list[dict] = []

            def control_loop_action(self, verbose: bool = False):
                self.performed.append(super().control_loop_action(verbose))
                return self.performed[-1]

        client = CountingClient(RobotClientConfig(
            policy_type="pi0", pretrained_name_or_path=str(tiny_checkpoints["pi0"]),
            robot=SimAlohaConfig(calibration_dir=tmp_path, height=96, width=128), actions_per_chunk=5,
            task="insert the peg into the socket", server_address=f"127.0.0.1:{port}", fps=10,
            aggregate_fn_name="latest_only"))
        assert client.start()  # handshake, then the server loads the policy with its --sdn.* flags
        threads = [threading.Thread(target=client.receive_actions, daemon=True),
                   threading.Thread(target=client.control_loop, kwargs={"task": "insert the peg"}, daemon=True)]
        for thread in threads:
            thread.start()
        deadline = time.monotonic() + DEADLINE_S
        while len(client.performed) < ACTIONS and time.monotonic() < deadline and server.poll() is None:
            time.sleep(0.1)
        client.stop()
        for thread in threads:
            thread.join(timeout=10)
    finally:
        server.terminate()
        server.wait(timeout=30)
    log = log_path.read_text()
    assert len(client.performed) >= ACTIONS, log[-4000:]
    assert all(list(action) == [f"{joint}.pos" for joint in JOINTS] for action in client.performed)
    assert re.search(r"Loading pi0 from .* with \['--sdn.enable=true'", log)
    served = re.findall(r"Action chunk #\d+ generated", log)
    picks = re.findall(r"SDN picked \[\d\] of 4", log)
    assert len(served) >= 2 and len(picks) == len(served), log[-4000:]  # every chunk served was SDN's choice


def test_sdn_flags_are_split_from_the_server_flags(tmp_path, monkeypatch):
    server = import_in(tmp_path, monkeypatch, "lerobot_sdn.serving.policy_server")
    assert server.split_sdn_flags(["--port=9", "--sdn.enable=true", "--fps=5", "--sdn.num_samples=8"]) == (
        ["--port=9", "--fps=5"], ["--sdn.enable=true", "--sdn.num_samples=8"])


def test_a_bad_sdn_flag_fails_at_start_up_naming_the_field(tmp_path, monkeypatch):
    server = import_in(tmp_path, monkeypatch, "lerobot_sdn.serving.policy_server")
    with pytest.raises(Exception) as caught:
        server.main(["--port=1", "--sdn.num_samples=4", "--sdn.knn_k=9"])  # fails before binding the port
    assert "sdn.knn_k" in str(caught.value) + str(caught.value.__cause__ or "")


def test_sdn_flags_refuse_a_policy_type_without_sdn(tmp_path, monkeypatch):
    server_module = import_in(tmp_path, monkeypatch, "lerobot_sdn.serving.policy_server")
    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.helpers import RemotePolicyConfig

    server = server_module.SDNPolicyServer(PolicyServerConfig(), ["--sdn.enable=true"])
    request = SimpleNamespace(data=pickle.dumps(RemotePolicyConfig("act", "user/act", {}, 5)))
    with pytest.raises(ValueError, match="'act' has no SDN"):
        server.SendPolicyInstructions(request, SimpleNamespace(peer=lambda: "test"))
