"""Protective stop, emergency stop and a program stopped on the pendant, through the real ur-rtde
library and the emulator: each is a `DeviceFault` carrying the robot's own mode / safety / runtime
words, a running move fails with it, and the adapter recovers once a person clears it and asks."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
from conftest import fast_settings

from devices.ur.adapter import URRobot
from devices.ur.emulator import URControllerEmulator


def wait_for(condition: Callable[[], bool], timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


FAR = (1.0, -1.7, 1.9, -1.8, -1.57, 0.3)


@pytest.mark.parametrize(("inject", "code", "words"), [
    ("protective_stop", "protective_stop", ("PROTECTIVE_STOP", "runtime state PAUSED")),
    ("emergency_stop", "emergency_stop", ("ROBOT_EMERGENCY_STOP", "POWER_OFF")),
    ("stop_program", "program_stopped", ("runtime state STOPPED", "safety mode NORMAL")),
])
def test_a_safety_event_mid_move_fails_the_move_with_the_robots_words(
        emulator: URControllerEmulator, robot: URRobot, inject: str, code: str, words: tuple[str, ...]) -> None:
    status = robot.move_joints(FAR, 0.6, 3.0)
    assert wait_for(lambda: robot.state().moving, 1.0)
    getattr(emulator, inject)()
    assert wait_for(lambda: status.done, 1.0)
    assert status.error is not None and status.error.code == code
    fault = robot.fault()
    assert fault is not None and fault.code == code
    for word in words:
        assert word in fault.reason, fault.reason
    assert word in status.error.reason
    # The arm really stopped (the emulator's arm is not at the target).
    assert wait_for(lambda: not emulator.model.arm.state().moving, 2.0)
    assert max(abs(a - b) for a, b in zip(emulator.joint_positions(), FAR)) > 0.05


@pytest.mark.parametrize("inject", ["protective_stop", "emergency_stop", "stop_program"])
def test_a_move_while_stopped_is_refused_with_the_fault(emulator: URControllerEmulator, robot: URRobot,
                                                        inject: str) -> None:
    getattr(emulator, inject)()
    assert wait_for(lambda: robot.fault() is not None, 1.0)
    status = robot.move_linear(robot.tcp_pose().moved(dz=-10.0), 100.0, 1000.0)
    assert status.done and status.error is not None
    assert status.error.code == robot.fault().code     # type: ignore[union-attr]
    assert emulator.commands_seen().count(3) == 0      # no moveL ever reached the controller


def test_after_a_protective_stop_is_unlocked_a_reconnect_brings_the_arm_back(
        emulator: URControllerEmulator, robot: URRobot) -> None:
    emulator.protective_stop()
    assert wait_for(lambda: robot.fault() is not None, 1.0)
    unlock = robot.unlock_protective_stop()           # through ur-rtde's dashboard client
    assert wait_for(lambda: unlock.done, 2.0) and unlock.success, unlock.error
    assert emulator.model.arm.state().safety == "NORMAL"
    # The program stays paused after a protective stop: a fresh connect uploads the script again.
    assert wait_for(lambda: robot.fault() is not None and robot.fault().code == "program_stopped", 1.0)
    robot.connect(5.0)
    assert robot.fault() is None
    status = robot.move_linear(robot.tcp_pose().moved(dz=-10.0), 100.0, 1000.0)
    assert wait_for(lambda: status.done, 3.0) and status.success, status.error


def test_the_library_refusing_a_move_reports_why(emulator: URControllerEmulator, robot: URRobot) -> None:
    # The program stops between our check and the library's: ur-rtde's moveL returns false, and the
    # adapter explains with the state the worker saw.
    emulator.stop_program()
    status = robot.move_linear(robot.tcp_pose().moved(dz=-10.0), 100.0, 1000.0)
    assert wait_for(lambda: status.done, 1.0)
    assert status.error is not None and status.error.code == "program_stopped"
    assert "STOPPED" in status.error.reason


def test_connecting_to_a_stopped_arm_reports_the_stop_and_recovers_on_reconnect(
        emulator: URControllerEmulator) -> None:
    emulator.protective_stop()
    robot = URRobot("robot", fast_settings(emulator.host))
    try:
        robot.connect(5.0)                               # state and I/O work; the program cannot start
        fault = robot.fault()
        assert fault is not None and fault.code == "protective_stop" and "PROTECTIVE_STOP" in fault.reason
        unlock = robot.unlock_protective_stop()
        assert wait_for(lambda: unlock.done, 2.0) and unlock.success, unlock.error
        assert wait_for(lambda: robot.fault() is not None and robot.fault().code == "program_stopped", 1.0)
        robot.connect(5.0)
        assert robot.fault() is None
    finally:
        robot.close()
