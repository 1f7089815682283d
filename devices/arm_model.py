"""What every arm, real or simulated, answers from its kinematics model alone.

The ClearCore SCARA adapter and every simulated arm (`devices.sim_arm`) have a ``kinematics`` object;
the `Robot` questions about the arm's geometry are its answers, whatever talks to the motors.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from algo.geometry import Pose


class ArmKinematics(Protocol):
    """What an arm knows of its geometry: its joints, their limits and where it reaches."""

    @property
    def joint_count(self) -> int: ...

    def joint_limits(self) -> Sequence[tuple[float, float]]: ...

    def reach_error(self, pose: Pose) -> str | None: ...


class KinematicArm:
    """`Robot.joint_count`, `joint_limits` and `reach_error` from ``self.kinematics``."""

    kinematics: ArmKinematics

    def joint_count(self) -> int:
        return self.kinematics.joint_count

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        return self.kinematics.joint_limits()

    def reach_error(self, pose: Pose) -> str | None:
        return self.kinematics.reach_error(pose)
