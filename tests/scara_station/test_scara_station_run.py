"""The SCARA pick-and-place station end to end on its simulated cell: placements, determinism, faults."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from scara_station_kit import run, station, station_copy

from cell.errors import SourceErrors
from cell.tree.status import FAILURE
from worlds.scara.world import ScaraCellWorld

# A cylinder drops in when it is within the clearance (1 mm) of the hole's centre; the station is
# held to a fifth of that on every axis, and to a tenth of the paper's mean on average.
MAX_ERROR_MM = 0.2
MEAN_ERROR_MM = 0.1


def test_a_seeded_run_puts_every_cylinder_in_its_hole() -> None:
    with station(parts=12, seed=3) as st:
        run(st)
        summary = st.summary()
        world = st.world
        assert isinstance(world, ScaraCellWorld)
        truth_holes = [p.hole for p in world.placements]
    assert summary["placements"] == 12
    assert summary["in_hole"] == 12 and summary["missed"] == 0
    per = summary["per_placement"]
    assert [p["k"] for p in per] == list(range(1, 13))
    assert len({tuple(h) for h in truth_holes if h is not None}) == 12       # a new hole position every time
    for p in per:
        assert p["result"] == "in_hole"
        assert all(abs(e) <= MAX_ERROR_MM for e in p["error_mm"]), p
    stats = summary["positioning_error_mm"]
    assert all(v <= MEAN_ERROR_MM for v in stats["mean_abs"])
    assert stats["max_abs"] == [max(abs(p["error_mm"][i]) for p in per) for i in (0, 1)]
    assert summary["paper_mean_abs_error_mm"] == [0.314, 0.155]


def test_the_stepped_run_is_deterministic() -> None:
    def one(seed: int) -> tuple[list[dict[str, object]], int]:
        with station(parts=3, seed=seed) as st:
            run(st)
            return st.summary()["per_placement"], st.tick_count

    (first, ticks), (again, ticks_again), (other, _) = one(5), one(5), one(6)
    assert first == again and ticks == ticks_again
    assert [p["hole_mm"] for p in first] != [p["hole_mm"] for p in other]


def test_a_plate_without_a_round_hole_fails_with_the_reason() -> None:
    with station(parts=2, seed=2) as st:
        world = st.world
        assert isinstance(world, ScaraCellWorld)
        world.sim_remove_hole()
        result = run(st)
        alarms = st.alarms.active()
        summary = st.summary()
    assert result is FAILURE
    hole_alarms = [a for a in alarms if a.code == "no_hole"]
    assert len(hole_alarms) == 1
    reason = hole_alarms[0].reason
    assert "no round hole of 22 mm" in reason and "x 310..425, y -80..80 mm" in reason
    assert "not round" in reason                      # the square hole was looked at and turned down
    assert hole_alarms[0].alarm_class == "hold"
    assert summary["cylinders_picked"] == 0 and summary["placements"] == 0


def test_no_cylinder_in_region_a_fails_with_the_reason() -> None:
    with station(parts=2, seed=2) as st:
        world = st.world
        assert isinstance(world, ScaraCellWorld)
        world.sim_empty_region_a()
        result = run(st)
        alarms = st.alarms.active()
        held = world.gripper.held_part if world.gripper is not None else "no gripper"
    assert result is FAILURE
    codes = [a.code for a in alarms]
    assert codes == ["no_cylinder"]
    assert "no cylinder of 20 mm standing in x 175..285, y -85..85 mm" in alarms[0].reason
    assert held is None


def test_a_camera_without_frames_stops_the_cycle_with_its_fault() -> None:
    with station(parts=2, seed=2) as st:
        world = st.world
        assert isinstance(world, ScaraCellWorld)
        world.cameras[0].sim_unplug()
        result = run(st)
        alarms = st.alarms.active()
    assert result is FAILURE
    assert [(a.source, a.code) for a in alarms] == [("camera", "no_frame")]
    assert "USB link is down" in alarms[0].reason


def test_a_station_without_its_calibration_does_not_start(tmp_path: Path) -> None:
    path = station_copy(tmp_path, replace={r'^plane = "scara_pick_place/plane.json"$': ""})
    with pytest.raises(SourceErrors, match=r"calibration\.plane: missing \(required\)"), station(path, parts=1):
        pass


def test_cell_run_reports_every_placement_and_the_summary(tmp_path: Path) -> None:
    env = {**os.environ, "CELL_DATA_DIR": str(tmp_path)}
    proc = subprocess.run([sys.executable, "-m", "cell", "run", "scara_pick_place", "--sim", "--parts", "2", "--json",
                           "--db", str(tmp_path / "parts.db")], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["placements"] == 2 and out["in_hole"] == 2
    assert [p["k"] for p in out["per_placement"]] == [1, 2]
    assert all(len(p["error_mm"]) == 2 for p in out["per_placement"])
    assert set(out["positioning_error_mm"]) >= {"mean_abs", "max_abs", "mean_radial", "max_radial"}
    assert out["paper_mean_abs_error_mm"] == [0.314, 0.155]
    assert out["alarms"] == []
