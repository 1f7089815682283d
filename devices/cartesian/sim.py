"""A simulated Cartesian robot (a three-axis gantry), stepped on the station clock: cheap to tick.

It implements `devices.interfaces.Robot` and `devices.base.Steppable` with no kinematics to solve:
the joints are the tool's x, y, z in mm, a move (linear or joint) is a straight line with the
trapezoidal profile of `devices.motion`, and a stop brakes along it. Targets outside the axis
limits are refused at once with the reason. The tool's orientation is carried as commanded (a
gantry's tool does not turn).

It stands in for an arm wherever what matters is *where the tool is when* (collision zones, hand-off
timing, thousands of simulated schedules in a property test), and it is the base of the simulated
mobile robot (`devices.amr.sim`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from algo.geometry import Pose
from devices.base import Clock, MoveRefused
from devices.motion import PathMotion
from devices.sim_arm import SimArm

Limits = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


class _StraightMotion(PathMotion):
    """A straight line between two tool positions."""

    def __init__(self, start: Pose, target: Pose, speed: float, accel: float, now: float) -> None:
        self.start_pose = start
        self.target = target
        self.delta = (target.x - start.x, target.y - start.y, target.z - start.z)
        length = (self.delta[0] ** 2 + self.delta[1] ** 2 + self.delta[2] ** 2) ** 0.5
        super().__init__(length, speed, accel, now)

    def pose_at(self, t: float) -> Pose:
        f = self.fraction(t)
        s, d = self.start_pose, self.delta
        return Pose(s.x + f * d[0], s.y + f * d[1], s.z + f * d[2], self.target.rx, self.target.ry, self.target.rz)


class AxisTravel:
    """A gantry's kinematics: the joints are the tool's x, y, z in mm, each within its travel."""

    AXES = ("x", "y", "z")

    def __init__(self, limits: Limits) -> None:
        self.limits = limits

    @property
    def joint_count(self) -> int:
        return 3

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        return self.limits

    def reach_error(self, pose: Pose) -> str | None:
        if not pose.is_finite():
            return f"target {pose} is not finite"
        for axis, value, (lo, hi) in zip(self.AXES, (pose.x, pose.y, pose.z), self.limits):
            if not lo <= value <= hi:
                return f"{axis} = {value:.1f} mm is outside the axis travel [{lo:g}, {hi:g}]"
        return None


class SimCartesianRobot(SimArm):
    """A gantry on `clock`: `SimArm` over `AxisTravel`, joints (x, y, z) in mm. Call `step(now)` every tick."""

    AXES = AxisTravel.AXES

    def __init__(self, clock: Clock, *, name: str = "robot",
                 limits: Limits = ((-1000.0, 1000.0), (-1000.0, 1000.0), (0.0, 500.0)),
                 start: Pose | None = None, max_speed: float = 3000.0, max_accel: float = 30000.0) -> None:
        super().__init__(clock, AxisTravel(limits), name=name)
        self.limits = limits
        self.max_speed = max_speed
        self.max_accel = max_accel
        self._pose = start or Pose(*(0.5 * (lo + hi) for lo, hi in limits))
        problem = self.reach_error(self._pose)
        if problem is not None:
            raise ValueError(f"start pose: {problem}")
        self._now = clock.now()
        self._motion: _StraightMotion | None = None

    # -- the motion model (SimArm) --------------------------------------------------------------
    def _check(self, target: Pose | tuple[float, ...], speed: float, accel: float) -> Pose:
        joints = not isinstance(target, Pose)
        if not isinstance(target, Pose):
            if len(target) != 3 or not all(math.isfinite(q) for q in target):
                raise MoveRefused("bad_target", f"expected 3 finite joint values (x, y, z), got {list(target)}")
            p = self._pose   # a gantry's tool does not turn: joint moves keep its orientation
            target = Pose(target[0], target[1], target[2], p.rx, p.ry, p.rz)
        if not target.is_finite():
            raise MoveRefused("bad_target", f"target {target} is not finite")
        problem = self.reach_error(target)
        if problem is not None:
            raise MoveRefused("joint_limit" if joints else "unreachable", problem)
        if not (0 < speed <= self.max_speed and 0 < accel <= self.max_accel):
            raise MoveRefused("bad_speed", f"speed {speed:g} / accel {accel:g} outside (0, {self.max_speed:g}] "
                                           f"mm/s, (0, {self.max_accel:g}] mm/s^2")
        return target

    def _plan(self, target: Pose | tuple[float, ...], speed: float, accel: float, now: float) -> None:
        assert isinstance(target, Pose)   # `_check` made every target a pose
        self._motion = _StraightMotion(self._pose, target, speed, accel, now)

    def _advance(self, now: float) -> bool | None:
        if now < self._now:
            return None
        self._now = now
        motion = self._motion
        if motion is None:
            return None
        self._pose = motion.pose_at(now)
        if not motion.done(now):
            return None
        self._motion = None
        return not motion.stopping

    def _brake(self, now: float) -> None:
        if self._motion is not None and not self._motion.stopping:
            self._motion.stop(now)

    def _braking(self) -> bool:
        return self._motion is not None

    def tcp_pose(self) -> Pose:
        return self._pose

    def joint_positions(self) -> tuple[float, ...]:
        return (self._pose.x, self._pose.y, self._pose.z)

    # -- sim hooks ------------------------------------------------------------------------------
    def sim_set_pose(self, pose: Pose) -> None:
        """Put the tool at `pose` at once (a test's starting point); any move is dropped."""
        self.stop()
        self._motion = None
        self._waiting = None
        self._pose = pose
