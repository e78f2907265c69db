"""The addresses of the testbed link, IPv4 and IPv6 alike: a host name resolved for UDP as the
socket's family needs it (both ends resolve ``--peer`` as they resolve the address they bind),
addresses compared by host and port, and written as ``HOST:PORT`` or ``[HOST]:PORT``."""
import socket


def resolve(host, port, family=socket.AF_UNSPEC, passive=False):
    """(family, socket address) of ``host``:``port`` for UDP, the first that getaddrinfo gives (of
    ``family`` unless AF_UNSPEC; ``passive`` for an address to bind); OSError if there is none."""
    found = socket.getaddrinfo(host, port, family, socket.SOCK_DGRAM, 0, socket.AI_PASSIVE if passive else 0)
    family, _, _, _, address = found[0]
    return family, address


def same(a, b):
    """Whether two socket addresses are one host and port (an IPv6 one also has flow and scope)."""
    return a[:2] == b[:2]


def text(address):
    """``HOST:PORT``, with the host in brackets when it is an IPv6 address."""
    host, port = address[:2]
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
