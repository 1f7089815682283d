"""Shared by the plant tests: the test station, a free loopback port, and the daemon tests' kit on the path."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
STATION = HERE / "stations" / "unit.toml"
if str(HERE.parent / "daemon") not in sys.path:
    sys.path.insert(0, str(HERE.parent / "daemon"))

from daemon_kit import DaemonProcess  # noqa: E402   (tests/daemon: a cell daemon subprocess)

from cell.ports import free_loopback_port as free_port  # noqa: E402

__all__ = ["HERE", "STATION", "DaemonProcess", "free_port"]


