"""`cell.ports`: a loopback port for a server another process binds later, out of the kernel's own range."""

from __future__ import annotations

import random
import socket
from pathlib import Path

import pytest

from cell.errors import CellError
from cell.ports import LOWEST, PORT_RANGE_FILE, ephemeral_lowest, free_loopback_port


def _range_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ip_local_port_range"
    path.write_text(text, encoding="ascii")
    return path


def test_a_port_is_never_one_the_kernel_hands_out_on_its_own() -> None:
    """The race a loaded run met: a port found by binding 0 is in the ephemeral range, where the
    kernel puts every other bind to 0 and every outgoing connection, so it can be gone by the time
    the cell process binds it. None of those can land on the ports picked here."""
    below = ephemeral_lowest()
    kernel_given = set()
    for _ in range(50):
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            kernel_given.add(sock.getsockname()[1])
    assert min(kernel_given) >= below        # what the kernel gives is in its range, as the module assumes
    picked = [free_loopback_port() for _ in range(50)]
    assert all(LOWEST <= port < below for port in picked)
    for port in picked[:5]:                  # and each is free: a server binds it
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", port))


def test_a_port_taken_by_a_server_is_passed_over() -> None:
    first = random.Random(7).randrange(LOWEST, ephemeral_lowest())
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", first))
        taken.listen()
        port = free_loopback_port(rng=random.Random(7))
    assert port != first


def test_the_range_is_read_from_the_kernel_and_falls_back_where_there_is_none(tmp_path: Path) -> None:
    assert ephemeral_lowest(_range_file(tmp_path, "40000\t60999\n")) == 40000
    assert ephemeral_lowest(tmp_path / "absent") == 32768            # no /proc (macOS, Windows): IANA's and Linux's
    assert ephemeral_lowest(_range_file(tmp_path, "garbage")) == 32768
    port = free_loopback_port(range_file=_range_file(tmp_path, "25000 60999"))
    assert LOWEST <= port < 25000
    if PORT_RANGE_FILE.exists():
        assert ephemeral_lowest() == int(PORT_RANGE_FILE.read_text().split()[0])


def test_a_kernel_that_keeps_almost_every_port_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(CellError, match="give the port in the configuration"):
        free_loopback_port(range_file=_range_file(tmp_path, "1100 65535"))
