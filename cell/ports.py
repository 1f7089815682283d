"""A free TCP port on loopback for a server that another process will bind a moment later.

The usual way, binding port 0 and closing the socket, gives a port that is free at that instant
only, and it comes from the kernel's *ephemeral* range (Linux: ``net.ipv4.ip_local_port_range``,
32768-60999 by default; Windows and macOS: 49152-65535, IANA's dynamic range). That range is where
the kernel also places every other bind to port 0 and the local end of every outgoing connection.
A cell process takes a second or more to start before it binds the port it was given, and in that
time the port can be handed to someone else: a loaded test run saw a line's cell exit with "address
already in use" on its OPC UA port, taken while the other cell made its own sockets.

So the port is picked at random *below* the ephemeral range and checked free: the kernel never
hands those out on its own, so only a server configured with that very number can take it. The
lowest ports are left alone (fixed services sit there: 1883 MQTT, 4840 OPC UA, 5432, 8080, ...).
"""

from __future__ import annotations

import random
import socket
from pathlib import Path

from cell.errors import CellError

PORT_RANGE_FILE = Path("/proc/sys/net/ipv4/ip_local_port_range")
EPHEMERAL_LOWEST = 32768      # where no range file says otherwise: below both Linux's and IANA's ranges
LOWEST = 20000                # below this, ports a service is commonly configured on
TRIES = 200


def ephemeral_lowest(range_file: Path = PORT_RANGE_FILE) -> int:
    """The lowest port the kernel hands out on its own (bind to 0, outgoing connections)."""
    try:
        return min(int(field) for field in range_file.read_text(encoding="ascii").split()[:2])
    except (OSError, ValueError):
        return EPHEMERAL_LOWEST


def free_loopback_port(host: str = "127.0.0.1", *, rng: random.Random | None = None,
                       range_file: Path = PORT_RANGE_FILE) -> int:
    """A port on `host` that is free now and that the kernel will not give away on its own."""
    below = ephemeral_lowest(range_file)
    lowest = LOWEST if below - LOWEST >= 1000 else 1024
    if below - lowest < 100:
        raise CellError(f"no loopback port to pick: the kernel's ephemeral ports start at {below} "
                        f"({range_file}); give the port in the configuration")
    pick = rng if rng is not None else random.SystemRandom()   # never the station's seeded random
    for _ in range(TRIES):
        port = pick.randrange(lowest, below)
        if _free(host, port):
            return port
    raise CellError(f"no free loopback port between {lowest} and {below - 1} after {TRIES} tries")


def _free(host: str, port: int) -> bool:
    # Without SO_REUSEADDR: a port still in TIME_WAIT counts as taken, which only costs another try.
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True
