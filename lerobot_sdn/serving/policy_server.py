"""lerobot's async-inference policy server with the SDN plugin loaded and server-wide SDN settings.

    python -m lerobot_sdn.serving.policy_server --host=0.0.0.0 --port=8080 --fps=30 \\
        --sdn.enable=true --sdn.num_samples=12 [--sdn.* ...]

lerobot's own ``python -m lerobot.async_inference.policy_server`` imports no plugin, so a client asking it for
a pi0 checkpoint gets lerobot's PI0 and its ``--sdn.*`` settings do not exist. This entry point is lerobot's
server (its gRPC service, observation queue and chunk timing, unchanged) with two differences: importing it
registers the plugin, and every policy a client asks for is loaded with the ``--sdn.*`` flags given here,
layered as everywhere else in the plugin: defaults < the checkpoint's ``sdn_config.json`` < these flags.
The robot side is lerobot's unchanged ``python -m lerobot.async_inference.robot_client``.
"""

import json
import logging
import pickle  # nosec: lerobot's async-inference protocol pickles the policy instructions
import sys
import typing
from collections.abc import Sequence
from concurrent import futures
from dataclasses import dataclass
from typing import Any

import draccus
import grpc
import lerobot.policies as lerobot_policies
from draccus.utils import DecodingError, DraccusException
from lerobot.async_inference.configs import PolicyServerConfig
from lerobot.async_inference.constants import SUPPORTED_POLICIES
from lerobot.async_inference.helpers import RemotePolicyConfig
from lerobot.async_inference.policy_server import PolicyServer
from lerobot.configs.policies import PreTrainedConfig
from lerobot.transport import services_pb2, services_pb2_grpc  # type: ignore[attr-defined]
from lerobot.utils.import_utils import register_third_party_plugins

from lerobot_sdn.core.setting_checks import check_field_values, type_name
from lerobot_sdn.plumbing.errors import SDNConfigError, find_config_error, reports_config_errors
from lerobot_sdn.plumbing.persistence import SDN_FLAG_PREFIX, load_sdn_config
from lerobot_sdn.policies.common import SDNConfigFields
from lerobot_sdn.serving.addresses import check_port_free, grpc_address

logger = logging.getLogger("lerobot_sdn")

REPLAN_FLAG = f"{SDN_FLAG_PREFIX}masking.replan_every="


def split_sdn_flags(args: Sequence[str]) -> tuple[list[str], list[str]]:
    """``(server flags, --sdn.* flags)`` of a command line, each in its original order."""
    sdn = [arg for arg in args if arg.startswith(SDN_FLAG_PREFIX)]
    return [arg for arg in args if not arg.startswith(SDN_FLAG_PREFIX)], sdn


class SDNPolicyServer(PolicyServer):
    """lerobot's ``PolicyServer`` that loads each requested policy with the server's ``--sdn.*`` flags."""

    def __init__(self, config: PolicyServerConfig, sdn_flags: Sequence[str] = ()) -> None:
        super().__init__(config)
        self.sdn_flags = list(sdn_flags)

    def SendPolicyInstructions(self, request, context):  # noqa: N802 (gRPC method name)
        """Load the policy a client asks for, as lerobot's server does, with ``sdn_flags`` applied."""
        if not self.running:
            self.logger.warning("Server is not running. Ignoring policy instructions.")
            return services_pb2.Empty()
        specs = pickle.loads(request.data)  # nosec: see the import
        if not isinstance(specs, RemotePolicyConfig):
            raise TypeError(f"Policy specs must be a RemotePolicyConfig. Got {type(specs)}")
        if specs.policy_type not in SUPPORTED_POLICIES:
            raise ValueError(f"Policy type {specs.policy_type} not supported. Supported policies: "
                             f"{SUPPORTED_POLICIES}")
        has_sdn = issubclass(PreTrainedConfig.get_choice_class(specs.policy_type), SDNConfigFields)
        if self.sdn_flags and not has_sdn:
            raise ValueError(f"this server applies {self.sdn_flags} to every policy, but policy type "
                             f"{specs.policy_type!r} has no SDN; serve it without --sdn.* flags")
        self.logger.info(f"Loading {specs.policy_type} from {specs.pretrained_name_or_path} on {specs.device} "
                         f"with {self.sdn_flags or 'no --sdn.* flags'} for {context.peer()}")
        try:
            config = PreTrainedConfig.from_pretrained(specs.pretrained_name_or_path,
                                                      cli_overrides=self.sdn_flags)
            if config.type != specs.policy_type:
                raise SDNConfigError("policy_type", f"the client asks for {specs.policy_type!r}, but "
                                     f"{specs.pretrained_name_or_path} is a {config.type!r} checkpoint",
                                     f"start the robot client with --policy_type={config.type}")
        except SDNConfigError as error:  # the checkpoint's settings with these flags: this client's problem
            line = error.spelled_for(SDN_FLAG_PREFIX).line()
            self.logger.error(f"refusing {specs.pretrained_name_or_path} for {context.peer()}: {line}")
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, line)
        replan_given = any(flag.startswith(REPLAN_FLAG) for flag in self.sdn_flags)
        if has_sdn and config.sdn.masking.source != "observation" and not replan_given:
            # every observation the server receives yields a chunk, so object masks are refreshed on every call
            config.sdn.masking.replan_every = 1
        policy_class = lerobot_policies.get_policy_class(specs.policy_type)
        policy = policy_class.from_pretrained(specs.pretrained_name_or_path, config=config)
        policy.to(specs.device)
        device = {"device": specs.device}
        # looked up when called: the plugin's masking step reaches processors by rebinding this function there
        self.preprocessor, self.postprocessor = lerobot_policies.make_pre_post_processors(
            policy.config,
            pretrained_path=specs.pretrained_name_or_path,
            preprocessor_overrides={"device_processor": device,
                                    "rename_observations_processor": {"rename_map": specs.rename_map}},
            postprocessor_overrides={"device_processor": device},
        )
        self.device = specs.device
        self.policy_type = specs.policy_type
        self.lerobot_features = specs.lerobot_features
        self.actions_per_chunk = specs.actions_per_chunk
        self.policy = policy
        return services_pb2.Empty()


