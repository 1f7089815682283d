"""`cell scenario run --record DIR`: every scenario gets a recording of its own, named by its folder too,
so two scenarios with the same file name in different folders never share one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from scenario_kit import REPO, write

from cell.recording.readback import read_segment
from cell.scenario.recording_names import recording_name, recording_names

TIMEOUT_S = 120

SHORT_RUN = """
    [scenario]
    station = "{station}"
    max_sim_s = 2
    """


def test_names_keep_the_folder_below_the_common_one(tmp_path: Path) -> None:
    qc, starter = (
        tmp_path / "lib" / "qc" / "normal_cycle.scenario.toml",
        tmp_path / "lib" / "starter" / "normal_cycle.scenario.toml",
    )
    assert recording_names([qc, starter]) == ["qc-normal_cycle", "starter-normal_cycle"]
    assert recording_names([qc]) == ["qc-normal_cycle"] == [recording_name(qc)]
    deep = tmp_path / "other" / "qc" / "normal_cycle.scenario.toml"
    assert recording_names([qc, deep]) == ["lib-qc-normal_cycle", "other-qc-normal_cycle"]


def test_names_that_would_still_repeat_are_numbered(tmp_path: Path) -> None:
    one = tmp_path / "a-b" / "c.scenario.toml"
    other = tmp_path / "a" / "b-c.scenario.toml"
    assert recording_names([one, other, one]) == ["a-b-c", "a-b-c-2", "a-b-c-3"]


def test_same_named_scenarios_in_two_folders_record_apart(tmp_path: Path) -> None:
    library = tmp_path / "scenarios"
    for folder, station in (("qc", "scara_pick_place"), ("starter", None)):
        (library / folder).mkdir(parents=True)
        if station is None:
            write(library / folder, "normal_cycle", SHORT_RUN)
        else:
            write(library / folder, "normal_cycle", SHORT_RUN, station=station)
    record = tmp_path / "runs"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "cell",
            "scenario",
            "run",
            str(library / "qc"),
            str(library / "starter"),
            "--record",
            str(record),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert sorted(p.name for p in record.glob("*.rrd")) == ["qc-normal_cycle-0001.rrd", "starter-normal_cycle-0001.rrd"]
    qc = read_segment(record / "qc-normal_cycle-0001.rrd")
    starter = read_segment(record / "starter-normal_cycle-0001.rrd")
    assert qc.application_id == "cell-scara_pick_place"
    assert starter.application_id.startswith("cell-") and starter.application_id != qc.application_id
    assert qc.recording_id != starter.recording_id
    assert qc.entities and starter.entities
