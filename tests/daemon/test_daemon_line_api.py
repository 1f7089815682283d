"""A line daemon serves as a station daemon does (`cell.daemon.served`): its control API in a process of
its own, restarted after a kill -9 with an ``api_down`` alarm, and ``/api/status`` one versioned snapshot
of a line tick boundary, a command answered only after the snapshot that shows it."""

from __future__ import annotations

import os
import re
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from daemon_kit import DaemonProcess

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"
STATIONS = {"ur5", "scara", "amr"}


def _api_down(status: dict[str, Any]) -> list[dict[str, Any]]:
    return [a for entry in status["stations"].values() for a in entry["alarm_history"] if a["code"] == "api_down"]


@pytest.fixture
def line(tmp_path: Path) -> Iterator[DaemonProcess]:
    daemon = DaemonProcess(LINE, tmp_path).start()
    yield daemon
    daemon.stop()


def test_a_killed_api_process_of_a_line_comes_back_with_an_alarm_and_the_line_runs_on(line: DaemonProcess
                                                                                        ) -> None:
    before = line.wait_for("the API's process", lambda s: (s.get("control_api") or {}).get("up"), timeout_s=60)
    api = before["control_api"]
    assert api["restarts"] == 0 and api["pid"] != before["pid"]
    os.kill(api["pid"], signal.SIGKILL)
    after = line.wait_for("a new API process", lambda s: s["control_api"]["restarts"] == 1 and
                          s["control_api"]["up"] and bool(_api_down(s)), timeout_s=60)
    assert after["control_api"]["pid"] != api["pid"] and after["control_api"]["last_exit"] == -signal.SIGKILL
    assert after["pid"] == before["pid"]
    # The line ticked on meanwhile (each station's own tick count moved).
    assert all(after["stations"][k]["tick"] > before["stations"][k]["tick"] for k in STATIONS)
    (alarm,) = _api_down(after)
    assert alarm["alarm_class"] == "info" and alarm["source"] == "control_api"
    line.wait_for("the alarm cleared", lambda s: [a["cleared_time"] is not None for a in _api_down(s)] == [True])
    assert "the control API's process exited (code -9)" in line.log()
    # The alarm's log line names the station whose alarm it is (the line's first, its PackML unit).
    assert re.search(r"ur5: alarm #\d+ \[info\] control_api: the control API's process exited", line.log())
    # Commands work again (the token reached the new process) and reach every station.
    assert set(line.ok("reset")["stations"]) == STATIONS


def test_a_line_command_is_answered_after_the_snapshot_that_shows_it(line: DaemonProcess) -> None:
    first = line.wait_state("Stopped")
    assert isinstance(first["version"], int)
    line.ok("reset")
    status = line.status()   # the first read after the answer: never the state before the command
    assert {entry["state"] for entry in status["stations"].values()} <= {"Resetting", "Idle"}
    assert status["version"] > first["version"]
    line.wait_state("Idle", timeout_s=30)
    line.ok("start")
    assert {e["state"] for e in line.status()["stations"].values()} <= {"Starting", "Execute"}
    line.ok("hold")
    held = line.status()
    assert {entry["state"] for entry in held["stations"].values()} <= {"Holding", "Held"}
    # Each station's alarms, counters and figures came with its snapshot, as a station daemon's do.
    for key, entry in held["stations"].items():
        assert entry["key"] == key and "alarm_history" in entry and "counters" in entry
    # The stations share one log: each state change names its station.
    log = line.log()
    for key in STATIONS:
        assert f"{key}: state lifecycle: Stopped -> Resetting (Reset" in log
        assert f"{key}: state lifecycle: Execute -> Holding (Hold" in log
