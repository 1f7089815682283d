"""Trapezoidal motion profiles for simulated arms, evaluated as a function of station time.

A move is a geometric path (joints or tool pose, parametrised by its length ``s``) and a speed
profile ``s(t)``. The profile is the classic trapezoid a robot controller plans for a point-to-point
move (URScript ``movej`` / ``movel``, UR Script Manual "Motion"): accelerate at ``accel`` up to
``speed``, cruise, decelerate at ``accel`` to rest at the target; a path too short to reach
``speed`` gives a triangle with peak speed ``sqrt(accel * length)``. A stop replaces the rest of the
profile by a deceleration along the same path, so the arm stays on its path while it brakes.

Joint moves are synchronised: every joint follows one profile planned for the joint that moves
furthest, so all joints start and arrive together (as ``movej`` does). Linear moves interpolate the
tool position on a straight line and the orientation by the shortest rotation (slerp).

Nothing here reads a clock: callers pass the station time in, so a simulator that steps a
`devices.base.Clock` is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from algo.geometry import Pose, matrix_to_rotvec, rotvec_to_matrix


@dataclass(frozen=True, slots=True)
class Trapezoid:
    """Rest-to-rest speed profile over a path of `length` (path units), starting at `start` (s)."""

    start: float
    length: float
    accel: float
    peak: float        # highest speed reached: the commanded speed, or less on a short path
    t_ramp: float      # time to accelerate to `peak` (and to decelerate from it)
    t_cruise: float

    @classmethod
    def plan(cls, length: float, speed: float, accel: float, start: float) -> Trapezoid:
        if not (speed > 0 and accel > 0 and math.isfinite(speed) and math.isfinite(accel)):
            raise ValueError(f"speed and acceleration must be positive, got {speed!r}, {accel!r}")
        length = max(0.0, float(length))
        if length == 0.0:
            return cls(start, 0.0, accel, 0.0, 0.0, 0.0)
        # Distance to reach `speed` and stop again is speed^2 / accel; shorter paths never cruise.
        if speed * speed / accel >= length:
            peak = math.sqrt(accel * length)
            return cls(start, length, accel, peak, peak / accel, 0.0)
        t_ramp = speed / accel
        return cls(start, length, accel, speed, t_ramp, (length - speed * t_ramp) / speed)

    @property
    def duration(self) -> float:
        return 2.0 * self.t_ramp + self.t_cruise

    @property
    def end(self) -> float:
        return self.start + self.duration

    def at(self, t: float) -> tuple[float, float]:
        """(distance along the path, speed) at time `t`; clamped to rest before start and after end."""
        tau = t - self.start
        if tau <= 0.0 or self.length == 0.0:
            return 0.0, 0.0
        a, v, tr = self.accel, self.peak, self.t_ramp
        if tau < tr:
            return 0.5 * a * tau * tau, a * tau
        ramp = 0.5 * a * tr * tr
        if tau < tr + self.t_cruise:
            return ramp + v * (tau - tr), v
        tau_dec = tau - tr - self.t_cruise
        if tau_dec < tr:
            return ramp + v * self.t_cruise + v * tau_dec - 0.5 * a * tau_dec * tau_dec, v - a * tau_dec
        return self.length, 0.0


@dataclass(frozen=True, slots=True)
class Braking:
    """Deceleration to rest from (`s0`, `v0`) at `decel`, never past `limit` (the path's end)."""

    start: float
    s0: float
    v0: float
    decel: float
    limit: float

    @property
    def end(self) -> float:
        return self.start + (self.v0 / self.decel if self.v0 > 0 else 0.0)

    def at(self, t: float) -> tuple[float, float]:
        stopped = t >= self.end
        tau = min(max(0.0, t - self.start), self.end - self.start)
        s = self.s0 + self.v0 * tau - 0.5 * self.decel * tau * tau
        v = 0.0 if stopped else self.v0 - self.decel * tau
        if s >= self.limit:
            return self.limit, 0.0
        return s, max(0.0, v)


Profile = Trapezoid | Braking


class PathMotion:
    """A path and its speed profile; subclasses map a distance along the path to a position."""

    def __init__(self, length: float, speed: float, accel: float, start: float) -> None:
        self.length = float(length)
        self.speed = float(speed)
        self.accel = float(accel)
        self.profile: Profile = Trapezoid.plan(self.length, speed, accel, start)
        self.stopping = False

    @property
    def end(self) -> float:
        """Station time at which the arm comes to rest (at the target unless stopped)."""
        return self.profile.end

    def done(self, t: float) -> bool:
        return t >= self.profile.end

    def fraction(self, t: float) -> float:
        """0..1 along the path at time `t`."""
        if self.length == 0.0:
            return 1.0 if not self.stopping else 0.0
        s, _ = self.profile.at(t)
        return min(1.0, max(0.0, s / self.length))

    def path_speed(self, t: float) -> float:
        """Speed along the path in path units per second."""
        return self.profile.at(t)[1]

    def reached_target(self, t: float) -> bool:
        return self.done(t) and self.fraction(t) >= 1.0 - 1e-12

    def stop(self, t: float, decel: float | None = None) -> None:
        """Brake along the path from where the arm is at `t`, at `decel` (default: the move's accel)."""
        s, v = self.profile.at(t)
        rate = self.accel if decel is None or not decel > 0 else float(decel)
        self.profile = Braking(t, s, v, rate, self.length)
        self.stopping = True


class JointMotion(PathMotion):
    """A synchronised joint move (``movej``): the joint that moves furthest sets the timing.

    Path units are the joints' own units (rad), so `speed` and `accel` are the leading joint's.
    """

    def __init__(self, start_q: Sequence[float], target_q: Sequence[float], speed: float, accel: float,
                 start: float) -> None:
        self.start_q = np.asarray(start_q, dtype=float)
        self.target_q = np.asarray(target_q, dtype=float)
        delta = self.target_q - self.start_q
        super().__init__(float(np.max(np.abs(delta))) if delta.size else 0.0, speed, accel, start)

    def joints_at(self, t: float) -> np.ndarray:
        u = self.fraction(t)
        if u >= 1.0:
            return self.target_q.copy()
        return self.start_q + (self.target_q - self.start_q) * u


class LinearMotion(PathMotion):
    """A straight tool move (``movel``) in mm: position on a line, orientation by slerp.

    The path length is the translation in mm, or for a move that mostly turns the tool, the
    rotation angle times `orientation_radius_mm` (the tool tip's arc at that radius), whichever is
    longer, so a pure reorientation still takes time at the commanded speed.
    """

    def __init__(self, start_pose: Pose, target_pose: Pose, speed: float, accel: float, start: float,
                 *, orientation_radius_mm: float = 100.0) -> None:
        self.path = LinearPath(start_pose, target_pose)
        length = max(self.path.distance, self.path.angle * orientation_radius_mm)
        super().__init__(length, speed, accel, start)

    @property
    def target(self) -> Pose:
        return self.path.end

    def pose_at(self, t: float) -> Pose:
        return self.path.at(self.fraction(t))

    def tool_speed(self, t: float) -> float:
        """Speed of the tool point in mm/s."""
        if self.length == 0.0:
            return 0.0
        return self.path_speed(t) * self.path.distance / self.length


class LinearPath:
    """The straight line between two tool poses, as a function of the fraction 0..1 along it."""

    def __init__(self, start: Pose, end: Pose) -> None:
        self.start = start
        self.end = end
        self._p0 = start.position()
        self._p1 = end.position()
        self._r0 = start.rotation_matrix()
        r1 = end.rotation_matrix()
        self._turn = np.asarray(matrix_to_rotvec(self._r0.T @ r1), dtype=float)  # in the start frame
        self.distance = float(np.linalg.norm(self._p1 - self._p0))
        self.angle = float(np.linalg.norm(self._turn))

    def at(self, u: float) -> Pose:
        if u <= 0.0:
            return self.start
        if u >= 1.0:
            return self.end
        p = self._p0 + (self._p1 - self._p0) * u
        r = self._r0 @ rotvec_to_matrix(tuple(float(v) for v in self._turn * u))
        return Pose(float(p[0]), float(p[1]), float(p[2]), *matrix_to_rotvec(r))

    def samples(self, count: int) -> list[Pose]:
        """`count` + 1 poses from start to end, evenly spaced along the path."""
        return [self.at(i / count) for i in range(count + 1)]
