"""The addresses a policy server binds for its ``--host``, and whether its port is taken on any of them.

gRPC resolves ``localhost`` to both loopback addresses (``::1`` and ``127.0.0.1``, RFC 6761), whatever the
system's resolver says, and ``add_insecure_port`` succeeds when it binds any one of them: a second server on a
port that another one holds on ``127.0.0.1`` would start on ``::1`` alone, and the clients of ``localhost``
would be split between the two. So every address is checked before gRPC binds.
"""

from __future__ import annotations

import errno
import socket

from lerobot_sdn.plumbing.errors import SDNConfigError

LOOPBACK = ("127.0.0.1", "::1")


def host_addresses(host: str) -> list[str]:
    """The IP addresses ``host`` (a name, or an address, IPv6 with or without brackets) stands for: what this
    machine resolves it to and, for ``localhost``, both loopback addresses."""
    name = host.strip("[]")
    try:
        resolved = {info[4][0] for info in socket.getaddrinfo(name, None, type=socket.SOCK_STREAM)}
    except socket.gaierror as error:
        raise SDNConfigError("host", f"{host!r} does not resolve to an address here ({error.strerror})",
                             "pass --host=<an IP address of this machine>, localhost or 0.0.0.0") from None
    if name.lower() == "localhost" or name.lower().endswith(".localhost"):
        resolved |= set(LOOPBACK)
    return sorted(resolved)


def in_use(address: str, port: int) -> bool:
    """Whether a socket already listens on ``address:port``; an address this machine lacks (no IPv6) is not in
    use, and gRPC skips it too."""
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    try:
        probe = socket.socket(family, socket.SOCK_STREAM)
    except OSError:  # no such address family here
        return False
    with probe:
        # as gRPC binds: connections of a server that has stopped (TIME_WAIT) do not hold the port
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((address, port))
        except OSError as error:
            return error.errno == errno.EADDRINUSE
    return False


def grpc_address(host: str, port: int) -> str:
    """``host:port`` as gRPC reads it (an IPv6 address in brackets)."""
    return f"[{host}]:{port}" if ":" in host and not host.startswith("[") else f"{host}:{port}"


def check_port_free(host: str, port: int) -> None:
    """Raise :class:`SDNConfigError` naming the addresses of ``host`` on which ``port`` is in use."""
    taken = [address for address in host_addresses(host) if in_use(address, port)]
    if taken:
        raise SDNConfigError("port", f"cannot bind the policy server to {grpc_address(host, port)}: the port is "
                             f"in use on {', '.join(taken)} (another policy server?)",
                             "stop the process that holds it, or choose another --port")