def start_server(config: PolicyServerConfig, sdn_flags: Sequence[str] = ()) -> tuple[grpc.Server, SDNPolicyServer]:
    """Bind ``config.host:config.port`` and start serving, as lerobot's ``serve`` does; returns at once.

    gRPC binds with ``SO_REUSEPORT`` by default, so a second server on a port in use would start and take a
    share of the clients, with its own SDN settings; this one refuses the port instead, on every address of
    the host (:mod:`lerobot_sdn.serving.addresses`).
    """
    check_port_free(config.host, config.port)
    policy_server = SDNPolicyServer(config, sdn_flags)
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=4), options=[("grpc.so_reuseport", 0)])
    services_pb2_grpc.add_AsyncInferenceServicer_to_server(policy_server, server)
    try:
        bound = server.add_insecure_port(grpc_address(config.host, config.port))
    except RuntimeError:  # newer gRPC raises where older returns 0
        bound = 0
    if bound == 0:
        raise SDNConfigError("host", f"cannot bind the policy server to {grpc_address(config.host, config.port)}: "
                             "no address of the host is available here",
                             "pass --host=<an IP address of this machine>, localhost or 0.0.0.0")
    server.start()
    logger.info("SDN policy server on %s:%s, SDN flags %s", config.host, config.port, list(sdn_flags))
    return server, policy_server


@dataclass
class ServerFlags(PolicyServerConfig):
    """lerobot's server settings, whose invalid values end the server with one line that names the flag
    (lerobot raises a bare ``ValueError``, divides by ``fps=0`` and lets NaN through)."""

    def __post_init__(self) -> None:
        check_field_values(self, "", flag_prefix="--")
        if not 1 <= self.port <= 65535:
            raise SDNConfigError("port", f"must be in [1, 65535], got {self.port}", "choose another --port")
        for name, lowest in (("fps", 1), ("inference_latency", 0), ("obs_queue_timeout", 0)):
            if getattr(self, name) < lowest:
                raise SDNConfigError(name, f"must be at least {lowest}, got {getattr(self, name)}",
                                     f"set --{name}={lowest} or more")
        super().__post_init__()


def _quoted_host(arg: str) -> str:
    """``--host=<host>`` with the host as a quoted string, brackets of an IPv6 address dropped: draccus reads
    values as YAML, where ``[::]`` is a broken list and ``::`` a mapping."""
    host = arg.removeprefix("--host=")
    if host == arg or host.startswith(('"', "'")):
        return arg
    return f"--host={json.dumps(host.removeprefix('[').removesuffix(']'))}"


def parse_server_flags(args: Sequence[str]) -> PolicyServerConfig:
    """lerobot's server flags (``--host``, ``--port``, ``--fps``, ...) as its config; every invalid one is an
    :class:`SDNConfigError` naming it."""
    args = [_quoted_host(arg) for arg in args]
    try:
        return draccus.parse(ServerFlags, args=args, exit_on_error=False)
    except DecodingError as error:  # a value of the wrong type
        name = ".".join(error.key_path)
        kind = type_name(typing.get_type_hints(ServerFlags).get(name, Any))
        raise SDNConfigError(name, error.message, f"set --{name} to {kind}") from None
    except DraccusException as error:
        config_error = find_config_error(error)
        if config_error is not None:
            raise config_error from None
        raise SDNConfigError("flags", str(error),
                             "see --help for the server's flags and --sdn.* for SDN's") from None


def main(args: Sequence[str] | None = None) -> None:
    """Run the server: lerobot's server flags (``--host``, ``--port``, ``--fps``, ...) plus ``--sdn.*``."""
    server_args, sdn_flags = split_sdn_flags(sys.argv[1:] if args is None else args)
    # bad flags fail now, naming the field, not when a client connects
    config = parse_server_flags(server_args)
    if any(flag.startswith(f"{SDN_FLAG_PREFIX}record_candidates") for flag in sdn_flags):
        raise SDNConfigError("sdn.record_candidates", "only lerobot-eval writes sdn_candidates.jsonl; the "
                             "policy server would ignore it", "drop --sdn.record_candidates")
    load_sdn_config(None, sdn_flags)
    register_third_party_plugins()  # the other installed lerobot plugins, as lerobot's CLIs load them
    server, _ = start_server(config, sdn_flags)
    server.wait_for_termination()


cli = reports_config_errors(main, flag_prefix=SDN_FLAG_PREFIX)
"""Console entry point: :func:`main`, ending with one line on an invalid setting or an unavailable port."""

if __name__ == "__main__":
    cli()
