"""Fixtures of the daemon tests: a daemon subprocess on the gated test station, shared by the tests
that only drive its lifecycle and API (each leaves it in Stopped)."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from daemon_kit import STATIONS, DaemonProcess


@pytest.fixture(scope="session")
def notify_socket(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[socket.socket, Path]]:
    """A datagram socket standing in for systemd's $NOTIFY_SOCKET."""
    path = tmp_path_factory.mktemp("notify") / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(10.0)
    yield sock, path
    sock.close()


@pytest.fixture(scope="session")
def gated(tmp_path_factory: pytest.TempPathFactory,
          notify_socket: tuple[socket.socket, Path]) -> Iterator[DaemonProcess]:
    """The gated station under a daemon, as systemd would run it (notify socket, 0.4 s watchdog)."""
    daemon = DaemonProcess(STATIONS / "gated.toml", tmp_path_factory.mktemp("gated"),
                           env={"NOTIFY_SOCKET": str(notify_socket[1]), "WATCHDOG_USEC": "400000"})
    daemon.start()
    yield daemon
    daemon.stop()
