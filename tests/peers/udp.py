"""A udp_multicast group and port no other test, lane or parallel run on this host uses."""

import itertools
import os
import socket

_counter = itertools.count()


def unique_group() -> tuple[str, int]:
    """(IPv4 multicast group, free UDP port): the group from the process ID and a counter, the port
    one the kernel has just handed out."""
    n = os.getpid() * 64 + next(_counter)
    group = f"239.{(n >> 16) & 0xFF}.{(n >> 8) & 0xFF}.{n & 0xFF or 1}"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        port = s.getsockname()[1]
    return group, port
