"""The robot contract against the simulated gantry and the mobile robot built on it: both are `SimArm`
configurations (devices/sim_arm.py), so they keep the same promises as the SCARA and parallel-arm sims."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from robot_contract import RobotContract, RobotHarness

from algo.geometry import Pose
from cell.clock import SimClock
from devices.amr.sim import SimAMR
from devices.cartesian.sim import SimCartesianRobot

HOME = Pose(0.0, 0.0, 250.0)


def _stepper(clock: SimClock, robot: SimCartesianRobot) -> Callable[[float], None]:
    def wait(seconds: float) -> None:
        for _ in range(max(1, round(seconds / clock.step_s))):
            robot.step(clock.advance())
    return wait


@pytest.fixture
def gantry() -> Iterator[tuple[SimClock, SimCartesianRobot]]:
    clock = SimClock(step_s=0.01)
    robot = SimCartesianRobot(clock, start=HOME)
    robot.connect(1.0)
    yield clock, robot
    robot.close()


class TestSteppedGantryRobot(RobotContract):
    @pytest.fixture
    def harness(self, gantry: tuple[SimClock, SimCartesianRobot]) -> RobotHarness:
        clock, robot = gantry
        return RobotHarness(
            robot=robot, home_joints=(0.0, 0.0, 250.0),
            joint_target=(50.0, -40.0, 200.0),
            far_joint_target=(600.0, 300.0, 100.0),      # 680 mm at 200 mm/s: over 3 s
            linear_target=Pose(120.0, 80.0, 150.0),
            unreachable_pose=Pose(5000.0, 0.0, 100.0),
            wait=_stepper(clock, robot), inject_protective_stop=robot.sim_protective_stop,
            joint_speed=500.0, joint_accel=2000.0, slow_joint_speed=200.0, joint_tolerance=0.01,
            notes={"joints": "the tool's x, y, z in mm"})


class TestSteppedMobileRobot(RobotContract):
    @pytest.fixture
    def harness(self) -> Iterator[RobotHarness]:
        clock = SimClock(step_s=0.01)
        amr = SimAMR(clock)
        amr.connect(1.0)
        yield RobotHarness(
            robot=amr, home_joints=(0.0, 0.0, 0.0),
            joint_target=(300.0, -200.0, 0.0),
            far_joint_target=(1500.0, 1000.0, 0.0),      # 1.8 m at 500 mm/s: over 3 s
            linear_target=Pose(400.0, 250.0, 0.0),
            unreachable_pose=Pose(0.0, 0.0, 300.0),      # it drives on the floor
            wait=_stepper(clock, amr), inject_protective_stop=amr.sim_protective_stop,
            joint_speed=1000.0, joint_accel=1000.0, slow_joint_speed=500.0, joint_tolerance=0.01,
            linear_speed=800.0, linear_accel=1000.0, notes={"joints": "x, y on the floor in mm, z = 0"})
        amr.close()

    def test_joint_count_and_limits_describe_the_arm(self, harness: RobotHarness) -> None:
        # The contract's one exception: a mobile robot's z has no travel (it drives on the floor).
        robot = harness.robot
        limits = robot.joint_limits()
        assert robot.joint_count() == len(harness.home_joints) == len(limits) == 3
        (x_low, x_high), (y_low, y_high), z = limits
        assert x_low < x_high and y_low < y_high and z == (0.0, 0.0)
