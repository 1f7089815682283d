"""Kinematics of the sorting line's arms: three joints and a parallelogram that keeps the cup level.

Paper 002, section III: "The robot arms use parallelogram mechanisms to keep the end-effector always
parallel to the horizontal during the robot motion", three stepper-driven joints, a vacuum cup. The
master and the three slaves are the same design (the paper's Table 1 gives one specification), so one
`ArmGeometry` serves them all. The joints, as on desktop arms of this build (uArm, Dobot):

- ``q1``: base yaw about z, 0 along the base frame's +x;
- ``q2``: the lower arm's angle from the vertical, positive leaning forward;
- ``q3``: the upper arm's angle below the horizontal, positive pointing down. The parallelogram makes
  it an absolute angle (the upper arm's motor sits on the base), which is also what the slave's
  Arduino is sent on the wire (FC16, degrees x 100).

The cup hangs from the wrist: ``tool_offset_mm`` forward and ``tool_drop_mm`` down, always level, so
the tool position is (all in mm, the base frame, z up)::

    r = l2 sin q2 + l3 cos q3 + tool_offset          x = r cos q1,  y = r sin q1
    z = base_height + l2 cos q2 - l3 sin q3 - tool_drop

and the inverse is closed form: q1 from atan2, then the two-link triangle of the shoulder, the elbow
and the wrist (law of cosines), elbow up. The cup is round and cannot tilt: a pose's rx and ry must be
0 and its rz is not a joint (it is ignored, and `forward` reports 0).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from algo.geometry import Pose
from devices.params import Params

JOINTS = 3


class ReachError(ValueError):
    """A target the arm cannot reach; the message says why (a person reads it)."""


@dataclass(frozen=True, slots=True)
class ArmGeometry:
    """Link lengths and joint limits of one parallelogram arm (mm, degrees in the config)."""

    base_height_mm: float = 138.0      # shoulder axis above the base plate
    lower_arm_mm: float = 135.0        # l2: shoulder to elbow
    upper_arm_mm: float = 147.0        # l3: elbow to wrist
    tool_offset_mm: float = 60.0       # wrist to cup axis, horizontally
    tool_drop_mm: float = 70.0         # wrist to cup tip, downwards
    limits_deg: tuple[tuple[float, float], ...] = ((-135.0, 135.0), (-5.0, 85.0), (-10.0, 95.0))
    # q3 - q2: how far the two arms may fold against each other before the parallelogram's links collide.
    fold_limits_deg: tuple[float, float] = (-80.0, 80.0)
    min_radius_mm: float = 90.0        # the cup may not come closer to the base axis than this

    def __post_init__(self) -> None:
        for name in ("lower_arm_mm", "upper_arm_mm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive")
        if len(self.limits_deg) != JOINTS:
            raise ValueError(f"an arm has {JOINTS} joints, got {len(self.limits_deg)} limits")
        for i, (lo, hi) in enumerate(self.limits_deg, start=1):
            if not lo < hi:
                raise ValueError(f"joint {i} limits must be [low, high] with low < high")

    @classmethod
    def from_params(cls, params: Params) -> ArmGeometry:
        """Read an arm table (every key optional; the defaults are a desktop arm of the paper's build)::

            base_height_mm = 138.0
            lower_arm_mm = 135.0
            upper_arm_mm = 147.0
            tool_offset_mm = 60.0
            tool_drop_mm = 70.0
            limits_deg = [[-135, 135], [-5, 85], [-10, 95]]
            fold_limits_deg = [-80, 80]
            min_radius_mm = 90.0
        """
        d = cls()
        limits_raw = params.raw("limits_deg", [list(pair) for pair in d.limits_deg])
        if (not isinstance(limits_raw, list) or len(limits_raw) != JOINTS
                or not all(isinstance(p, list) and len(p) == 2 for p in limits_raw)):
            raise params.error("limits_deg", f"expected {JOINTS} pairs [low, high] in degrees")
        limits: list[tuple[float, float]] = []
        for i, (lo, hi) in enumerate(limits_raw, start=1):
            if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (lo, hi)) or not lo < hi:
                raise params.error("limits_deg", f"joint {i}: expected [low, high] with low < high, got {[lo, hi]}")
            limits.append((float(lo), float(hi)))
        fold = params.get_floats("fold_limits_deg", list(d.fold_limits_deg), length=2)
        if not fold[0] < fold[1]:
            raise params.error("fold_limits_deg", f"expected [low, high] with low < high, got {fold}")
        geometry = cls(
            base_height_mm=params.get_float("base_height_mm", d.base_height_mm),
            lower_arm_mm=params.get_float("lower_arm_mm", d.lower_arm_mm, positive=True),
            upper_arm_mm=params.get_float("upper_arm_mm", d.upper_arm_mm, positive=True),
            tool_offset_mm=params.get_float("tool_offset_mm", d.tool_offset_mm, min=0.0),
            tool_drop_mm=params.get_float("tool_drop_mm", d.tool_drop_mm),
            limits_deg=tuple(limits),
            fold_limits_deg=(fold[0], fold[1]),
            min_radius_mm=params.get_float("min_radius_mm", d.min_radius_mm, min=0.0),
        )
        params.finish()
        return geometry


class ParallelArmKinematics:
    """Forward and inverse kinematics of one `ArmGeometry` (joint angles in rad, positions in mm)."""

    def __init__(self, geometry: ArmGeometry | None = None) -> None:
        self.geometry = geometry or ArmGeometry()
        g = self.geometry
        self._limits = tuple((math.radians(lo), math.radians(hi)) for lo, hi in g.limits_deg)
        self._fold = (math.radians(g.fold_limits_deg[0]), math.radians(g.fold_limits_deg[1]))

    @property
    def joint_count(self) -> int:
        return JOINTS

    def joint_limits(self) -> tuple[tuple[float, float], ...]:
        return self._limits

    def forward(self, q: Sequence[float]) -> Pose:
        """The cup tip for joint angles `q` (rad). Orientation is level: rx = ry = rz = 0."""
        g = self.geometry
        q1, q2, q3 = (float(v) for v in q)
        r = g.lower_arm_mm * math.sin(q2) + g.upper_arm_mm * math.cos(q3) + g.tool_offset_mm
        z = g.base_height_mm + g.lower_arm_mm * math.cos(q2) - g.upper_arm_mm * math.sin(q3) - g.tool_drop_mm
        return Pose(r * math.cos(q1), r * math.sin(q1), z)

    def joints_error(self, q: Sequence[float]) -> str | None:
        """Why joint angles `q` (rad) are not allowed, or None."""
        if len(q) != JOINTS:
            return f"{len(q)} joint values for an arm with {JOINTS} joints"
        if not all(math.isfinite(v) for v in q):
            return f"joint values {list(q)} are not finite"
        for i, (value, (lo, hi)) in enumerate(zip(q, self._limits), start=1):
            if not lo - 1e-9 <= value <= hi + 1e-9:
                return (f"joint {i} would be {math.degrees(value):.1f} deg, outside its limits "
                        f"[{math.degrees(lo):g}, {math.degrees(hi):g}] deg")
        fold = q[2] - q[1]
        if not self._fold[0] - 1e-9 <= fold <= self._fold[1] + 1e-9:
            return (f"the arms would fold to {math.degrees(fold):.1f} deg (q3 - q2), outside "
                    f"[{self.geometry.fold_limits_deg[0]:g}, {self.geometry.fold_limits_deg[1]:g}] deg")
        return None

    def inverse(self, pose: Pose) -> tuple[float, float, float]:
        """Joint angles (rad) that put the cup tip at `pose`; `ReachError` says why there are none."""
        g = self.geometry
        if not pose.is_finite():
            raise ReachError(f"target {pose} is not finite")
        if abs(pose.rx) > 1e-6 or abs(pose.ry) > 1e-6:
            raise ReachError(f"target {pose}: the cup is kept level by the parallelogram and cannot tilt "
                             "(rx and ry must be 0)")
        r = math.hypot(pose.x, pose.y)
        if r < g.min_radius_mm:
            raise ReachError(f"target {pose} is {r:.1f} mm from the base axis, closer than {g.min_radius_mm:g} mm")
        q1 = math.atan2(pose.y, pose.x)
        # The wrist, in the arm's vertical plane, relative to the shoulder axis.
        rho = r - g.tool_offset_mm
        zeta = pose.z + g.tool_drop_mm - g.base_height_mm
        reach = math.hypot(rho, zeta)
        l2, l3 = g.lower_arm_mm, g.upper_arm_mm
        if reach > l2 + l3 - 1e-9:
            raise ReachError(f"target {pose} is beyond the arm's reach: the wrist would be {reach:.1f} mm from "
                             f"the shoulder, at most {l2 + l3:g}")
        if reach < abs(l2 - l3) + 1e-9:
            raise ReachError(f"target {pose} is too close to the shoulder ({reach:.1f} mm, at least "
                             f"{abs(l2 - l3):g})")
        # Law of cosines in the shoulder-elbow-wrist triangle; elbow up (the lower arm nearer the vertical).
        psi = math.atan2(rho, zeta)
        alpha = math.acos(max(-1.0, min(1.0, (l2 * l2 + reach * reach - l3 * l3) / (2.0 * l2 * reach))))
        q2 = psi - alpha
        q3 = math.atan2(-(zeta - l2 * math.cos(q2)), rho - l2 * math.sin(q2))
        q = (q1, q2, q3)
        problem = self.joints_error(q)
        if problem is not None:
            raise ReachError(f"target {pose}: {problem}")
        return q

    def reach_error(self, pose: Pose) -> str | None:
        try:
            self.inverse(pose)
        except ReachError as exc:
            return str(exc)
        return None
