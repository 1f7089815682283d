"""`cell daemon LINE`: a line file under the daemon, each station its own PackML state machine and tree;
commands from the control API reach every station, SIGTERM stops them all and the daemon exits 0 with
every part record accounted for; systemd hears it as it hears one station."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from daemon_kit import DaemonProcess, systemd_socket

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"


def _open_records(data_dir: Path) -> list[tuple[str, str]]:
    rows: list[tuple[str, str]] = []
    for db in sorted(data_dir.glob("*-sim.sqlite")):
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5.0) as conn:
            rows += conn.execute("SELECT id, status FROM parts WHERE status = 'in_progress'").fetchall()
    return rows


def test_a_line_runs_under_the_daemon_and_hold_and_sigterm_reach_every_station(tmp_path: Path) -> None:
    with systemd_socket(tmp_path / "notify.sock") as heard:
        pid = _run_the_line(tmp_path)
    # As systemd runs it (Type=notify, WatchdogSec): ready once it listens, the line's state, the pings,
    # and the way out.
    assert "READY=1" in heard and "STATUS=line: Stopped" in heard and "WATCHDOG=1" in heard
    assert "STATUS=Idle" in heard and "STATUS=Execute" in heard and "STATUS=Held" in heard
    assert heard.index("READY=1") < heard.index("STATUS=Idle") < heard.index("STOPPING=1")
    assert f"MAINPID={pid}" in heard


def _run_the_line(tmp_path: Path) -> int:
    """The line's run under the daemon; its pid."""
    daemon = DaemonProcess(LINE, tmp_path, env={"NOTIFY_SOCKET": str(tmp_path / "notify.sock"),
                                                "WATCHDOG_USEC": "1000000"}).start()
    assert daemon.proc is not None
    pid = daemon.proc.pid
    try:
        status = daemon.status()
        assert status["line"] == "line" and status["state"] == "Stopped"
        assert set(status["stations"]) == {"ur5", "scara", "amr"}
        reply = daemon.ok("reset")
        assert set(reply["stations"]) == {"ur5", "scara", "amr"}
        daemon.wait_state("Idle")
        daemon.ok("start")
        daemon.wait_state("Execute")
        # Parts flow through the line: the SCARA's first part is unloaded into the shared zone.
        daemon.wait_for("a part in flight", lambda s: any(
            s["stations"][k]["tree"]["active"] for k in ("ur5", "scara")), timeout_s=30)
        daemon.ok("hold")
        held = daemon.wait_state("Held", timeout_s=30)
        assert {s["state"] for s in held["stations"].values()} == {"Held"}
        code, refused = daemon.command("start")
        assert code == 409 and "not allowed in Held" in str(refused)
        daemon.signal(signal.SIGTERM)
        assert daemon.wait() == 0
    finally:
        daemon.stop()
    log = daemon.log()
    assert "line: Held -> Stopped" in log and "exit 0" in log
    assert _open_records(tmp_path) == []    # an unfinished part is marked interrupted, never left in progress
    return pid


def test_a_line_daemon_refuses_db_as_cell_run_does(tmp_path: Path) -> None:
    env = {**os.environ, "CELL_DATA_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-m", "cell", "daemon", str(LINE), "--sim", "--port", "0",
                          "--db", str(tmp_path / "parts.sqlite")], capture_output=True, text=True, env=env,
                         timeout=120)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert "--db names one station's database; a line keeps one per station" in out.stderr
    assert not (tmp_path / "parts.sqlite").exists() and list(tmp_path.glob("*.sqlite")) == []


def _daemon_lines(data_dir: Path) -> dict[str, dict[str, Any]]:
    """Each station database's daemon line (cell.daemon.recovery.StatePersistence), by file name."""
    lines: dict[str, dict[str, Any]] = {}
    for db in sorted(data_dir.glob("*-sim.sqlite")):
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5.0) as conn:
            row = conn.execute("SELECT state FROM station_state").fetchone()
        if row:
            lines[db.name] = dict(json.loads(row[0]))
    return lines


def test_a_killed_line_daemon_says_when_it_died_for_every_station(tmp_path: Path) -> None:
    first = DaemonProcess(LINE, tmp_path).start()
    try:
        # Stopped from the start, no state change since: only a heartbeat moves each time of life on.
        deadline = time.monotonic() + 60
        lines = _daemon_lines(tmp_path)
        while time.monotonic() < deadline and not (len(lines) == 3 and all(
                float(one["wall"]) > float(one["state_since_wall"]) + 4 for one in lines.values())):
            time.sleep(0.2)
            lines = _daemon_lines(tmp_path)
        assert len(lines) == 3 and all(float(one["wall"]) > float(one["state_since_wall"]) + 4
                                       for one in lines.values()), lines
        first.kill9()
        killed = time.time()
    finally:
        first.stop()
    again = DaemonProcess(LINE, tmp_path, log_name="again.log").start()
    try:
        unclean = {a["station"]: a for a in again.status()["alarms"] if a["code"] == "unclean_exit"}
        # GET /api/alarms in one station's shape, over the stations: each alarm names its station
        alarms = again.get("/api/alarms")
    finally:
        again.stop()
    assert set(alarms) == {"active", "history", "wall_origin", "counts", "shelf"}
    listed = {a["station"] for a in alarms["active"] if a["code"] == "unclean_exit"}
    assert listed == {"ur5", "scara", "amr"}
    assert all("cause_present" in a and "consequences" in a and a["caused_by"] is None for a in alarms["active"])
    assert alarms["counts"]["per_code"].get("unclean_exit") == 3 and alarms["counts"]["total"] >= 3
    assert set(unclean) == {"ur5", "scara", "amr"}
    earliest = min(float(one["wall"]) for one in lines.values())
    for alarm in unclean.values():
        assert earliest <= alarm["data"]["last_alive_wall"] <= killed
        assert "in state Stopped (since " in alarm["reason"] and "; last heard of at " in alarm["reason"]
