"""The simulated UR5 beyond the shared contract: timing on the station clock, determinism, the other
safety hooks, and the UR signal set."""

from __future__ import annotations

import math

import pytest

from algo.geometry import Pose
from cell.clock import SimClock
from devices.base import OpStatus, Steppable
from devices.interfaces import DigitalIO, Robot
from devices.ur.kinematics import rotation_between
from devices.ur.sim import SimUR5

HOME = (0.2, -1.7, 1.9, -1.8, -1.57, 0.3)


def make(step_s: float = 0.01) -> tuple[SimClock, SimUR5]:
    clock = SimClock(step_s=step_s)
    robot = SimUR5(clock, home=HOME)
    robot.connect(1.0)
    return clock, robot


def run_until_done(clock: SimClock, robot: SimUR5, status, limit_s: float = 30.0) -> list[tuple[float, Pose]]:  # type: ignore[no-untyped-def]
    trace = []
    while not status.done and clock.now() < limit_s:
        robot.step(clock.advance())
        trace.append((clock.now(), robot.tcp_pose()))
    return trace


def test_a_joint_move_takes_the_trapezoid_time_on_the_station_clock() -> None:
    clock, robot = make()
    target = list(HOME)
    target[0] += 1.0                              # 1 rad at 0.5 rad/s, 1 rad/s^2: 0.5 s ramps + 1.5 s cruise
    status = robot.move_joints(target, 0.5, 1.0)
    run_until_done(clock, robot, status)
    assert status.success
    assert clock.now() == pytest.approx(2.5, abs=clock.step_s + 1e-9)


def test_the_same_commands_give_the_same_trajectory() -> None:
    traces = []
    for _ in range(2):
        clock, robot = make()
        status = robot.move_linear(robot.tcp_pose().moved(dx=60.0, dz=-40.0), 150.0, 600.0)
        trace = run_until_done(clock, robot, status)
        for _ in range(10):
            robot.step(clock.advance())
        robot.sim_protective_stop()
        traces.append((trace, robot.joint_positions()))
    assert traces[0] == traces[1]


def test_joints_follow_the_tool_during_a_linear_move() -> None:
    clock, robot = make()
    status = robot.move_linear(robot.tcp_pose().moved(dy=80.0, dz=-50.0), 200.0, 800.0)
    while not status.done:
        robot.step(clock.advance())
        fk = robot.kinematics.forward(robot.joint_positions())
        assert fk.distance_to(robot.tcp_pose()) < 1e-6
        assert rotation_between(fk, robot.tcp_pose()) < 1e-9


def test_emergency_stop_powers_the_arm_off_until_cleared() -> None:
    clock, robot = make()
    target = list(HOME)
    target[0] += 1.0
    status = robot.move_joints(target, 0.5, 1.0)
    for _ in range(50):
        robot.step(clock.advance())
    robot.sim_emergency_stop()
    robot.step(clock.advance())
    assert status.error is not None and status.error.code == "emergency_stop"
    fault = robot.fault()
    assert fault is not None and fault.code == "emergency_stop" and "ROBOT_EMERGENCY_STOP" in fault.reason
    assert robot.state().mode == "POWER_OFF"
    robot.sim_clear_faults()
    for _ in range(100):
        robot.step(clock.advance())
    assert robot.fault() is None
    assert robot.move_joints(HOME, 1.0, 2.0).error is None


def test_a_program_stopped_on_the_pendant_is_a_fault() -> None:
    _, robot = make()
    robot.sim_program_stopped()
    fault = robot.fault()
    assert fault is not None and fault.code == "program_stopped"
    status = robot.move_joints(HOME, 1.0, 2.0)
    assert status.error is not None and status.error.code == "program_stopped"


def test_unlocking_a_protective_stop_lets_the_arm_move_again() -> None:
    clock, robot = make()
    robot.sim_protective_stop()
    assert robot.fault() is not None
    robot.sim_unlock_protective_stop()
    assert robot.fault() is None
    status = robot.move_joints((0.3, -1.7, 1.9, -1.8, -1.57, 0.3), 1.0, 2.0)
    run_until_done(clock, robot, status)
    assert status.success


def _cruising() -> tuple[SimClock, SimUR5, OpStatus[None]]:
    """A 2 rad move of joint 0 at 1 rad/s and 2 rad/s^2, at cruise speed (1 s in, 0.5 s after reaching it)."""
    clock, robot = make()
    target = list(HOME)
    target[0] += 2.0
    status = robot.move_joints(target, 1.0, 2.0)
    while clock.now() < 1.0:
        robot.step(clock.advance())
    return clock, robot, status


def test_a_stop_brakes_at_the_given_deceleration() -> None:
    clock, robot, status = _cruising()
    at_stop = robot.joint_positions()[0]
    robot.stop(decel=4.0)                         # 1 rad/s at 4 rad/s^2: 0.25 s and 0.125 rad
    run_until_done(clock, robot, status)
    while robot.state().moving:
        robot.step(clock.advance())
    assert status.error is not None and status.error.code == "stopped"
    assert robot.joint_positions()[0] - at_stop == pytest.approx(0.125, abs=0.011)


