"""The line's proof judges the arms by their whole bodies, independently of the handshake: an elbow in
the zone with the tool outside counts, and so do two arms nearer each other than the line's clearance;
and the real line (trees/line.toml, the arms' kinematics) keeps both under random timings."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_zone_line_qc import QCLine

from devices.ur.sim import SimUR5

# The UR5's IK of 760;-330;200 pointing down: the tool beyond the zone's far side, elbow and forearm in it.
REACHING = [2.59983, -0.64563, 0.80586, -1.73103, -1.57079, -0.54177]


def ur5_of(line: QCLine) -> SimUR5:
    robot = line.world.arms_by_station["ur5"].robot
    assert isinstance(robot, SimUR5)
    return robot


def test_an_elbow_in_the_zone_while_the_scara_is_inside_is_a_violation(tmp_path: Path) -> None:
    line = QCLine(tmp_path, parts=1)
    try:
        world = line.world
        line.until(lambda: world.arms_by_station["scara"].inside_ticks >= 1, 60.0)
        assert world.zone_violations == 0
        ur5 = ur5_of(line)
        ur5.sim_set_joints(REACHING)                     # past every check: the world alone judges it
        assert not world.geo.zone.contains(world.arms_by_station["ur5"].tool())   # the tool is out ...
        world.step(line.line.clock.now())
        assert world.both_inside_ticks == 1 and world.zone_violations >= 1      # ... the elbow is not
        summary: dict[str, Any] = world.summary()
        assert summary["zone_violation_kinds"]["both_inside"] == 1
    finally:
        line.close()


def test_two_arms_nearer_than_the_clearance_is_a_violation(tmp_path: Path) -> None:
    line = QCLine(tmp_path, parts=1)
    try:
        world = line.world
        world.step(line.line.clock.now())
        assert world.zone_violations == 0 and world.min_clearance_mm > world.clearance_mm
        start = world.min_clearance_mm
        world.clearance_mm = start + 10.0                # the arms where they stand, a wider clearance asked
        world.step(line.line.clock.now())
        assert world.too_close_ticks == 1 and world.zone_violations == 1 and world.both_inside_ticks == 0
    finally:
        line.close()


@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**16), dwell_ms=st.sampled_from([0, 300, 1500]),
       unload_ms=st.sampled_from([500, 4000, 9000]))
def test_the_real_line_never_shares_the_zone_by_its_links(seed: int, dwell_ms: int, unload_ms: int) -> None:
    # The real arms (the UR5's and the SCARA's kinematics, every link), random parts, SCARA dwell times
    # and AMR trips: never both bodies in the zone nor nearer than the clearance, at any tick; no
    # intrusion (every move checked by the guard first), no part lost.
    with tempfile.TemporaryDirectory() as tmp:
        line = QCLine(Path(tmp), parts=2, seed=seed,
                      blackboard={"scara": {"dwell_ms": dwell_ms}, "amr": {"unload_ms": unload_ms}})
        try:
            line.until(lambda: line.world.finished() and not line.open_records(), 240.0)
            assert line.problems == []
            summary = line.line.summary()
            assert summary["zone_violations"] == 0 and summary["zone_intrusions"] == 0
            assert summary["parts_lost"] == 0 and summary["parts_duplicated"] == 0
            assert summary["min_clearance_mm"] > line.world.clearance_mm
            assert line.world.arms_by_station["ur5"].inside_ticks > 0 and line.world.arms_by_station[
                "scara"].inside_ticks > 0
        finally:
            line.close()


def test_the_zone_as_a_polyhedron_runs_the_line_as_the_box_does() -> None:
    # trees/line.toml's zone box given as its 8 corners: the same line, tick for tick.
    from cell.station.config import shipped_trees_dir
    from cell.station.line import Line, LineOptions, load_line_config

    corners = [[x, y, z] for x in (340.0, 560.0) for y in (-460.0, -200.0) for z in (-50.0, 600.0)]

    def run(overrides: dict[str, Any]) -> dict[str, Any]:
        line = Line(load_line_config(shipped_trees_dir() / "line.toml"),
                    options=LineOptions(sim=True, seed=1, sim_overrides={"parts": 1, **overrides}))
        line.build()
        line.connect()
        try:
            line.run(max_sim_s=30.0)         # the part unloaded, picked inside the zone, measured
            summary = line.world.summary() if line.world is not None else {}
        finally:
            line.close()
        return summary

    as_box, as_poly = run({}), run({"zone": {"corners": corners}})
    assert as_box == as_poly
    assert as_box["zone_inside_ticks"]["ur5"] > 0 and as_box["zone_inside_ticks"]["scara"] > 0
