"""`cell line trees/line.toml --sim --mqtt URL`: the QC cell (the UR5 quality station with its SCARA
neighbour, one collision zone) and the AMR cell run as two processes under the supervisor, the accepted
parts handed over from the QC cell's exit to the AMR cell's dock through a real Mosquitto, until the AMR
has delivered --parts parts; then everything stops and exits 0, and every part the QC cell recorded has
a complete genealogy (handed over and delivered, rejected at the QC station, or still in the buffer).

The issue's 50 parts take about 12-20 min of wall time here (the line's cycle is 12-20 s on the
station clock, which runs at the wall's pace); the test runs PARTS of them, the same path end to end."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from handoff_check import account, rows
from line_kit import Supervisor, free_port, pid_alive
from mosquitto_kit import Broker, need_mosquitto

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"
PARTS = 4


@pytest.fixture
def broker(tmp_path: Path) -> Iterator[Broker]:
    need_mosquitto()
    broker = Broker(tmp_path / "broker", free_port())
    broker.start()
    yield broker
    broker.stop()


def test_the_qc_cell_hands_its_parts_to_the_amr_cell_end_to_end(tmp_path: Path, broker: Broker) -> None:
    line = Supervisor(LINE, tmp_path, "--parts", str(PARTS), "--max-run-s", "900", "--mqtt", broker.url).start()
    try:
        status = line.until(lambda s: s["running"] and all(c["reachable"] for c in s["cells"].values()),
                            "both cells reachable and started", 300)
        pids = {name: c["pid"] for name, c in status["cells"].items()}
        assert set(pids) == {"qc", "amr"} and len(set(pids.values())) == 2
        assert status["cells"]["qc"]["stations"] == ["ur5", "scara"]
        assert line.proc is not None
        assert line.proc.wait(900) == 0                  # --parts reached at the AMR: the line stopped
        assert not any(pid_alive(p) for p in pids.values())
    finally:
        line.kill_all()
    cells = tmp_path / "line" / "line"
    qc_db, amr_db = cells / "qc" / "qc_line-sim.sqlite", cells / "amr" / "line_amr-sim.sqlite"
    delivered = rows(amr_db, "SELECT json_extract(data, '$.part'), json_extract(data, '$.source.record') "
                             "FROM parts WHERE status = 'done'")
    assert len(delivered) >= PARTS
    qc_records = {str(r[0]): (str(r[1]), str(r[2])) for r in rows(qc_db, "SELECT id, status, verdict FROM parts")}
    for part, source in delivered:
        assert part == f"qc:{source}" and qc_records[str(source)] == ("done", "accept")
    result = account(LINE, cells, "qc", qc_db, amr_db)
    assert result.lost == [] and result.duplicated == [] and result.other == []
    assert result.complete >= PARTS and len(result.in_buffer) + len(result.in_outbox) <= 3   # [cells.qc] buffer
    assert len(result.in_work) <= 1                                                # on the AMR at the stop
    assert result.cut_after_handover == []            # qc_line.xml finishes a record before it hands the part over
    # A rejected part's genealogy ends at the QC station, complete; the command says so.
    rejected = [rid for rid, (status_, verdict) in qc_records.items() if status_ == "done" and verdict == "reject"]
    for rid in [*rejected[:1], str(delivered[0][1])]:
        out = subprocess.run([sys.executable, "-m", "cell", "parts", "--genealogy", f"qc:{rid}", "--line", str(LINE),
                              "--sim", "--data-dir", str(cells), "--json"], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        g = json.loads(out.stdout)
        assert g["complete"] and g["records"][0]["record"] == rid
    log = line.tail(200)
    assert "started (amr -> qc)" in log and "cell qc: exited 0" in log and "cell amr: exited 0" in log
