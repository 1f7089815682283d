"""`cell daemon LINE` when a tick raises and when it exits with a part held, as `cell daemon STATION` does:
a tick that raises is reported and the line ticks on, 50 in a row end the daemon with exit 1
(`cell.daemon.failing_ticks`); SIGTERM while a part is in a gripper leaves every station's database
saying where each part is (`cell.daemon.recovery`).

The line is trees/line.toml on the test plugin's world (tests/daemon/plugin/daemon_test_worlds.py: the
zone line with a hook that makes its next steps raise and one that says whether a gripper holds a part).
"""

from __future__ import annotations

import signal
import sqlite3
import time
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


def _records(data_dir: Path) -> dict[str, list[tuple[str, str, str | None]]]:
    """Each station's part records (id, status, location), by station key."""
    found: dict[str, list[tuple[str, str, str | None]]] = {}
    for db in sorted(data_dir.glob("*-sim.sqlite")):
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5.0) as conn:
            station = conn.execute("SELECT station FROM parts LIMIT 1").fetchone()
            found[station[0] if station else db.stem] = conn.execute(
                "SELECT id, status, location FROM parts").fetchall()
    return found


def test_sigterm_with_a_part_held_leaves_every_station_saying_where_its_parts_are(tmp_path: Path) -> None:
    daemon = _daemon(tmp_path).start()
    try:
        daemon.ok("reset")
        daemon.wait_state("Idle")
        daemon.ok("start")
        daemon.wait_state("Execute")
        deadline = time.monotonic() + 60
        while not _world_hook(daemon, "ur5", "holds_part"):   # the UR5 has just picked a part
            assert time.monotonic() < deadline, "no part in the UR5's gripper within 60 s"
            time.sleep(0.02)
        daemon.ok("hold")
        daemon.wait_state("Held", timeout_s=30)
        holding = {key for key in STATIONS if _world_hook(daemon, key, "holds_part")}
        assert "ur5" in holding
        daemon.signal(signal.SIGTERM)
        assert daemon.wait() == 0
    finally:
        daemon.stop()
    records = _records(tmp_path / "data")
    every = [row for rows in records.values() for row in rows]
    assert every and all(status in ("done", "interrupted") for _, status, _ in every), records
    ur5 = [(part, where) for part, status, where in records["qc_line"] if status == "interrupted"]
    assert len(ur5) == 1 and ur5[0][1] == "gripper", records
    assert all(where for _, status, where in every if status == "interrupted"), records
    assert f"parts left unfinished: {ur5[0][0]}" in daemon.log()
    # The next start tells the operator where that part is, on the UR5's entry.
    again = DaemonProcess(daemon.station, tmp_path / "data", plugin=True, log_name="again.log").start()
    try:
        alarms = again.status()["stations"]["ur5"]["alarms"]
    finally:
        again.stop()
    assert [a["code"] for a in alarms] == ["interrupted_part"], alarms
    assert f"part {ur5[0][0]}" in alarms[0]["reason"] and "last known place: gripper" in alarms[0]["reason"]
