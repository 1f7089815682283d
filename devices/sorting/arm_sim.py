"""A simulated parallelogram arm (the sorting line's master) stepped on the station clock: a `Robot`.

The arm is the paper's (002, section III): three stepper joints, a parallelogram that keeps the
vacuum cup level (`devices.sorting.kinematics`). Moves follow the shared trapezoid motion model
(`devices.motion`): joint moves are synchronised (``movej``-like), linear moves run the cup on a
straight line, each point of which is solved by the closed-form inverse kinematics; a line that
leaves the reach anywhere is refused before anything moves. Everything is a function of the injected
clock: the same commands at the same ticks give the same run. No threads.

A real master would use the same `Robot` interface through an adapter to its controller: the
paper's controllers are Arduinos driving A4988 stepper drivers, so either a ClearCore-style line
protocol (`devices.scara.protocol`, CRC and sequence numbers) or the slaves' own Modbus register map
(FC16 joint angles, a status register) with the master as one more unit; docs/sorting-line.md says
what each needs. Only this simulator exists today.

Refusals carry the codes of the robot contract (``tests/contract/robot_contract.py``): ``bad_target``,
``unreachable``, ``joint_limit``, ``bad_speed``, ``busy``, ``not_connected``, ``protective_stop``;
a move cut short by `stop()` fails with ``stopped``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from algo.geometry import Pose
from devices.base import Clock, MoveRefused
from devices.interfaces import Robot
from devices.kinds import DeviceKind
from devices.motion import JointMotion, LinearMotion
from devices.sim_arm import SimArm, Target
from devices.sorting.kinematics import ParallelArmKinematics, ReachError

# Above these a request is a mistake, not a fast move (stepper arms of this size do ~0.5 m/s, ~3 rad/s).
MAX_LINEAR_SPEED_MM_S = 2000.0
MAX_LINEAR_ACCEL_MM_S2 = 20000.0
MAX_JOINT_SPEED_RAD_S = 10.0
MAX_JOINT_ACCEL_RAD_S2 = 100.0


class SimParallelArm(SimArm):
    """Implements `devices.interfaces.Robot` and `devices.base.Steppable`: `SimArm` over the parallel
    arm's kinematics and the shared trapezoid motion. Call `step(now)` every tick.

    Joint positions are in rad. A tool pose's orientation is level: targets must have rx = ry = 0 and
    their rz is ignored (a round cup has no yaw), `tcp_pose` reports 0. A move asked for while the arm
    still brakes from a `stop()` starts once it is at rest; one asked for during another move is
    refused with ``busy``.
    """

    kinematics: ParallelArmKinematics

    def __init__(self, clock: Clock, kinematics: ParallelArmKinematics | None = None, *, name: str = "master",
                 start_joints: Sequence[float] | None = None, path_step_mm: float = 5.0) -> None:
        super().__init__(clock, kinematics or ParallelArmKinematics(), name=name)
        start = tuple(float(q) for q in (start_joints if start_joints is not None else (0.0, 0.0, 0.0)))
        problem = self.kinematics.joints_error(start)
        if problem is not None:
            raise ValueError(f"start joints: {problem}")
        self.path_step_mm = path_step_mm
        self._q: tuple[float, ...] = start
        self._motion: JointMotion | LinearMotion | None = None

    # -- the motion model (SimArm) ----------------------------------------------------------------
    def _advance(self, now: float) -> bool | None:
        motion = self._motion
        if motion is None:
            return None
        self._q = self._joints_at(motion, now)
        if not motion.done(now):
            return None
        self._motion = None
        return motion.reached_target(now)

    def _joints_at(self, motion: JointMotion | LinearMotion, t: float) -> tuple[float, ...]:
        if isinstance(motion, JointMotion):
            return tuple(float(q) for q in motion.joints_at(t))
        try:
            return self.kinematics.inverse(motion.pose_at(t))
        except ReachError:
            return self._q  # not reached: every point of the line was checked before the move started

    def _brake(self, now: float) -> None:
        if self._motion is not None:
            self._motion.stop(now)

    def _braking(self) -> bool:
        return self._motion is not None

    def _check(self, target: Target, speed: float, accel: float) -> Target:
        linear = isinstance(target, Pose)
        max_speed, max_accel = ((MAX_LINEAR_SPEED_MM_S, MAX_LINEAR_ACCEL_MM_S2) if linear
                                else (MAX_JOINT_SPEED_RAD_S, MAX_JOINT_ACCEL_RAD_S2))
        unit = "mm/s" if linear else "rad/s"
        for what, value, limit, per in (("speed", speed, max_speed, unit), ("acceleration", accel, max_accel,
                                                                               f"{unit}^2")):
            if not (math.isfinite(value) and 0 < value <= limit):
                raise MoveRefused("bad_speed", f"{what} {value!r} must be positive and at most {limit:g} {per}")
        if isinstance(target, Pose):
            if not target.is_finite():
                raise MoveRefused("bad_target", f"target {target} is not finite")
            level = Pose(target.x, target.y, target.z, target.rx, target.ry, 0.0)
            problem = self.kinematics.reach_error(level)
            if problem is not None:
                raise MoveRefused("unreachable", problem)
            self._check_line(self.tcp_pose(), level)
            return Pose(target.x, target.y, target.z)
        if len(target) != self.kinematics.joint_count or not all(math.isfinite(q) for q in target):
            raise MoveRefused("bad_target", f"expected {self.kinematics.joint_count} finite joint values, got "
                                            f"{list(target)}")
        problem = self.kinematics.joints_error(target)
        if problem is not None:
            raise MoveRefused("joint_limit", problem)
        return target

    def _check_line(self, start: Pose, end: Pose) -> None:
        """Every point of the straight line must be reachable: a 3-joint arm cannot cut across its base."""
        p0, p1 = start.position(), end.position()
        count = max(1, math.ceil(float(np.linalg.norm(p1 - p0)) / self.path_step_mm))
        for i in range(1, count):
            p = p0 + (p1 - p0) * (i / count)
            problem = self.kinematics.reach_error(Pose(float(p[0]), float(p[1]), float(p[2])))
            if problem is not None:
                raise MoveRefused("unreachable", f"the straight line to {end} leaves the reach: {problem}; move "
                                                 "through a joint position first")

    def _plan(self, target: Target, speed: float, accel: float, now: float) -> None:
        if isinstance(target, Pose):
            self._motion = LinearMotion(self.tcp_pose(), target, speed, accel, now)
        else:
            self._motion = JointMotion(self._q, target, speed, accel, now)

    def tcp_pose(self) -> Pose:
        return self.kinematics.forward(self._q)

    def joint_positions(self) -> tuple[float, ...]:
        return self._q


# Simulated only (no real adapter yet): a station names it and runs under --sim.
KIND = DeviceKind("parallel_arm", simulated_as="simulate_parallel_arm", provides=(Robot,))
