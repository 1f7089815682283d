"""Fixtures of the daemon tests: a daemon subprocess on the gated test station, shared by the tests
that only drive its lifecycle and API (each leaves it in Stopped)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from daemon_kit import STATIONS, DaemonProcess, systemd_socket


@pytest.fixture(scope="session")
def notify_socket(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[list[str], Path]]:
    """A stand-in for systemd's $NOTIFY_SOCKET (`daemon_kit.systemd_socket`): what it heard, and its path."""
    path = tmp_path_factory.mktemp("notify") / "notify.sock"
    with systemd_socket(path) as heard:
        yield heard, path


@pytest.fixture(scope="session")
def gated(tmp_path_factory: pytest.TempPathFactory,
          notify_socket: tuple[list[str], Path]) -> Iterator[DaemonProcess]:
    """The gated station under a daemon, as systemd would run it (notify socket, 0.4 s watchdog)."""
    daemon = DaemonProcess(STATIONS / "gated.toml", tmp_path_factory.mktemp("gated"),
                           env={"NOTIFY_SOCKET": str(notify_socket[1]), "WATCHDOG_USEC": "400000"})
    daemon.start()
    yield daemon
    daemon.stop()
