"""The robot and I/O contracts against the simulated UR5, on a stepped `SimClock`."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import pytest
from io_contract import IOContract, IOHarness
from link_contract import LinkHarness, LinkLossContract
from robot_contract import RobotContract, RobotHarness

from algo.geometry import Pose
from cell.clock import SimClock
from devices.ur.sim import SimUR5

HOME = (0.2, -1.7, 1.9, -1.8, -1.57, 0.3)


def _stepper(clock: SimClock, robot: SimUR5) -> Callable[[float], None]:
    def wait(seconds: float) -> None:
        for _ in range(max(1, round(seconds / clock.step_s))):
            robot.step(clock.advance())
    return wait


@pytest.fixture
def sim_robot() -> Iterator[tuple[SimClock, SimUR5]]:
    clock = SimClock(step_s=0.01)
    robot = SimUR5(clock, home=HOME)
    robot.connect(1.0)
    yield clock, robot
    robot.close()


def _robot_harness(clock: SimClock, robot: SimUR5) -> RobotHarness:
    home_pose = robot.tcp_pose()
    return RobotHarness(
        robot=robot, home_joints=HOME,
        joint_target=(0.4, -1.6, 1.8, -1.7, -1.57, 0.2),
        far_joint_target=(1.2, -1.7, 1.9, -1.8, -1.57, 0.3),
        linear_target=home_pose.moved(dx=40.0, dy=-30.0, dz=-60.0),
        unreachable_pose=Pose(2000.0, 0.0, 300.0, 0.0, math.pi, 0.0),
        wait=_stepper(clock, robot), inject_protective_stop=robot.sim_protective_stop)


class TestSimUR5Robot(RobotContract):
    @pytest.fixture
    def harness(self, sim_robot: tuple[SimClock, SimUR5]) -> RobotHarness:
        return _robot_harness(*sim_robot)


class TestSimUR5LinkLoss(LinkLossContract):
    @pytest.fixture
    def link(self, sim_robot: tuple[SimClock, SimUR5]) -> LinkHarness:
        clock, robot = sim_robot
        return LinkHarness(arm=_robot_harness(clock, robot), drop_link=robot.sim_link_lost,
                           restore_link=robot.sim_restore_link)


class TestSimUR5DigitalIO(IOContract):
    @pytest.fixture
    def harness(self, sim_robot: tuple[SimClock, SimUR5]) -> IOHarness:
        clock, robot = sim_robot
        return IOHarness(io=robot, output="tool_out0", input="digital_in0", set_input=robot.sim_set_input,
                         wait=_stepper(clock, robot))