def test_moves_and_writes_before_connect_are_refused() -> None:
    robot = SimUR5(SimClock(), home=HOME)
    assert robot.move_joints(HOME, 1.0, 1.0).error.code == "not_connected"   # type: ignore[union-attr]
    assert robot.write("digital_out0", True).error.code == "not_connected"   # type: ignore[union-attr]


def test_ur_signal_names_and_the_input_hook() -> None:
    _, robot = make()
    assert isinstance(robot, Robot) and isinstance(robot, DigitalIO) and isinstance(robot, Steppable)
    signals = robot.signals()
    assert [n for n in signals if signals[n] == "in"] == [*(f"digital_in{i}" for i in range(8)), "tool_in0", "tool_in1"]
    assert [n for n in signals if signals[n] == "out"] == [*(f"digital_out{i}" for i in range(8)), "tool_out0",
                                                          "tool_out1"]
    robot.sim_set_input("tool_in1", True)
    assert robot.read("tool_in1")
    with pytest.raises(KeyError):
        robot.sim_set_input("digital_out0", True)


def test_a_tcp_offset_moves_the_tool_point_not_the_joints() -> None:
    _, robot = make()
    flange = robot.tcp_pose()
    q = robot.joint_positions()
    robot.set_tcp_offset(Pose(0.0, 0.0, 100.0))
    assert robot.joint_positions() == q
    assert robot.tcp_pose().distance_to(flange) == pytest.approx(100.0)
    # The tool points down at home: the TCP is 100 mm below the flange.
    assert robot.tcp_pose().z == pytest.approx(flange.z - 100.0, abs=1.0)


def test_home_outside_the_limits_is_refused() -> None:
    with pytest.raises(ValueError, match="joint 0"):
        SimUR5(SimClock(), home=(7.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert math.isfinite(SimUR5(SimClock()).tcp_pose().x)


# -- a lost link (the shared behaviour is in tests/contract/link_contract.py) ------------------------
def test_a_lost_link_brakes_the_arm_at_the_move_acceleration() -> None:
    clock, robot, status = _cruising()
    at_loss = robot.joint_positions()[0]
    robot.sim_link_lost("cable pulled")
    assert status.done and status.error is not None and status.error.code == "link_lost"
    assert status.error.reason == "cable pulled; reconnect to retry"
    for _ in range(100):
        robot.step(clock.advance())
    assert robot.sim_motion is None               # the controller brought it to rest
    assert robot.joint_positions()[0] - at_loss == pytest.approx(0.25, abs=0.011)   # 1 rad/s at 2 rad/s^2


def test_the_state_is_the_last_one_reported_until_a_reconnect() -> None:
    clock, robot = make()
    status = robot.move_joints((1.2, -1.7, 1.9, -1.8, -1.57, 0.3), 0.4, 3.0)
    for _ in range(30):
        robot.step(clock.advance())
    lost_at = clock.now()
    robot.sim_link_lost()
    for _ in range(200):
        robot.step(clock.advance())
    assert status.error is not None
    state = robot.state()
    assert state.mode == "DISCONNECTED" and state.timestamp == lost_at
    assert state.moving                           # what the controller said last, as the adapter keeps it
    robot.sim_restore_link()
    robot.connect(1.0)
    state = robot.state()
    assert state.mode == "RUNNING" and state.program_running and not state.moving
    assert state.timestamp == clock.now()


def test_outputs_keep_their_value_through_a_lost_link() -> None:
    clock, robot = make()
    assert robot.write("tool_out0", True).success      # the vacuum of a held part
    robot.sim_link_lost()
    refused = robot.write("tool_out0", False)
    assert refused.error is not None and refused.error.code == "link_lost"
    robot.step(clock.advance())
    assert robot.read("tool_out0")                     # the controller keeps it on: the part stays held
    robot.sim_restore_link()
    robot.connect(1.0)
    assert robot.read("tool_out0")


def test_a_controller_timeout_is_reported_with_its_own_code() -> None:
    _, robot = make()
    robot.sim_link_lost("no answer within 1.0 s while waiting for a move_linear request", "timeout")
    fault = robot.fault()
    assert fault is not None and fault.code == "timeout"
    assert robot.move_linear(robot.tcp_pose().moved(dz=-10.0), 100.0, 500.0).error.code == "timeout"  # type: ignore[union-attr]
    robot.sim_link_lost("a second loss")          # the first fault stands
    assert robot.fault() is fault
    with pytest.raises(ValueError, match="link fault code"):
        robot.sim_link_lost("x", "protective_stop")


def test_a_reconnect_starts_the_program_again_unless_the_arm_is_stopped() -> None:
    # As ur-rtde's connect: the control script is uploaded only to a running arm in a normal safety mode.
    _, robot = make()
    robot.sim_protective_stop()
    robot.sim_link_lost()
    robot.sim_restore_link()
    robot.connect(1.0)
    fault = robot.fault()
    assert fault is not None and fault.code == "protective_stop"
    robot.sim_unlock_protective_stop()
    fault = robot.fault()
    assert fault is not None and fault.code == "program_stopped"   # the loss stopped the script
    robot.connect(1.0)
    assert robot.fault() is None
