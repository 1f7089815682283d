"""The robots' volumes from their kinematics, the zone judged by the whole arm, and the move guard."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.geometry import Pose
from cell.clock import SimClock
from cell.errors import ConfigError
from devices.collision.arms import ScaraBody, UR5Body, body_for, read_arm_volumes
from devices.collision.shapes import BoxVolume
from devices.params import TomlSource
from devices.scara.kinematics import ScaraKinematics
from devices.ur.kinematics import URKinematics
from devices.ur.sim import SimUR5
from skills.zone.config import read_zones
from skills.zone.guard import GuardedRobotIO, guard
from skills.zone.protocol import ZoneState
from skills.zone.service import ZoneSide

ZONE = BoxVolume((340.0, 560.0), (-460.0, -200.0), (-50.0, 600.0))   # trees/qc_line.toml's zones.pick
READY = [3.14159, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
# The UR5's IK of 760;-330;200 pointing down (tests/scenarios/line/elbow_across_the_zone): the tool
# 200 mm beyond the zone's far side, elbow and forearm over it.
REACHING = [2.59983, -0.64563, 0.80586, -1.73103, -1.57079, -0.54177]
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(angle, min_size=6, max_size=6))
def test_ur5_links_form_one_chain_ending_at_the_flange(q: list[float]) -> None:
    kin = URKinematics()
    body = UR5Body(kin, read_arm_volumes(None))
    links = body.links(q)
    assert [c.name for c in links] == ["base", "shoulder", "upper_arm", "elbow", "forearm", "wrist_1", "wrist_2",
                                       "wrist_3"]
    for first, second in itertools.pairwise(links):
        assert math.dist(first.b, second.a) < 1e-9          # no gap between links
    flange = kin.forward(q)
    assert math.dist(links[-1].b, (flange.x, flange.y, flange.z)) < 1e-6
    by = {c.name: c for c in links}
    # The tubes are as long as the DH table's links (UR5: a2 = 425, a3 = 392.25 mm).
    assert math.isclose(math.dist(by["upper_arm"].a, by["upper_arm"].b), 425.0, abs_tol=1e-6)
    assert math.isclose(math.dist(by["forearm"].a, by["forearm"].b), 392.25, abs_tol=1e-6)


@settings(max_examples=200, deadline=None)
@given(st.floats(-2.8, 2.8), st.floats(-2.6, 2.6), st.floats(0.0, 200.0))
def test_scara_links_end_at_its_tool(t1: float, t2: float, d3: float) -> None:
    kin = ScaraKinematics()
    body = ScaraBody(kin, read_arm_volumes(None))
    caps = body.capsules((t1, t2, d3), kin.forward((t1, t2, d3)))
    by = {c.name: c for c in caps}
    tool = kin.forward((t1, t2, d3))
    assert math.dist(by["quill"].b, (tool.x, tool.y, tool.z)) < 1e-9
    assert math.isclose(math.dist(by["inner_link"].a, by["inner_link"].b), kin.config.l1, abs_tol=1e-9)
    assert math.isclose(math.dist(by["outer_link"].a, by["outer_link"].b), kin.config.l2, abs_tol=1e-9)


def test_the_elbow_is_in_the_zone_while_the_tool_is_not() -> None:
    # The case of issue 24: judged by the tool point the arm is out; its elbow and forearm are in.
    kin = URKinematics()
    tool = kin.forward(REACHING)
    assert math.dist((tool.x, tool.y, tool.z), (760.0, -330.0, 200.0)) < 0.1
    assert not ZONE.contains(tool)
    caps = UR5Body(kin, read_arm_volumes(None)).capsules(REACHING, tool)
    inside = {c.name for c in caps if ZONE.capsule_distance(c) <= 0.0}
    assert {"elbow", "forearm"} <= inside and "tool" not in inside
    # At its ready position the whole arm is out (the nearest link well clear of the box).
    ready = UR5Body(kin, read_arm_volumes(None)).capsules(READY, kin.forward(READY))
    assert ZONE.intrudes(ready) is None


def test_volumes_table_overrides_radii_and_adds_a_tool() -> None:
    src = TomlSource.from_text("[v]\nradii = { forearm = 55 }\ntool_length_mm = 120\ntool_radius_mm = 40\n"
                               "part_radius_mm = 30\n", "station.toml")
    volumes = read_arm_volumes(src.params().table("v"))
    body = UR5Body(URKinematics(), volumes)
    tcp = body.kinematics.forward(READY)
    caps = {c.name: c for c in body.capsules(READY, tcp)}
    assert caps["forearm"].radius == 55.0 and caps["wrist_1"].radius == 40.0
    assert math.isclose(math.dist(caps["tool"].a, caps["tool"].b), 120.0) and caps["tool"].radius == 40.0
    assert caps["tool"].a[2] > caps["tool"].b[2]            # pointing down: the tool goes up from the TCP
    assert caps["part"].a[2] == pytest.approx(tcp.z - 30.0)  # ... the part hangs below it
    assert "part" not in {c.name for c in body.capsules(READY, tcp, holding=False)}
    bad = TomlSource.from_text("[v]\nradii = { elbw = 55 }\n", "station.toml")
    with pytest.raises(ConfigError) as err:
        read_arm_volumes(bad.params().table("v"))
    assert err.value.line == 2 and "no link 'elbw'" in err.value.message


STATION = """[zones.pick]
io = "robot"
robot = "robot"
{volume}
request_out = "digital_out0"
grant_in = "digital_in0"
settle_s = 0.2
"""
POLY = ("polyhedron = { corners = [[340, -460, -50], [560, -460, -50], [560, -200, -50], [340, -200, -50], "
        "[340, -460, 600], [560, -460, 600], [560, -200, 600], [340, -200, 600]] }")


def zones(volume: str) -> dict:
    text = STATION.format(volume=volume)
    return read_zones(TomlSource.from_text(text, "station.toml").params().table("zones"), tick_s=0.02)


def test_a_zone_may_be_a_convex_polyhedron() -> None:
    spec = zones(POLY)["pick"]
    assert spec.box is not None
    caps = UR5Body(URKinematics(), read_arm_volumes(None)).capsules(REACHING, URKinematics().forward(REACHING))
    assert spec.box.intrudes(caps) is not None
    with pytest.raises(ConfigError) as err:
        zones("polyhedron = { corners = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]] }")
    assert err.value.line == 4 and "flat" in err.value.message
    with pytest.raises(ConfigError) as err:
        zones(POLY + "\nbox = { x = [0, 1], y = [0, 1], z = [0, 1] }")
    assert "not both" in err.value.message


def ur5_side(clock: SimClock, home: list[float]) -> tuple[ZoneSide, SimUR5]:
    spec = zones("box = { x = [340, 560], y = [-460, -200], z = [-50, 600] }")["pick"]
    ur5 = SimUR5(clock, home=home)
    ur5.connect(1.0)
    return ZoneSide(spec, ur5, ur5, clock, alarms=None, events=None, telemetry=None), ur5


def test_the_service_sees_the_elbow_in_the_zone() -> None:
    clock = SimClock(0.02)
    side, ur5 = ur5_side(clock, REACHING)
    assert not side.spec.box.contains(ur5.tcp_pose())   # type: ignore[union-attr]
    inside = side.volume_inside()
    assert side.robot_in_zone() and inside is not None and inside.name in ("elbow", "forearm")
    assert not side.robot_out()                          # so a release waits for the whole arm to leave


def test_the_guard_refuses_a_move_that_carries_the_elbow_into_the_zone() -> None:
    clock = SimClock(0.02)
    side, ur5 = ur5_side(clock, READY)
    robot = guard(ur5, [side])
    assert isinstance(robot, GuardedRobotIO)             # the UR keeps its digital I/O behind the guard
    status = robot.move_joints(REACHING, 1.0, 2.0)
    assert status.done and status.error is not None and status.error.code == "zone_path"
    reason = status.error.reason
    assert "would enter zone pick near (" in reason and "not held (free)" in reason
    assert any(f"its {link} " in reason for link in ("upper_arm", "elbow", "forearm", "wrist_1"))
    assert not ur5.state().moving                        # refused before it started
    # A straight tool move across the zone is sampled along its line: refused too.
    status = robot.move_linear(Pose(480.0, -600.0, 300.0, -2.22144, 2.22144, 0.0), 100.0, 500.0)
    assert status.error is not None and status.error.code == "zone_path"
    # A move that stays out goes ahead.
    assert robot.move_joints([3.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0], 1.0, 2.0).error is None


def run(clock: SimClock, side: ZoneSide, ur5: SimUR5, until, max_ticks: int = 500) -> None:
    for _ in range(max_ticks):
        if until():
            return
        clock.advance()
        ur5.step(clock.now())
        side.poll(clock.now())
    raise AssertionError("not reached")


def test_the_guard_lets_the_arm_in_while_the_zone_is_held_and_out_when_it_is_not() -> None:
    clock = SimClock(0.02)
    side, ur5 = ur5_side(clock, READY)
    robot = guard(ur5, [side])
    req = side.need_requester()
    req.request()                                        # the handshake, with the peer's grant on digital_in0
    run(clock, side, ur5, lambda: ur5.read("digital_out0"))
    ur5.sim_set_input("digital_in0", True)
    run(clock, side, ur5, lambda: req.state is ZoneState.GRANTED)
    req.entered()
    assert side.held()
    assert robot.move_joints(REACHING, 1.0, 2.0).error is None
    run(clock, side, ur5, lambda: not ur5.state().moving and side.robot_in_zone())
    ur5.sim_set_input("digital_in0", False)              # the grant lost while the arm is in the zone: FAULT
    run(clock, side, ur5, lambda: req.state is ZoneState.FAULT)
    run(clock, side, ur5, lambda: not ur5.state().moving)   # the service stopped it; it is at rest
    deeper = list(REACHING)
    deeper[0] -= 0.05
    status = robot.move_joints(deeper, 1.0, 2.0)         # staying in: refused
    assert status.error is not None and "only a move out of it" in status.error.reason
    assert robot.move_joints(READY, 1.0, 2.0).error is None   # out: allowed


def test_a_gantry_is_its_tool() -> None:
    from devices.cartesian.sim import SimCartesianRobot

    clock = SimClock(0.02)
    gantry = SimCartesianRobot(clock, name="robot", limits=((-2000.0, 2000.0),) * 3, start=Pose(450.0, -300.0, 50.0))
    body = body_for(gantry)
    caps = body.capsules(gantry.joint_positions(), gantry.tcp_pose())
    assert [c.name for c in caps] == ["tool"] and ZONE.intrudes(caps) is not None
