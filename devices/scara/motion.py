"""The SCARA's motion model: trapezoidal ramps along a joint or straight-line path.

One model, two drivers: the simulated ClearCore (`devices.scara.sim_controller`) advances it in
real time on its own thread, the stepped simulator (`devices.scara.sim_robot`) on the station clock.
The ramps are the ones the paper's firmware gets from the AccelStepper library (seed 000, section
2.5): accelerate at a constant rate to the cruise speed, cruise, decelerate at the same rate; a stop
decelerates at that rate from wherever the move is, so a stop never overshoots the target.

Every move is a path ``u -> joints`` for u in [0, 1] and one ramp in u (the trapezoid and braking
profiles of `devices.motion`, shared with the simulated UR). A joint move is a straight
line in joint space whose ramp is scaled so that no axis exceeds its speed or acceleration (all
axes start and finish together); a linear move follows the straight tool line through the inverse
kinematics in the elbow it starts in. Targets are rounded to whole motor counts, as a step/direction
servo holds them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Literal

from algo.geometry import Pose
from devices.base import MoveRefused
from devices.motion import Braking, Trapezoid
from devices.scara.kinematics import ScaraKinematics, UnreachableError, wrap_angle

MoveResult = Literal["idle", "running", "done", "stopped", "faulted"]


# Rates beyond these are no SCARA's: a value this large is a unit mistake (mm/s for rad/s, m for mm),
# so it is refused rather than silently capped at the axis limits.
MAX_JOINT_SPEED = 100.0        # rad/s
MAX_JOINT_ACCEL = 10_000.0     # rad/s^2
MAX_LINEAR_SPEED = 10_000.0    # mm/s
MAX_LINEAR_ACCEL = 1_000_000.0  # mm/s^2


def check_rates(speed: float, accel: float, *, linear: bool) -> None:
    """Refuse (code ``bad_speed``) a speed or acceleration that is not positive, finite and sane."""
    top_v, top_a = (MAX_LINEAR_SPEED, MAX_LINEAR_ACCEL) if linear else (MAX_JOINT_SPEED, MAX_JOINT_ACCEL)
    unit = "mm/s" if linear else "rad/s"
    for value, top, what in ((speed, top_v, f"speed ({unit})"), (accel, top_a, f"acceleration ({unit}^2)")):
        if not (math.isfinite(value) and 0 < value <= top):
            raise MoveRefused("bad_speed", f"{what} must be a positive number up to {top:g}, got {value!r}")


def check_joint_target(kin: ScaraKinematics, joints: Sequence[float]) -> None:
    """Refuse a joint target with code ``bad_target`` or ``joint_limit``."""
    problem = kin.joints_problem(joints)
    if problem is not None:
        raise MoveRefused(*problem)


def check_linear_target(kin: ScaraKinematics, start: Sequence[float], pose: Pose) -> list[tuple[float, ...]]:
    """The joint samples of the straight line from `start` to `pose`; refuses with ``bad_target``
    (not finite) or ``unreachable`` (the pose or a point on the way)."""
    try:
        return kin.linear_path(start, pose)
    except UnreachableError as exc:
        raise MoveRefused("bad_target" if exc.reason == "not_finite" else "unreachable", str(exc)) from None


class _JointPath:
    def __init__(self, start: Sequence[float], end: Sequence[float]) -> None:
        self.start = tuple(start)
        self.end = tuple(end)

    def at(self, u: float) -> tuple[float, ...]:
        if u >= 1.0:
            return self.end
        return tuple(a + u * (b - a) for a, b in zip(self.start, self.end))


class _LinearPath:
    """Straight tool line; joints from the inverse kinematics, falling back on the planned samples."""

    def __init__(self, kin: ScaraKinematics, start: Sequence[float], pose: Pose,
                 samples: list[tuple[float, ...]], end: Sequence[float]) -> None:
        self.kin = kin
        self.p0 = kin.forward(start)
        self.pose = pose
        self.elbow = kin.elbow_of(start)
        self.samples = samples
        self.end = tuple(end)
        self.dyaw = wrap_angle(pose.rz - self.p0.rz) if kin.config.has_wrist else 0.0

    def at(self, u: float) -> tuple[float, ...]:
        if u >= 1.0:
            return self.end
        p0, p1 = self.p0, self.pose
        point = Pose(p0.x + u * (p1.x - p0.x), p0.y + u * (p1.y - p0.y), p0.z + u * (p1.z - p0.z),
                     0.0, 0.0, p0.rz + u * self.dyaw)
        index = min(len(self.samples) - 1, int(u * (len(self.samples) - 1)))
        try:
            return self.kin.inverse(point, self.elbow, near=self.samples[index])
        except UnreachableError:
            # Planning checked the line every millimetre; between two samples a point can only
            # graze a boundary by round-off, so the nearest checked sample is the honest answer.
            return self.samples[index]


class ScaraMotion:
    """Where the arm is and where it is going; advanced by `advance(now)` from its driver."""

    def __init__(self, kin: ScaraKinematics, joints: Sequence[float] | None = None) -> None:
        self.kin = kin
        self.joints: tuple[float, ...] = tuple(joints) if joints is not None else kin.home_joints()
        self.result: MoveResult = "idle"
        self.stopping = False
        self._path: _JointPath | _LinearPath | None = None
        self._ramp: Trapezoid | Braking | None = None
        self._rate_a = 1.0

    @property
    def moving(self) -> bool:
        return self._ramp is not None

    # -- planning -----------------------------------------------------------------------------------
    def plan_joints(self, target: Sequence[float], speed: float, accel: float, now: float) -> None:
        """Start a joint move. `speed` (rad/s) and `accel` (rad/s^2) cap the revolute joints, each
        also capped by its own limits; the lead-screw axis runs within its own limits only (a speed in
        rad/s means nothing in mm/s)."""
        self._refuse_if_moving()
        check_rates(speed, accel, linear=False)
        check_joint_target(self.kin, target)
        self._plan_joints(target, speed, accel, now)

    def plan_home(self, now: float) -> None:
        """Drive every motor to count 0 (the home joints) at the axes' own limits."""
        self._refuse_if_moving()
        self._plan_joints(self.kin.home_joints(), math.inf, math.inf, now)

    def _plan_joints(self, target: Sequence[float], speed: float, accel: float, now: float) -> None:
        end = self.kin.quantized(target)
        start = self.joints
        rate_v, rate_a = math.inf, math.inf
        for axis, a, b in zip(self.kin.config.axes, start, end):
            d = abs(b - a)
            if d > 0.0:
                v = min(speed, axis.max_speed) if axis.revolute else axis.max_speed
                a_max = min(accel, axis.max_accel) if axis.revolute else axis.max_accel
                rate_v = min(rate_v, v / d)
                rate_a = min(rate_a, a_max / d)
        self._begin(_JointPath(start, end), rate_v, rate_a, now)

    def plan_linear(self, pose: Pose, speed: float, accel: float, now: float) -> None:
        """Start a straight tool line at `speed` mm/s and `accel` mm/s^2 (capped so that no joint
        exceeds its limits along the line)."""
        self._refuse_if_moving()
        check_rates(speed, accel, linear=True)
        samples = check_linear_target(self.kin, self.joints, pose)
        end = self.kin.quantized(samples[-1])
        samples[-1] = end
        length = self.kin.forward(self.joints).distance_to(pose)
        rate_v = speed / length if length > 0 else math.inf
        rate_a = accel / length if length > 0 else math.inf
        # Joint rates along the line: dq/du from the samples (the curvature term of the joint
        # acceleration is left out; the margin around the singularity keeps it small).
        du = 1.0 / (len(samples) - 1)
        for i, axis in enumerate(self.kin.config.axes):
            slope = max(abs(b[i] - a[i]) for a, b in itertools.pairwise(samples)) / du
            if slope > 0.0:
                rate_v = min(rate_v, axis.max_speed / slope)
                rate_a = min(rate_a, axis.max_accel / slope)
        self._begin(_LinearPath(self.kin, self.joints, pose, samples, end), rate_v, rate_a, now)

    def _begin(self, path: _JointPath | _LinearPath, rate_v: float, rate_a: float, now: float) -> None:
        self.stopping = False
        self._path = path
        # Nothing to travel (infinite rate): a ramp of length 0 ends at the next `advance`.
        travel = math.isfinite(rate_v)
        self._ramp = Trapezoid.plan(1.0 if travel else 0.0, rate_v if travel else 1.0,
                                    rate_a if travel else 1.0, now)
        self._rate_a = rate_a if travel else 1.0
        self.result = "running"

    def _refuse_if_moving(self) -> None:
        if self._ramp is not None:
            raise MoveRefused("busy", "a move is still running (stop it or wait for it to finish)")

    # -- running ------------------------------------------------------------------------------------
    def advance(self, now: float) -> bool:
        """Move to time `now`; True when a move ended in this call."""
        if self._ramp is None or self._path is None:
            return False
        u, _ = self._ramp.at(now)
        if now >= self._ramp.end:
            self.joints = self._path.at(u) if self.stopping else self._path.end
            self.result = "stopped" if self.stopping else "done"
            self._path, self._ramp, self.stopping = None, None, False
            return True
        self.joints = self._path.at(u)
        return False

    def progress(self, now: float) -> float:
        if self._ramp is None:
            return 1.0 if self.result == "done" else 0.0
        return self._ramp.at(now)[0]

    def time_left(self, now: float) -> float:
        return 0.0 if self._ramp is None else max(0.0, self._ramp.end - now)

    def stop(self, now: float) -> None:
        """Decelerate to rest along the path; the move then ends with result ``stopped``."""
        if self._ramp is None:
            return
        self.advance(now)
        if self._ramp is None:
            return
        u, v = self._ramp.at(now)
        # Decelerate at the move's own rate: the planned ramp stops within the path at that rate,
        # so braking from any point of it stops short of the target (Braking also clamps there).
        self._ramp = Braking(now, u, v, self._rate_a, 1.0)
        self.stopping = True

    def halt(self) -> None:
        """Stop dead where the arm is (a servo fault disables the drives): result ``faulted``."""
        if self._ramp is not None:
            self.result = "faulted"
        self._path, self._ramp, self.stopping = None, None, False

