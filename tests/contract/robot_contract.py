"""The robot contract: one suite every `devices.interfaces.Robot` implementation must pass.

A test module subclasses `RobotContract` and provides a ``harness`` fixture returning a
`RobotHarness`: the robot (connected, at rest at ``home_joints``), targets that suit that robot
(the suite knows nothing of a UR or a SCARA), and a way to let time pass: stepping a `SimClock`
and the simulator for simulated robots, a short bounded wait on the wall clock for real adapters.

Every wait is bounded: a robot that never finishes a move fails the test, it does not hang it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest

from algo.geometry import Pose
from devices.base import OpStatus
from devices.interfaces import Robot


@dataclass
class RobotHarness:
    """What a robot implementation gives the contract suite."""

    robot: Robot
    home_joints: tuple[float, ...]
    joint_target: tuple[float, ...]          # reachable, a short move from home
    far_joint_target: tuple[float, ...]      # reachable, takes > 1 s at `slow_joint_speed`
    linear_target: Pose                      # reachable in a straight line from home
    unreachable_pose: Pose
    wait: Callable[[float], None]            # let this much (robot) time pass
    inject_protective_stop: Callable[[], None]
    joint_speed: float = 1.0
    joint_accel: float = 3.0
    slow_joint_speed: float = 0.4
    linear_speed: float = 200.0              # mm/s
    linear_accel: float = 1000.0             # mm/s^2
    position_tolerance_mm: float = 1.0
    joint_tolerance: float = 0.005
    move_timeout_s: float = 5.0              # robot time a test move may take at most
    poll_s: float = 0.01
    notes: dict[str, str] = field(default_factory=dict)

    def wait_until(self, condition: Callable[[], bool], timeout_s: float | None = None) -> bool:
        limit = self.move_timeout_s if timeout_s is None else timeout_s
        waited = 0.0
        while not condition():
            if waited >= limit:
                return False
            self.wait(self.poll_s)
            waited += self.poll_s
        return True

    def finish(self, status: OpStatus[None], timeout_s: float | None = None) -> OpStatus[None]:
        assert self.wait_until(lambda: status.done, timeout_s), f"{status} did not finish in time"
        return status


class RobotContract:
    """Behaviour every robot keeps (see `devices.interfaces`). Subclasses provide ``harness``."""

    # -- description ----------------------------------------------------------------------------
    def test_joint_count_and_limits_describe_the_arm(self, harness: RobotHarness) -> None:
        robot = harness.robot
        limits = robot.joint_limits()
        assert robot.joint_count() == len(harness.home_joints) == len(limits)
        for low, high in limits:
            assert low < high

    def test_reads_at_rest_are_finite_and_match_home(self, harness: RobotHarness) -> None:
        robot = harness.robot
        assert robot.tcp_pose().is_finite()
        joints = robot.joint_positions()
        assert len(joints) == robot.joint_count()
        assert max(abs(a - b) for a, b in zip(joints, harness.home_joints)) < harness.joint_tolerance
        state = robot.state()
        assert not state.moving
        assert robot.fault() is None

    def test_reach_error_is_none_for_a_reachable_pose(self, harness: RobotHarness) -> None:
        assert harness.robot.reach_error(harness.linear_target) is None

    # -- moves ----------------------------------------------------------------------------------
    def test_move_joints_arrives_at_the_target(self, harness: RobotHarness) -> None:
        robot = harness.robot
        status = robot.move_joints(harness.joint_target, harness.joint_speed, harness.joint_accel)
        assert harness.finish(status).success, status.error
        joints = robot.joint_positions()
        assert max(abs(a - b) for a, b in zip(joints, harness.joint_target)) < harness.joint_tolerance
        assert harness.wait_until(lambda: not robot.state().moving, 1.0)

    def test_move_linear_arrives_at_the_target_pose(self, harness: RobotHarness) -> None:
        robot = harness.robot
        status = robot.move_linear(harness.linear_target, harness.linear_speed, harness.linear_accel)
        assert harness.finish(status).success, status.error
        assert robot.tcp_pose().distance_to(harness.linear_target) < harness.position_tolerance_mm

    def test_a_move_is_reported_running_then_done(self, harness: RobotHarness) -> None:
        robot = harness.robot
        status = robot.move_joints(harness.far_joint_target, harness.slow_joint_speed, harness.joint_accel)
        assert not status.done                      # returned at once, still running
        assert harness.wait_until(lambda: robot.state().moving, 1.0)
        assert harness.finish(status).success, status.error
        assert harness.wait_until(lambda: not robot.state().moving, 1.0)

    def test_linear_speed_stays_at_the_commanded_speed(self, harness: RobotHarness) -> None:
        robot = harness.robot
        start = robot.tcp_pose()
        speed = harness.linear_speed
        status = robot.move_linear(harness.linear_target, speed, harness.linear_accel)
        samples: list[tuple[float, Pose]] = []
        while not status.done and len(samples) < 100_000:
            # A pose and a timestamp from the same robot state: read the time before and after.
            before = robot.state().timestamp
            pose = robot.tcp_pose()
            if robot.state().timestamp == before:
                samples.append((before, pose))
            harness.wait(harness.poll_s)
        assert status.success, status.error
        distinct = [(t, p) for i, (t, p) in enumerate(samples) if i == 0 or t > samples[i - 1][0]]
        assert len(distinct) >= 5, "too few distinct robot states during the move"
        fastest = 0.0
        j = 0
        for t0, p0 in distinct:
            # Speed over windows of >= 30 ms of robot time, so one cycle's rounding does not dominate.
            while j < len(distinct) and distinct[j][0] - t0 < 0.03:
                j += 1
            if j == len(distinct):
                break
            t1, p1 = distinct[j]
            fastest = max(fastest, p0.distance_to(p1) / (t1 - t0))
        assert fastest > 0.5 * speed, f"the tool never got near the commanded speed ({fastest:.0f} mm/s)"
        assert fastest <= speed * 1.15 + 5.0, f"the tool moved at {fastest:.0f} mm/s, commanded {speed:g}"
        # And it does not teleport: the path takes at least distance / speed of robot time.
        distance = start.distance_to(harness.linear_target)
        elapsed = distinct[-1][0] - distinct[0][0] if len(distinct) > 1 else 0.0
        assert elapsed >= 0.8 * distance / speed - 2 * harness.poll_s

    # -- refusals: nothing moves ----------------------------------------------------------------
    @pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
    def test_a_non_finite_pose_is_refused_at_once(self, harness: RobotHarness, bad: float) -> None:
        robot = harness.robot
        before = robot.tcp_pose()
        target = Pose(harness.linear_target.x, bad, harness.linear_target.z,
                      harness.linear_target.rx, harness.linear_target.ry, harness.linear_target.rz)
        status = robot.move_linear(target, harness.linear_speed, harness.linear_accel)
        assert status.done and not status.success
        assert status.error is not None and status.error.code == "bad_target"
        harness.wait(0.1)
        assert robot.tcp_pose().distance_to(before) < 1e-6
        assert robot.fault() is None

    def test_an_unreachable_pose_is_refused_with_the_reason(self, harness: RobotHarness) -> None:
        robot = harness.robot
        reason = robot.reach_error(harness.unreachable_pose)
        assert reason is not None and reason.strip()
        status = robot.move_linear(harness.unreachable_pose, harness.linear_speed, harness.linear_accel)
        assert status.done and not status.success
        assert status.error is not None and status.error.code == "unreachable"
        assert not robot.state().moving

    def test_a_joint_target_outside_the_limits_is_refused(self, harness: RobotHarness) -> None:
        robot = harness.robot
        low, high = robot.joint_limits()[0]
        target = list(harness.home_joints)
        target[0] = high + 0.1 * (high - low)
        status = robot.move_joints(target, harness.joint_speed, harness.joint_accel)
        assert status.done and not status.success
        assert status.error is not None and status.error.code == "joint_limit"

    def test_a_joint_target_of_the_wrong_length_is_refused(self, harness: RobotHarness) -> None:
        status = harness.robot.move_joints(harness.home_joints[:-1], harness.joint_speed, harness.joint_accel)
        assert status.done and not status.success
        assert status.error is not None and status.error.code == "bad_target"

    @pytest.mark.parametrize("speed", [0.0, -1.0, math.nan, 1e12])
    def test_a_bad_speed_is_refused(self, harness: RobotHarness, speed: float) -> None:
        robot = harness.robot
        for status in (robot.move_linear(harness.linear_target, speed, harness.linear_accel),
                       robot.move_joints(harness.joint_target, speed, harness.joint_accel),
                       robot.move_joints(harness.joint_target, harness.joint_speed, speed)):
            assert status.done and not status.success
            assert status.error is not None and status.error.code == "bad_speed"

    def test_a_second_move_while_moving_is_refused_busy(self, harness: RobotHarness) -> None:
        robot = harness.robot
        first = robot.move_joints(harness.far_joint_target, harness.slow_joint_speed, harness.joint_accel)
        assert harness.wait_until(lambda: robot.state().moving, 1.0)
        second = robot.move_joints(harness.joint_target, harness.joint_speed, harness.joint_accel)
        assert second.done and not second.success
        assert second.error is not None and second.error.code == "busy"
        assert not first.done
        robot.stop()
        harness.finish(first)

    # -- stopping -------------------------------------------------------------------------------
    def test_stop_brakes_and_fails_the_move_with_stopped(self, harness: RobotHarness) -> None:
        robot = harness.robot
        status = robot.move_joints(harness.far_joint_target, harness.slow_joint_speed, harness.joint_accel)
        assert harness.wait_until(lambda: robot.state().moving, 1.0)
        harness.wait(0.3)
        robot.stop()
        harness.finish(status, 1.0)
        assert status.error is not None and status.error.code == "stopped"
        assert harness.wait_until(lambda: not robot.state().moving, 2.0)
        joints = robot.joint_positions()
        assert max(abs(a - b) for a, b in zip(joints, harness.far_joint_target)) > harness.joint_tolerance
        assert robot.fault() is None

    def test_stop_when_idle_is_harmless(self, harness: RobotHarness) -> None:
        robot = harness.robot
        robot.stop()
        robot.stop()
        assert robot.fault() is None
        status = robot.move_joints(harness.joint_target, harness.joint_speed, harness.joint_accel)
        assert harness.finish(status).success, status.error

    # -- faults ---------------------------------------------------------------------------------
    def test_a_protective_stop_fails_the_move_and_is_reported(self, harness: RobotHarness) -> None:
        robot = harness.robot
        status = robot.move_joints(harness.far_joint_target, harness.slow_joint_speed, harness.joint_accel)
        assert harness.wait_until(lambda: robot.state().moving, 1.0)
        harness.inject_protective_stop()
        harness.finish(status, 1.0)
        assert status.error is not None and status.error.code == "protective_stop", status.error
        assert harness.wait_until(lambda: robot.fault() is not None, 1.0)
        fault = robot.fault()
        assert fault is not None and fault.code == "protective_stop"
        assert "PROTECTIVE_STOP" in fault.reason or "protective" in fault.reason.lower()
        assert robot.state().protective_stop
        again = robot.move_joints(harness.joint_target, harness.joint_speed, harness.joint_accel)
        assert harness.wait_until(lambda: again.done, 1.0)
        assert again.error is not None and again.error.code == "protective_stop"
