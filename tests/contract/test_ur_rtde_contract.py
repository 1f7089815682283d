"""The robot and I/O contracts against the real UR adapter: ur-rtde 1.6.5 talking to our controller
emulator on its own loopback address (the library runs in the adapter's worker process)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import pytest
from io_contract import IOContract, IOHarness
from link_contract import LinkHarness, LinkLossContract
from robot_contract import RobotContract, RobotHarness

from algo.geometry import Pose
from devices.ur.adapter import URRobot, URSettings
from devices.ur.emulator import URControllerEmulator

HOME = (0.2, -1.7, 1.9, -1.8, -1.57, 0.3)


def _wall_wait(seconds: float) -> None:
    time.sleep(seconds)


@pytest.fixture
def cell() -> Iterator[tuple[URControllerEmulator, URRobot]]:
    emulator = URControllerEmulator.on_free_address(home=HOME)
    robot = URRobot("robot", URSettings(host=emulator.host, request_timeout_s=1.0))
    try:
        robot.connect(5.0)
        yield emulator, robot
    finally:
        robot.close()
        emulator.close()


def _robot_harness(emulator: URControllerEmulator, robot: URRobot) -> RobotHarness:
    home_pose = robot.tcp_pose()
    return RobotHarness(
        robot=robot, home_joints=HOME,
        joint_target=(0.3, -1.65, 1.85, -1.75, -1.57, 0.25),
        far_joint_target=(1.0, -1.7, 1.9, -1.8, -1.57, 0.3),
        linear_target=home_pose.moved(dx=20.0, dy=-15.0, dz=-30.0),
        unreachable_pose=Pose(2000.0, 0.0, 300.0, 0.0, math.pi, 0.0),
        wait=_wall_wait, inject_protective_stop=emulator.protective_stop,
        # The slow move lasts about 4 s on the wall clock: long enough that a test starved for a second or two
        # on a loaded machine still stops or faults it while it runs (the emulator's motion does not wait).
        joint_speed=1.5, joint_accel=6.0, slow_joint_speed=0.2, linear_speed=150.0,
        linear_accel=1500.0, move_timeout_s=10.0)


class TestURRtdeRobot(RobotContract):
    @pytest.fixture
    def harness(self, cell: tuple[URControllerEmulator, URRobot]) -> RobotHarness:
        return _robot_harness(*cell)


class TestURRtdeLinkLoss(LinkLossContract):
    @pytest.fixture
    def link(self, cell: tuple[URControllerEmulator, URRobot]) -> LinkHarness:
        emulator, robot = cell
        return LinkHarness(arm=_robot_harness(emulator, robot), drop_link=emulator.drop_link,
                           restore_link=emulator.restore_link)


class TestURRtdeDigitalIO(IOContract):
    @pytest.fixture
    def harness(self, cell: tuple[URControllerEmulator, URRobot]) -> IOHarness:
        emulator, robot = cell
        return IOHarness(io=robot, output="tool_out0", input="digital_in0",
                         set_input=emulator.set_digital_input, wait=_wall_wait)
