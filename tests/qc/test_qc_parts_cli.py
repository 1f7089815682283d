"""`cell parts --steps`: every part's steps with their timestamps, as JSON per part or as CSV rows."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from cell.cli.main import main


@pytest.fixture(scope="module")
def db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("parts") / "qc.sqlite"
    assert main(["run", "qc_station", "--sim", "--parts", "2", "--quiet", "--json", "--db", str(path)]) == 0
    return path


def test_json_lists_each_parts_steps_in_order(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["parts", "--db", str(db), "--json", "--steps"]) == 0
    parts = json.loads(capsys.readouterr().out)
    assert len(parts) == 2
    for part in parts:
        names = [s["step"] for s in part["steps"]]
        assert names[0] == "seen" and names[-1] == "done" and {"picked", "measured"} <= set(names)
        times = [s["station_time"] for s in part["steps"]]
        assert times == sorted(times) and part["started_station"] <= times[0]
        assert part["finished_station"] == pytest.approx(times[-1])


def test_csv_has_one_row_per_step(db: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["parts", "--db", str(db), "--json", "--steps"]) == 0
    by_json = [(p["id"], s["step"]) for p in json.loads(capsys.readouterr().out) for s in p["steps"]]
    assert main(["parts", "--db", str(db), "--csv", "--steps"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert list(rows[0]) == ["part_id", "step", "location", "wall", "station_time", "data"]
    assert [(r["part_id"], r["step"]) for r in rows] == by_json
    assert main(["parts", "--db", str(db), "--csv", "--steps", "--status", "in_progress"]) == 0
    assert capsys.readouterr().out.strip() == "part_id,step,location,wall,station_time,data"
