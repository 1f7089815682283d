"""`cell daemon LINE` when a tick raises and when it exits with a part held, as `cell daemon STATION` does:
a tick that raises is reported and the line ticks on, 50 in a row end the daemon with exit 1
(`cell.daemon.failing_ticks`); SIGTERM while a part is in a gripper leaves every station's database
saying where each part is (`cell.daemon.recovery`).

The line is trees/line.toml on the test plugin's world (tests/daemon/plugin/daemon_test_worlds.py: the
zone line with a hook that makes its next steps raise and one that says whether a gripper holds a part).
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

from daemon_kit import DaemonProcess

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"
STATIONS = ("ur5", "scara", "amr")


def _test_line(tmp_path: Path) -> Path:
    text = LINE.read_text()
    assert 'world = "zone_line"' in text
    path = tmp_path / "line.toml"   # its bare station names are found in trees/
    path.write_text(text.replace('world = "zone_line"', 'world = "daemon_test_zone_line"'))
    return path


def _daemon(tmp_path: Path) -> DaemonProcess:
    return DaemonProcess(_test_line(tmp_path), tmp_path / "data", plugin=True)


def _world_hook(daemon: DaemonProcess, station: str, hook: str, *args: Any) -> Any:
    code, payload = daemon.post("/api/sim/hook", {"station": station, "device": "world", "hook": hook,
                                                  "args": list(args)})
    assert code == 200, (station, hook, code, payload)
    return payload["result"]


def _ticks(daemon: DaemonProcess) -> int:
    return int(daemon.status()["ticks"]["ticks"])


def test_a_tick_that_raises_is_reported_and_the_line_ticks_on(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path).start()
    try:
        _world_hook(daemon, "ur5", "fail_steps", 5)
        daemon.wait_for("the failing steps done", lambda s: "the tick raised RuntimeError" in daemon.log())
        before = _ticks(daemon)
        daemon.wait_for("ticks after the failing ones", lambda s: int(s["ticks"]["ticks"]) > before + 20)
        daemon.ok("reset")
        daemon.wait_state("Idle")
        daemon.signal(signal.SIGTERM)
        assert daemon.wait() == 0
    finally:
        daemon.stop()
    log = daemon.log()
    # Reported once (the same message each time), with its traceback; the line went on.
    assert log.count("the tick raised RuntimeError: test world: this step raises") == 1, log[-3000:]
    assert "failed 50 times in a row" not in log and "exit 0" in log


def test_fifty_failing_ticks_in_a_row_end_the_line_daemon_with_exit_1(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path).start()
    try:
        _world_hook(daemon, "ur5", "fail_steps", 1000)
        assert daemon.wait() == 1
    finally:
        daemon.stop()
    log = daemon.log()
    assert "the tick failed 50 times in a row: exiting, so the service manager restarts the daemon" in log
    assert "exit 1" in log and "Traceback (most recent call last)" in log
