"""A udp_multicast group and port that no other test or parallel run on this host uses."""

import itertools
import os
import socket

_counter = itertools.count()


def unique_group() -> tuple[str, int]:
    """(IPv4 multicast group, free UDP port): the group from the process ID and a counter, the port
    one the kernel has just handed out."""
    n = os.getpid() * 64 + next(_counter)
    group = f"239.{(n >> 15) & 0xFF}.{(n >> 7) & 0xFF}.{(n & 0x7F) + 1}"  # the last octet never 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("", 0))
        port = s.getsockname()[1]
    return group, port
