"""The zone skills in a tree: InZone always gives the zone back, and never lets the robot in without a grant.

The UR5 side of the test line runs a small tree of the test's own; the SCARA side is stopped (held,
its arbiter still answering) unless a test needs it to take the zone.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from zone_line_kit import LineHarness, station_variant, tree_xml

from algo.geometry import Pose
from devices.base import OpStatus
from skills.zone.guard import GuardedRobot
from skills.zone.protocol import ZoneState
from worlds.line.world import RobotOnWires

S = ZoneState
INSIDE_POSE = "450;-300;150;0;0;0"     # above the slot, in the zone
VISIT = f'<Sequence><MoveTo pose="{INSIDE_POSE}"/><MoveTo pose="clear"/></Sequence>'


def ur5_line(tmp_path: Path, main: str, stopping: str = '<MoveTo pose="clear"/>', **kwargs: object) -> LineHarness:
    """The test line with the UR5 running `main`; the SCARA stopped and kept out of the zone."""
    config = station_variant(tmp_path, "ur5", xml=tree_xml(main, stopping))
    line = LineHarness(config, restart=False, **kwargs)  # type: ignore[arg-type]
    line.stop("scara", restart_after=None)
    return line


def signals(line: LineHarness) -> tuple[bool, bool]:
    """The UR5's REQ and CLR as written."""
    io = line.side("ur5").io
    return io.read("digital_out0"), io.read("digital_out3")


def test_in_zone_releases_after_success(tmp_path: Path) -> None:
    line = ur5_line(tmp_path, f'<InZone zone="pick">{VISIT}</InZone>')
    line.run_until(lambda: bool(line.runs["ur5"].ended), 200)
    assert line.runs["ur5"].ended == ["SUCCESS"]
    assert line.world.arms_by_station["ur5"].inside_ticks > 0          # it really went in
    line.run_until(lambda: line.requester("ur5").state is S.FREE, 20)
    assert signals(line) == (False, True)
    assert line.visits()["ur5"] == 1 and line.intrusions() == 0


def test_in_zone_releases_after_failure_once_the_robot_is_out(tmp_path: Path) -> None:
    # The child fails with the robot in the zone: the zone stays held until the robot has left it.
    main = (f'<Sequence><InZone zone="pick"><Sequence><MoveTo pose="{INSIDE_POSE}"/><AlwaysFailure/></Sequence>'
            '</InZone></Sequence>')
    line = ur5_line(tmp_path, main)
    line.run_until(lambda: bool(line.runs["ur5"].ended), 200)
    assert line.runs["ur5"].ended == ["FAILURE"]
    side = line.side("ur5")
    assert side.robot_in_zone() and side.exit_pending
    line.run(10)
    assert signals(line) == (True, False)                               # still ours: REQ up, CLR down
    line.stop("ur5", restart_after=None)                                # the Stopping tree moves it out
    line.run_until(lambda: line.requester("ur5").state is S.FREE, 100)
    assert not side.robot_in_zone() and signals(line) == (False, True)


def test_in_zone_releases_at_once_when_the_child_fails_outside(tmp_path: Path) -> None:
    main = f'<InZone zone="pick"><Sequence>{VISIT}<AlwaysFailure/></Sequence></InZone>'
    line = ur5_line(tmp_path, main)
    line.run_until(lambda: bool(line.runs["ur5"].ended), 200)
    assert line.runs["ur5"].ended == ["FAILURE"]
    assert not line.side("ur5").exit_pending
    line.run_until(lambda: line.requester("ur5").state is S.FREE, 20)


def test_in_zone_halted_by_a_reactive_parent(tmp_path: Path) -> None:
    main = ('<ReactiveSequence><ScriptCondition code="!pause"/><InZone zone="pick"><Sequence>'
            f'<MoveTo pose="{INSIDE_POSE}"/><Sleep msec="5000"/><MoveTo pose="clear"/></Sequence></InZone>'
            '</ReactiveSequence>')
    line = ur5_line(tmp_path, main)
    side = line.side("ur5")
    robot = side.robot
    assert robot is not None
    line.run_until(lambda: side.robot_in_zone() and not robot.state().moving, 200)
    line.runs["ur5"].main.blackboard.set("pause", True)
    line.step()
    assert line.runs["ur5"].ended == ["FAILURE"]                        # the guard halted InZone
    assert line.requester("ur5").state is S.LEAVING and side.exit_pending
    line.run(10)
    assert signals(line) == (True, False)                               # held while the robot is inside
    line.stop("ur5", restart_after=None)
    line.run_until(lambda: line.requester("ur5").state is S.FREE, 100)


