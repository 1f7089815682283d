"""A recording of the QC station itself (`cell run qc_station --sim --record`): both cameras' frames, the
Mako's mount in the 3D view, and every verdict in the recording matching the part's record in SQLite."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest
from recording_kit import verify

from cell.cli.main import main
from cell.recording.readback import Segment, read_segment


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Segment, Path]:
    tmp = tmp_path_factory.mktemp("qc_rec")
    db = tmp / "qc.sqlite"
    assert main(["run", "qc_station", "--sim", "--parts", "3", "--quiet", "--json", "--db", str(db),
                 "--record", str(tmp / "qc.rrd")]) == 0
    (path,) = sorted(tmp.glob("qc-*.rrd"))
    assert verify(path).returncode == 0
    return read_segment(path), db


def test_both_cameras_and_the_fixed_cameras_mount(run: tuple[Segment, Path]) -> None:
    seg, _ = run
    assert {"/cameras/flange_camera/image", "/cameras/fixed_camera/image", "/cell/robot/frames/fixed_camera",
            "/cell/robot/target", "/cell/robot/tcp"} <= seg.entities
    ((_, translation),) = seg.rows("/cell/robot/frames/fixed_camera", "Transform3D:translation")
    assert translation[0] == pytest.approx([0.230, -0.470, 0.487], abs=1e-6)   # metres in the viewer


def test_every_verdict_matches_the_part_record(run: tuple[Segment, Path]) -> None:
    seg, db = run
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as conn:
        records = dict(conn.execute("SELECT id, verdict FROM parts WHERE status = 'done'").fetchall())
    assert len(records) == 3
    lines = [text[0] for _, text in seg.rows("/parts/verdicts", "TextLog:text")]
    recorded = {line.split(" ", 1)[0]: line.rsplit(": ", 1)[1].split(" ")[0] for line in lines}
    assert recorded == records, (recorded, records)
