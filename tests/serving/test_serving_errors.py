"""The policy server answers a client whose checkpoint and the server's ``--sdn.*`` flags make invalid
settings, or whose policy type is not its checkpoint's, with one line as a gRPC error, and keeps serving; its
own flags are refused at start-up with one line."""

import dataclasses
import importlib
import pickle
import typing
from types import SimpleNamespace

import grpc
import pytest

from lerobot_sdn.plumbing.errors import SDNConfigError
from lerobot_sdn.serving.addresses import host_addresses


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
    # the fix names the server's own flags, not lerobot's --policy.sdn.*
    assert details == ("sdn.knn_k: must be in [1, num_samples - 1] = [1, 3], got 6; lower --sdn.knn_k or raise "
                       "--sdn.num_samples")
    assert server.policy is None  # nothing was loaded for this client


def test_a_client_asking_for_another_policy_type_than_its_checkpoints_is_refused(tiny_checkpoints, tmp_path,
                                                                                 monkeypatch):
    monkeypatch.chdir(tmp_path)
    server_module = importlib.import_module("lerobot_sdn.serving.policy_server")
    from lerobot.async_inference.configs import PolicyServerConfig
    from lerobot.async_inference.helpers import RemotePolicyConfig

    server = server_module.SDNPolicyServer(PolicyServerConfig(), ["--sdn.enable=true", "--sdn.corruption=state"])
    checkpoint = tiny_checkpoints["pi0"]
    request = SimpleNamespace(data=pickle.dumps(RemotePolicyConfig("pi05", str(checkpoint), {}, 5)))
    context = RecordingContext()
    with pytest.raises(Aborted):
        server.SendPolicyInstructions(request, context)
    line = (f"policy_type: the client asks for 'pi05', but {checkpoint} is a 'pi0' checkpoint; start the robot "
            "client with --policy_type=pi0")
    assert context.aborted == (grpc.StatusCode.INVALID_ARGUMENT, line)
    assert server.policy is None


SERVER_FLOATS = ["inference_latency", "obs_queue_timeout"]


def test_the_table_holds_every_float_flag_of_the_server(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from lerobot.async_inference.configs import PolicyServerConfig

    hints = typing.get_type_hints(PolicyServerConfig)
    floats = [field.name for field in dataclasses.fields(PolicyServerConfig) if hints[field.name] is float]
    assert sorted(SERVER_FLOATS) == sorted(floats)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize("name", SERVER_FLOATS)
def test_the_servers_float_flags_refuse_nan_and_inf(name, value, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    server_module = importlib.import_module("lerobot_sdn.serving.policy_server")
    with pytest.raises(SDNConfigError) as caught:
        server_module.parse_server_flags([f"--{name}={value}"])
    assert caught.value.line() == (f"{name}: must be a finite number, got {float(value)}; set --{name} to a finite "
                                   "number")


@pytest.mark.parametrize(("flag", "line"), [
    ("--fps=nan", "fps: Couldn't parse 'nan' into an int; set --fps to an int"),
    ("--fps=0", "fps: must be at least 1, got 0; set --fps=1 or more"),
    ("--port=0", "port: must be in [1, 65535], got 0; choose another --port"),
    ("--inference_latency=-1", "inference_latency: must be at least 0, got -1.0; set --inference_latency=0 or more"),
])
def test_the_servers_other_invalid_flags_are_one_line(flag, line, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    server_module = importlib.import_module("lerobot_sdn.serving.policy_server")
    with pytest.raises(SDNConfigError) as caught:
        server_module.parse_server_flags([flag])
    assert caught.value.line() == line


@pytest.mark.parametrize(("flag", "host"), [("--host=[::]", "::"), ("--host=::", "::"), ("--host=[::1]", "::1"),
                                            ("--host=localhost", "localhost")])
def test_an_ipv6_host_parses_with_or_without_brackets(flag, host, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    server_module = importlib.import_module("lerobot_sdn.serving.policy_server")
    assert server_module.parse_server_flags([flag]).host == host


def test_localhost_stands_for_both_loopback_addresses():
    assert {"127.0.0.1", "::1"} <= set(host_addresses("localhost"))
    assert host_addresses("127.0.0.1") == ["127.0.0.1"]