def test_whole_tree_halted_while_waiting_withdraws_the_request(tmp_path: Path) -> None:
    line = ur5_line(tmp_path, f'<InZone zone="pick">{VISIT}</InZone>')
    line.power_off("scara")                                             # no grant will come
    line.run_until(lambda: line.requester("ur5").state is S.REQUESTED, 20)
    line.run(5)
    line.stop("ur5", restart_after=None)                                # Stop: the whole tree is halted
    line.run_until(lambda: line.requester("ur5").state is not S.REQUESTED, 5)
    assert signals(line)[0] is False                                    # REQ withdrawn at once
    assert line.world.arms_by_station["ur5"].inside_ticks == 0


def test_whole_tree_halted_inside_keeps_the_zone_until_the_robot_has_left(tmp_path: Path) -> None:
    main = ('<InZone zone="pick"><Sequence>'
            f'<MoveTo pose="{INSIDE_POSE}"/><Sleep msec="5000"/><MoveTo pose="clear"/></Sequence></InZone>')
    # The Stopping tree waits a little before it moves out: the zone must stay ours meanwhile.
    line = ur5_line(tmp_path, main, stopping='<Sequence><Sleep msec="1000"/><MoveTo pose="clear"/></Sequence>')
    side = line.side("ur5")
    robot = side.robot
    assert robot is not None
    line.run_until(lambda: side.robot_in_zone() and not robot.state().moving, 200)
    line.stop("ur5", restart_after=None)
    released_at = None
    for _ in range(100):
        line.step()
        if signals(line)[0] is False and released_at is None:
            released_at = line.tick
            assert not side.robot_in_zone() and not robot.state().moving
        if released_at is None:
            assert signals(line) == (True, False)
    assert released_at is not None


