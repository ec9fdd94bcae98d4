"""The policy server answers a client whose checkpoint and the server's ``--sdn.*`` flags make invalid
settings with the setting's one line as a gRPC error, and keeps serving."""

import importlib
import pickle
from types import SimpleNamespace

import grpc
import pytest


class Aborted(Exception):
    pass


class RecordingContext:
    """What gRPC hands a servicer: ``abort`` ends the call with a status and details."""

    def __init__(self):
        self.aborted = None

    def peer(self):
        return "test client"

    def abort(self, code, details):
        self.aborted = (code, details)
        raise Aborted(details)


def test_invalid_settings_for_a_clients_checkpoint_abort_that_call(tiny_checkpoints, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # lerobot's async-inference modules write logs/ into the working directory
    server_module = importlib.import_module("lerobot_sdn.serving.policy_server")
    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.helpers import RemotePolicyConfig

    # valid on their own (the checkpoint might set knn_k), invalid with this checkpoint's defaults (knn_k=6)
    server = server_module.SDNPolicyServer(PolicyServerConfig(), ["--sdn.enable=true", "--sdn.num_samples=4"])
    specs = RemotePolicyConfig("pi0", str(tiny_checkpoints["pi0"]), {}, 5)
    request = SimpleNamespace(data=pickle.dumps(specs))
    context = RecordingContext()
    with pytest.raises(Aborted):
        server.SendPolicyInstructions(request, context)
    code, details = context.aborted
    assert code == grpc.StatusCode.INVALID_ARGUMENT
    assert details.startswith("sdn.knn_k: must be in [1, num_samples - 1] = [1, 3], got 6")
    assert server.policy is None  # nothing was loaded for this client
