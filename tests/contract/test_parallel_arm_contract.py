"""The robot contract against the sorting line's simulated parallelogram arm, stepped on a `SimClock`."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import pytest
from robot_contract import RobotContract, RobotHarness

from algo.geometry import Pose
from cell.clock import SimClock
from devices.sorting.arm_sim import SimParallelArm

HOME = (0.0, 0.0, 0.0)


@pytest.fixture
def stepped_arm() -> Iterator[tuple[SimClock, SimParallelArm]]:
    clock = SimClock(step_s=0.01)
    arm = SimParallelArm(clock, start_joints=HOME)
    arm.connect(1.0)
    yield clock, arm
    arm.close()


def _stepper(clock: SimClock, arm: SimParallelArm) -> Callable[[float], None]:
    def wait(seconds: float) -> None:
        for _ in range(max(1, round(seconds / clock.step_s))):
            arm.step(clock.advance())
    return wait


class TestSteppedParallelArmRobot(RobotContract):
    @pytest.fixture
    def harness(self, stepped_arm: tuple[SimClock, SimParallelArm]) -> RobotHarness:
        clock, arm = stepped_arm
        return RobotHarness(
            robot=arm, home_joints=HOME,
            joint_target=(0.3, 0.3, 0.4),
            far_joint_target=(1.0, 0.5, 0.6),          # 1 rad at 0.4 rad/s: about 2.5 s
            linear_target=Pose(250.0, 60.0, 120.0),
            unreachable_pose=Pose(900.0, 0.0, 0.0),
            wait=_stepper(clock, arm), inject_protective_stop=arm.sim_protective_stop,
            notes={"orientation": "level cup: rx = ry = 0, rz ignored"})


def test_a_line_across_the_base_is_refused_before_moving(stepped_arm: tuple[SimClock, SimParallelArm]) -> None:
    clock, arm = stepped_arm
    wait = _stepper(clock, arm)
    first = arm.move_joints((math.radians(60.0), 0.4, 0.6), 1.0, 3.0)
    wait(3.0)
    assert first.success, first.error
    before = arm.joint_positions()
    status = arm.move_linear(Pose(-40.0, -230.0, 80.0), 200.0, 1000.0)   # the line passes 41 mm from the base axis
    assert status.done and status.error is not None and status.error.code == "unreachable"
    assert "leaves the reach" in status.error.reason
    assert arm.joint_positions() == before
