"""The lost-link contract: what a robot adapter reports when its link to the controller goes.

A test module subclasses `LinkLossContract` and provides a ``link`` fixture returning a
`LinkHarness`: a `RobotHarness` (see `robot_contract`) plus a way to pull the cable and plug it
back. The real UR adapter runs it against the controller emulator (`drop_link` / `restore_link`),
the simulated UR5 against its own hooks (`sim_link_lost` / `sim_restore_link`), so a station that
switches between them sees the same thing:

- a running move fails with a link code (``link_lost``, ``stale`` or ``timeout``), the same one
  `fault()` then reports, its reason telling the operator to reconnect;
- `state()` reads mode DISCONNECTED; moves and output writes are refused with that fault;
- nothing reconnects by itself: the fault stands after the link is back until `connect()` is called,
  and a `connect()` while the link is still down raises a `DeviceFault`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import pytest
from robot_contract import RobotHarness

from devices.base import DeviceFault
from devices.interfaces import DigitalIO

LINK_CODES = ("link_lost", "stale", "timeout")


@dataclass
class LinkHarness:
    """What a robot implementation gives the lost-link contract."""

    arm: RobotHarness
    drop_link: Callable[[], None]            # the cable is pulled
    restore_link: Callable[[], None]         # it is plugged back
    output: str = "digital_out1"             # an output the robot's I/O has
    detect_s: float = 2.5                    # (robot) time a loss may take to be noticed
    connect_timeout_s: float = 5.0
    quiet_s: float = 0.5                     # how long to watch for a reconnect nobody asked for


class LinkLossContract:
    """Behaviour every robot adapter keeps on a lost link. Subclasses provide ``link``."""

    def _lose_the_link(self, link: LinkHarness) -> DeviceFault:
        robot = link.arm.robot
        link.drop_link()
        assert link.arm.wait_until(lambda: robot.fault() is not None, link.detect_s), "the loss went unnoticed"
        fault = robot.fault()
        assert fault is not None
        return fault

    def test_a_move_running_when_the_link_goes_fails_with_the_link_fault(self, link: LinkHarness) -> None:
        arm, robot = link.arm, link.arm.robot
        status = robot.move_joints(arm.far_joint_target, arm.slow_joint_speed, arm.joint_accel)
        assert arm.wait_until(lambda: robot.state().moving, 1.0)
        fault = self._lose_the_link(link)
        arm.finish(status, link.detect_s)
        assert not status.success and status.error is not None
        assert status.error.code in LINK_CODES
        assert fault.code == status.error.code
        assert "reconnect" in fault.reason
        assert robot.state().mode == "DISCONNECTED"

    def test_moves_and_writes_are_refused_with_the_link_fault(self, link: LinkHarness) -> None:
        arm, robot = link.arm, link.arm.robot
        fault = self._lose_the_link(link)
        assert fault.code in LINK_CODES
        move = robot.move_joints(arm.joint_target, arm.joint_speed, arm.joint_accel)
        assert arm.wait_until(lambda: move.done, 1.0)
        assert move.error is not None and move.error.code == fault.code
        line = robot.move_linear(arm.linear_target, arm.linear_speed, arm.linear_accel)
        assert arm.wait_until(lambda: line.done, 1.0)
        assert line.error is not None and line.error.code == fault.code
        assert isinstance(robot, DigitalIO)
        write = robot.write(link.output, True)
        assert arm.wait_until(lambda: write.done, 1.0)
        assert write.error is not None and write.error.code == fault.code
        robot.stop()                              # harmless: nothing to stop through a dead link

    def test_no_hidden_reconnect_the_fault_goes_on_connect(self, link: LinkHarness) -> None:
        arm, robot = link.arm, link.arm.robot
        fault = self._lose_the_link(link)
        link.restore_link()
        arm.wait(link.quiet_s)
        still = robot.fault()
        assert still is not None and still.code == fault.code, "the fault went without a connect()"
        robot.connect(link.connect_timeout_s)
        assert robot.fault() is None
        assert robot.state().mode == "RUNNING"
        status = robot.move_joints(arm.joint_target, arm.joint_speed, arm.joint_accel)
        assert arm.finish(status).success, status.error
        assert isinstance(robot, DigitalIO)
        write = robot.write(link.output, True)
        assert arm.wait_until(lambda: write.done, 1.0) and write.success, write.error
        assert robot.read(link.output)

    def test_connect_while_the_link_is_down_fails_and_the_fault_stands(self, link: LinkHarness) -> None:
        robot = link.arm.robot
        self._lose_the_link(link)
        with pytest.raises(DeviceFault):
            robot.connect(min(link.connect_timeout_s, 2.0))
        assert robot.fault() is not None
        link.restore_link()
        robot.connect(link.connect_timeout_s)
        assert robot.fault() is None
