"""`cell run qc_station --sim --parts N --json`: the summary the README's first command prints."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cell.cli.main import main

KEYS = {"station", "parts_in", "accepted", "rejected", "lost", "cycle_time_s", "sim_time_s", "wall_time_s", "ticks",
        "disagreements"}


def run(capsys: pytest.CaptureFixture[str], db: Path, *args: str) -> dict:
    assert main(["run", "qc_station", "--sim", "--json", "--quiet", "--db", str(db), *args]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1
    return json.loads(lines[0])


def test_the_summary_has_the_counts_and_agrees_with_the_world(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first = run(capsys, tmp_path / "a.sqlite", "--parts", "6", "--seed", "5")
    assert set(first) >= KEYS
    assert first["station"] == "qc_station" and first["parts_in"] == 6
    assert first["accepted"] + first["rejected"] == 6 and first["rejected"] >= 1
    assert first["lost"] == 0 and first["disagreements"] == 0 and "disagreement_details" not in first
    assert first["where"] == {"storage": first["accepted"], "reject_bin": first["rejected"]}
    assert first["records_done"] == 6 and first["records_interrupted"] == 0 and first["alarms"] == []
    cycle = first["cycle_time_s"]
    assert 3.0 < cycle["median"] <= cycle["p95"] < 30.0
    assert first["ticks"] == round(first["sim_time_s"] * 50) + 1
    again = run(capsys, tmp_path / "b.sqlite", "--parts", "6", "--seed", "5")
    changing = {"wall_time_s", "db"}
    assert {k: v for k, v in again.items() if k not in changing} == {k: v for k, v in first.items() if k not in changing}