def test_the_robot_is_not_commanded_in_without_a_standing_grant(tmp_path: Path) -> None:
    # The grant reaches GRANTED, then the bit falls after the zone service's poll and before the tree
    # ticks: InZone must not start its child at that tick; the next poll faults.
    line = ur5_line(tmp_path, f'<InZone zone="pick">{VISIT}</InZone>')
    station = line.station("ur5")
    io = line.world.sides["ur5"]
    req = line.requester("ur5")
    commanded: list[Pose] = []
    guarded = station.devices["robot"]
    assert isinstance(guarded, GuardedRobot)    # the zones' guard: the arm's moves go through it
    robot = guarded.robot
    assert isinstance(robot, RobotOnWires)
    move = robot.move_linear

    def spy(pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        commanded.append(pose)
        return move(pose, speed, accel)

    robot.move_linear = spy  # type: ignore[method-assign]

    def drop_after_poll(now: float) -> None:
        if req.state is S.GRANTED and io.read("digital_in0"):
            io.sim_stick("digital_in0", False)
            line.world.wiring.step(now)          # the input reads the stuck value from now on

    station.pollers.append(drop_after_poll)
    line.run_until(lambda: req.state is S.FAULT, 100)
    assert commanded == []
    assert req.fault_reason == "grant from scara lost before entering"
    assert line.runs["ur5"].ended == ["FAILURE"]


def test_every_command_into_the_zone_has_a_standing_grant() -> None:
    # The whole test line with random wire delays: each UR5 move that ends in the zone or crosses it is
    # commanded only while the zone is INSIDE (entered at a GRANTED tick) and the grant bit is true.
    from zone_line_kit import ZONE_WIRES, Segment

    line = LineHarness(seed=3)
    box = line.side("ur5").spec.box
    assert box is not None
    guarded = line.station("ur5").devices["robot"]
    assert isinstance(guarded, GuardedRobot)
    robot = guarded.robot
    assert isinstance(robot, RobotOnWires)
    req = line.requester("ur5")
    io = line.side("ur5").io
    bad: list[str] = []
    moves = 0
    move = robot.move_linear

    def spy(pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        nonlocal moves
        start = robot.tcp_pose()
        through = any(box.contains(Pose(start.x + f * (pose.x - start.x), start.y + f * (pose.y - start.y),
                                        start.z + f * (pose.z - start.z))) for f in [i / 20 for i in range(21)])
        if through and not box.contains(start):
            moves += 1
            if req.state is not S.INSIDE or not io.read("digital_in0"):
                bad.append(f"tick {line.tick}: {pose} with {req.state.name}, grant {io.read('digital_in0')}")
        return move(pose, speed, accel)

    robot.move_linear = spy  # type: ignore[method-assign]
    for n in range(6):
        line.segment(Segment(ticks=80, delays={wire: (n + i) % 3 for i, wire in enumerate(ZONE_WIRES)}))
    assert moves >= 4 and bad == []
    assert line.violations == [] and line.intrusions() == 0


def test_request_and_release_apart_with_a_guard(tmp_path: Path) -> None:
    main = ('<Sequence><RequestZone zone="pick"/><ReactiveSequence><ZoneHeld zone="pick"/>'
            f'<MoveTo pose="{INSIDE_POSE}"/></ReactiveSequence><MoveTo pose="clear"/><ReleaseZone zone="pick"/>'
            '</Sequence>')
    line = ur5_line(tmp_path, main)
    line.run_until(lambda: bool(line.runs["ur5"].ended), 200)
    assert line.runs["ur5"].ended == ["SUCCESS"]
    assert line.requester("ur5").state is S.FREE and signals(line) == (False, True)
    assert line.world.arms_by_station["ur5"].inside_ticks > 0


def test_release_zone_with_the_robot_inside_fails_and_keeps_the_zone(tmp_path: Path) -> None:
    main = f'<Sequence><RequestZone zone="pick"/><MoveTo pose="{INSIDE_POSE}"/><ReleaseZone zone="pick"/></Sequence>'
    line = ur5_line(tmp_path, main)
    line.run_until(lambda: bool(line.runs["ur5"].ended), 200)
    assert line.runs["ur5"].ended == ["FAILURE"]
    assert signals(line) == (True, False) and line.side("ur5").exit_pending
    line.stop("ur5", restart_after=None)
    line.run_until(lambda: line.requester("ur5").state is S.FREE, 100)


def test_release_zone_resets_a_fault_once_the_robot_is_out(tmp_path: Path) -> None:
    line = ur5_line(tmp_path, f'<InZone zone="pick">{VISIT}</InZone>',
                    stopping='<Sequence><MoveTo pose="clear"/><ReleaseZone zone="pick"/></Sequence>')
    line.power_off("scara")
    req = line.requester("ur5")
    line.run_until(lambda: req.state is S.FAULT, 200)                 # no grant within grant_timeout_s
    assert req.fault_reason == "no grant from scara within 3 s"
    assert line.runs["ur5"].ended == ["FAILURE"]
    alarms = [a for a in line.station("ur5").alarms.active() if a.code == "zone_timeout"]
    assert [a.reason for a in alarms] == ["no grant from scara within 3 s"]
    line.stop("ur5", restart_after=None)
    line.run_until(lambda: req.state is S.FREE, 100)


def test_in_zone_refuses_a_zone_in_fault(tmp_path: Path) -> None:
    line = ur5_line(tmp_path, f'<InZone zone="pick">{VISIT}</InZone>')
    line.power_off("scara")
    req = line.requester("ur5")
    line.run_until(lambda: req.state is S.FAULT, 200)
    line.resume("ur5")
    line.run_until(lambda: len(line.runs["ur5"].ended) == 2, 10)
    node = line.runs["ur5"].main.root
    assert line.runs["ur5"].ended == ["FAILURE", "FAILURE"]
    assert "is in FAULT: no grant from scara within 3 s" in node.failure_reason  # type: ignore[attr-defined]


@pytest.mark.parametrize("xml, message", [
    ('<InZone zone="nowhere"><AlwaysSuccess/></InZone>', "no zone 'nowhere' in the station's [zones] (zones: pick)"),
    ('<RequestZone zone="nowhere"/>', "no zone 'nowhere'"),
])
def test_an_unknown_zone_is_refused_at_setup(tmp_path: Path, xml: str, message: str) -> None:
    from cell.errors import SourceErrors

    config = station_variant(tmp_path, "ur5", xml=tree_xml(xml))
    with pytest.raises(SourceErrors) as err:
        LineHarness(config)
    assert message in str(err.value) and "ur5_variant.xml:1" in str(err.value)


def test_a_move_into_the_zone_without_holding_it_is_refused(tmp_path: Path) -> None:
    # A tree that forgets the handshake: the zones' guard refuses the move before it starts, naming the
    # part of the robot that would enter and where.
    line = ur5_line(tmp_path, f'<MoveTo pose="{INSIDE_POSE}"/>')
    line.run_until(lambda: bool(line.runs["ur5"].ended), 200)
    assert line.runs["ur5"].ended == ["FAILURE"]
    alarms = [a for a in line.station("ur5").alarms.active() if a.code == "zone_path"]
    assert len(alarms) == 1
    assert "its tool would enter zone pick near (" in alarms[0].reason and "not held (free)" in alarms[0].reason
    assert line.intrusions() == 0 and line.world.arms_by_station["ur5"].inside_ticks == 0


def test_a_robot_moved_past_the_guard_is_stopped_in_the_zone(tmp_path: Path) -> None:
    # A move the station did not command (a jog on the pendant, another program): the zone service
    # stops the robot as soon as any of it is in the zone, once, and says which part.
    line = ur5_line(tmp_path, '<Sleep msec="20000"/>')
    guarded = line.station("ur5").devices["robot"]
    assert isinstance(guarded, GuardedRobot)
    guarded.robot.move_linear(Pose.parse(INSIDE_POSE), 300.0, 1500.0)   # behind the guard's back
    line.run_until(lambda: line.intrusions() == 1, 200)
    alarms = [str(a) for a in line.station("ur5").alarms.active() if a.code == "zone_intrusion"]
    assert alarms == ["[abort] zone pick: robot is in zone pick without holding it (its tool): stopped "
                      "(zone_intrusion)"]
    line.run_until(lambda: not guarded.state().moving, 100)
    assert line.intrusions() == 1
