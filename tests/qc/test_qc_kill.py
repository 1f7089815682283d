"""Killing `cell run qc_station --sim` (SIGKILL) in the middle of a cycle loses no finished part record,
and the part that was in progress is reported interrupted, with its last step and place, when the
database is opened again (as a restarted station does)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from cell.records import PartRecords


def _rows(db: Path) -> list[tuple[str, str, str | None, str | None, str | None]]:
    if not db.exists():
        return []
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0)
        try:
            return con.execute("SELECT id, status, last_step, verdict, destination FROM parts ORDER BY id").fetchall()
        finally:
            con.close()
    except sqlite3.OperationalError:
        return []       # the writer is creating the schema


def test_sigkill_mid_cycle_keeps_finished_records_and_marks_the_part_in_progress(tmp_path: Path) -> None:
    db = tmp_path / "qc.sqlite"
    env = {**os.environ, "CELL_DATA_DIR": str(tmp_path)}
    proc = subprocess.Popen([sys.executable, "-m", "cell", "run", "qc_station", "--sim", "--parts", "40",
                             "--db", str(db), "--quiet"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    seen: list[tuple[str, str, str | None, str | None, str | None]] = []
    try:
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline and proc.poll() is None:
            rows = _rows(db)
            done = [r for r in rows if r[1] == "done"]
            open_ = [r for r in rows if r[1] == "in_progress"]
            # Mid-cycle: a few parts finished and one carried or measured, not yet put down.
            if len(done) >= 3 and len(open_) == 1 and open_[0][2] in ("picked", "measured", "routed"):
                seen = rows
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.02)
    finally:
        if proc.poll() is None and not seen:
            proc.kill()
        proc.wait(timeout=30)
        assert proc.stdout is not None and proc.stderr is not None
        proc.stdout.close()
        proc.stderr.close()
    assert seen, "the run never reached the middle of a cycle with three parts done"
    assert proc.returncode == -signal.SIGKILL
    after = _rows(db)
    finished_before = [r for r in seen if r[1] == "done"]
    # Every record that was finished before the kill is there, unchanged.
    assert [r for r in after if r[0] in {f[0] for f in finished_before}] == finished_before
    assert all(r[3] in ("accept", "reject") and r[4] for r in finished_before)
    # One part was in flight when the process died (the one seen, or the next if the killed process
    # got a little further than the snapshot).
    in_flight = [r for r in after if r[1] == "in_progress"]
    assert len(in_flight) == 1
    # Opening the database again (a station restart) marks it interrupted, with what is known of it.
    records = PartRecords(db, "qc_station", sim=True)
    try:
        (recovered,) = records.recovered
        assert recovered.id == in_flight[0][0] and recovered.last_step == in_flight[0][2]
        place = {"seen": "feeder", "located": "feeder", "picked": "gripper", "measured": "gripper",
                 "routed": "gripper"}
        assert recovered.location == place[recovered.last_step or ""]
        assert recovered.located is not None or recovered.last_step == "seen"
        assert [p.id for p in records.parts(status="interrupted")] == [recovered.id]
    finally:
        records.close()
    listed = json.loads(subprocess.run([sys.executable, "-m", "cell", "parts", "--db", str(db), "--json"],
                                       capture_output=True, text=True, check=True, env=env).stdout)
    statuses = {p["id"]: p["status"] for p in listed}
    assert statuses[recovered.id] == "interrupted"
    assert all(statuses[r[0]] == "done" for r in finished_before)
