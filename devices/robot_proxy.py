"""A device that stands in front of a robot and forwards the `Robot` protocol to it.

Wrappers (the zone guard that checks each planned move, the line's robot whose controller I/O is a side
of the wiring) override only what they change; everything else goes to ``self.robot`` here, once.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from algo.geometry import Pose
from devices.base import DeviceFault, OpStatus
from devices.interfaces import RobotState


class RobotProxy:
    """Forwards every `Robot` call to ``self.robot``."""

    robot: Any

    def connect(self, timeout_s: float) -> None:
        self.robot.connect(timeout_s)

    def close(self) -> None:
        self.robot.close()

    def fault(self) -> DeviceFault | None:
        fault: DeviceFault | None = self.robot.fault()
        return fault

    def joint_count(self) -> int:
        return int(self.robot.joint_count())

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        limits: Sequence[tuple[float, float]] = self.robot.joint_limits()
        return limits

    def reach_error(self, pose: Pose) -> str | None:
        problem: str | None = self.robot.reach_error(pose)
        return problem

    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        status: OpStatus[None] = self.robot.move_joints(joints, speed, accel)
        return status

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        status: OpStatus[None] = self.robot.move_linear(pose, speed, accel)
        return status

    def stop(self) -> None:
        self.robot.stop()

    def tcp_pose(self) -> Pose:
        pose: Pose = self.robot.tcp_pose()
        return pose

    def joint_positions(self) -> tuple[float, ...]:
        return tuple(self.robot.joint_positions())

    def state(self) -> RobotState:
        state: RobotState = self.robot.state()
        return state
