"""Kinematics of the RPR SCARA of the PCB-repair paper (seed 000, section 2.2), in closed form.

Joint order is the usual SCARA one: ``(t1, t2, d3)`` or ``(t1, t2, d3, wrist)`` with a wrist:
shoulder and elbow in rad, the lead-screw axis in mm, the wrist in rad. From the paper's DH table
(Table 3, equations 2-4; the paper's equation 2 prints ``cos(t2)`` where the DH product gives
``cos(t1 + t2)``):

    x = l1 cos t1 + l2 cos(t1 + t2)
    y = l1 sin t1 + l2 sin(t1 + t2)
    z = d3
    yaw = t1 + t2 (+ wrist)

The paper solves the inverse numerically (MATLAB ``fsolve``); the planar two-link arm has the
closed form used here (law of cosines for t2, then t1 from the two atan2 angles), which is exact,
needs no starting guess and picks the elbow explicitly. ``bench/scara_ik.py`` compares the two.

A pose is ``Pose(x, y, z, 0, 0, yaw)`` in mm and rad. Without a wrist the tool yaw is not free: the
requested yaw is ignored and the reached yaw is ``t1 + t2``. Any tilt (rx, ry) is unreachable.

Configuration (`ScaraConfig`) comes from the station file; the motor side of each joint (the 5:1
HTD belt of section 2.1, the lead screw of the Z axis, the servo's counts per revolution) is part of
it, because the controller is commanded in motor counts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

from algo.geometry import Pose
from devices.params import Params

Elbow = Literal["right", "left"]
ElbowChoice = Literal["right", "left", "nearest"]
UnreachableReason = Literal["too_far", "too_close", "singularity", "joint_limit", "tilt", "not_finite"]
JointProblem = Literal["bad_target", "joint_limit"]

_TAU = 2.0 * math.pi
_TILT_TOLERANCE = 1e-9     # rad: a SCARA tool axis is vertical; only round-off is accepted as "no tilt"
_REACH_TOLERANCE = 1e-9    # mm: a target this far beyond the boundary still counts as on it
_ANGLE_TOLERANCE = 1e-12   # rad: round-off allowed at the singularity margin


class UnreachableError(ValueError):
    """No joint solution reaches a target; `reason` says why (a word), `str()` says it to a person.

    Reasons: ``too_far`` (beyond l1 + l2), ``too_close`` (inside |l1 - l2|), ``singularity`` (inside
    the keep-out margin around the straight-arm or folded-arm singularity), ``joint_limit`` (a
    solution exists but a joint would leave its limits), ``tilt`` (rx or ry not zero),
    ``not_finite`` (a NaN or infinite coordinate).
    """

    def __init__(self, reason: UnreachableReason, message: str) -> None:
        super().__init__(message)
        self.reason: UnreachableReason = reason


@dataclass(frozen=True, slots=True)
class AxisConfig:
    """One joint with its motor: limits, zero offset, scaling to motor counts and speed limits.

    `offset` is the joint value at motor count zero, i.e. where homing leaves the joint (the paper,
    section 2.4: joint offsets chosen away from the singularity). `steps_per_unit` is motor counts
    per rad (revolute) or per mm (lead screw).
    """

    name: str
    low: float
    high: float
    offset: float
    steps_per_unit: float
    max_speed: float        # joint units per s
    max_accel: float        # joint units per s^2
    revolute: bool = True

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"axis {self.name}: low limit {self.low:g} must be below high {self.high:g}")
        if not (self.steps_per_unit > 0 and self.max_speed > 0 and self.max_accel > 0):
            raise ValueError(f"axis {self.name}: steps_per_unit, max_speed and max_accel must be positive")

    def within(self, value: float, slack: float = 1e-12) -> bool:
        return self.low - slack <= value <= self.high + slack

    def to_counts(self, value: float) -> float:
        """Motor counts for a joint value (not rounded)."""
        return (value - self.offset) * self.steps_per_unit

    def from_counts(self, counts: float) -> float:
        return self.offset + counts / self.steps_per_unit

    def quantized(self, value: float) -> float:
        """The joint value the motor can actually hold: the nearest whole motor count."""
        return self.from_counts(round(self.to_counts(value)))


def _default_axes() -> tuple[AxisConfig, ...]:
    return ScaraConfig.make_axes(belt_ratio=5.0, counts_per_rev=6400, lead_mm=8.0, wrist=False)


@dataclass(frozen=True, slots=True)
class ScaraConfig:
    """Geometry and motors of one SCARA.

    The paper gives no link lengths; the defaults (250 + 220 mm) reach its trial targets, e.g.
    (270, 370) mm at r = 458 mm (Table 4). `singularity_margin` (rad) keeps |t2| and pi - |t2| at
    least that far from zero, where the arm is stretched or folded and the Jacobian loses rank.
    `belt_ratio` is motor turns per joint turn (5:1 HTD belt, section 2.1), `lead_mm` the lead
    screw's travel per motor turn, `counts_per_rev` the ClearPath input resolution (set in
    ClearPath-MSP).
    """

    l1: float = 250.0
    l2: float = 220.0
    singularity_margin: float = 0.05
    elbow: Elbow = "right"
    belt_ratio: float = 5.0
    lead_mm: float = 8.0
    counts_per_rev: int = 6400
    axes: tuple[AxisConfig, ...] = field(default_factory=_default_axes)

    def __post_init__(self) -> None:
        if not (self.l1 > 0 and self.l2 > 0):
            raise ValueError("link lengths l1 and l2 must be positive")
        if not 0 <= self.singularity_margin < math.pi / 2:
            raise ValueError("singularity_margin must be in [0, pi/2) rad")
        if len(self.axes) not in (3, 4):
            raise ValueError(f"a SCARA has 3 or 4 axes (t1, t2, d3[, wrist]), got {len(self.axes)}")

    @property
    def has_wrist(self) -> bool:
        return len(self.axes) == 4

    @staticmethod
    def make_axes(*, belt_ratio: float, counts_per_rev: int, lead_mm: float, wrist: bool,
                  overrides: dict[str, dict[str, float]] | None = None) -> tuple[AxisConfig, ...]:
        """Axes with the default limits and speeds, scaled for the given drive train."""
        revolute_spu = counts_per_rev * belt_ratio / _TAU
        defaults: dict[str, dict[str, float]] = {
            # Limits keep the cable bundle and the folded arm clear; speeds are modest for the
            # 5:1 belt and the camera on the end effector (section 2.5: ramps against flexure).
            "t1": dict(low=-2.8, high=2.8, offset=0.0, max_speed=2.0, max_accel=8.0),
            "t2": dict(low=-2.6, high=2.6, offset=math.pi / 2, max_speed=3.0, max_accel=12.0),
            "d3": dict(low=0.0, high=200.0, offset=0.0, max_speed=100.0, max_accel=500.0),
            "wrist": dict(low=-math.pi, high=math.pi, offset=0.0, max_speed=6.0, max_accel=30.0),
        }
        names = ["t1", "t2", "d3", *(["wrist"] if wrist else [])]
        axes = []
        for name in names:
            values = {**defaults[name], **((overrides or {}).get(name, {}))}
            axes.append(AxisConfig(
                name=name,
                steps_per_unit=(counts_per_rev / lead_mm) if name == "d3" else revolute_spu,
                revolute=name != "d3", **values))
        return tuple(axes)

    @classmethod
    def from_params(cls, params: Params) -> ScaraConfig:
        """Read a ``kinematics`` table; every key is optional. Call `params.finish()` afterwards.

        Keys: ``l1``, ``l2`` (mm), ``singularity_margin`` (rad), ``elbow`` ("right"/"left"),
        ``belt_ratio``, ``lead_mm``, ``counts_per_rev``, ``wrist`` (bool), and per axis a table
        ``t1``/``t2``/``d3``/``wrist_axis`` with ``low``, ``high``, ``offset``, ``max_speed``,
        ``max_accel`` (joint units).
        """
        base = cls()
        l1 = params.get_float("l1", base.l1, positive=True)
        l2 = params.get_float("l2", base.l2, positive=True)
        margin = params.get_float("singularity_margin", base.singularity_margin, min=0.0, max=1.5)
        elbow = params.get_str("elbow", base.elbow, choices=("right", "left"))
        belt_ratio = params.get_float("belt_ratio", base.belt_ratio, positive=True)
        lead_mm = params.get_float("lead_mm", base.lead_mm, positive=True)
        counts = params.get_int("counts_per_rev", base.counts_per_rev, min=1)
        wrist = params.get_bool("wrist", False)
        overrides: dict[str, dict[str, float]] = {}
        for name in ("t1", "t2", "d3", "wrist_axis"):
            if name not in params:
                continue
            if name == "wrist_axis" and not wrist:
                raise params.error(name, "a wrist axis is configured but wrist = false")
            table = params.table(name)
            values: dict[str, float] = {}
            for key in ("low", "high", "offset"):
                if key in table:
                    values[key] = table.get_float(key)
            for key in ("max_speed", "max_accel"):
                if key in table:
                    values[key] = table.get_float(key, positive=True)
            table.finish()
            overrides["wrist" if name == "wrist_axis" else name] = values
        try:
            axes = cls.make_axes(belt_ratio=belt_ratio, counts_per_rev=counts, lead_mm=lead_mm,
                                 wrist=wrist, overrides=overrides)
            return cls(l1=l1, l2=l2, singularity_margin=margin, elbow=elbow, belt_ratio=belt_ratio,
                       lead_mm=lead_mm, counts_per_rev=counts, axes=axes)
        except ValueError as exc:
            raise params.error(None, str(exc)) from None

    def with_axes(self, axes: Sequence[AxisConfig]) -> ScaraConfig:
        return replace(self, axes=tuple(axes))


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, _TAU)
    if a <= 0.0:
        a += _TAU
    return a - math.pi


class ScaraKinematics:
    """Forward and inverse kinematics of one configured SCARA. Pure functions of the config."""

    def __init__(self, config: ScaraConfig | None = None) -> None:
        self.config = config if config is not None else ScaraConfig()
        c = self.config
        self._axes = c.axes
        self.r_max = c.l1 + c.l2
        self.r_min = abs(c.l1 - c.l2)
        m = c.singularity_margin
        # The keep-out as radii: |t2| >= m and pi - |t2| >= m (law of cosines).
        self.r_usable_max = math.sqrt(c.l1 ** 2 + c.l2 ** 2 + 2 * c.l1 * c.l2 * math.cos(m))
        self.r_usable_min = math.sqrt(max(0.0, c.l1 ** 2 + c.l2 ** 2 - 2 * c.l1 * c.l2 * math.cos(m)))

    @property
    def joint_count(self) -> int:
        return len(self._axes)

    def joint_limits(self) -> tuple[tuple[float, float], ...]:
        return tuple((a.low, a.high) for a in self._axes)

    def home_joints(self) -> tuple[float, ...]:
        """Where homing leaves the arm: every motor at count zero."""
        return tuple(a.offset for a in self._axes)

    # -- forward ----------------------------------------------------------------------------------
    def forward(self, joints: Sequence[float]) -> Pose:
        """Tool pose for joint values (no limit check)."""
        c = self.config
        t1, t2, d3 = float(joints[0]), float(joints[1]), float(joints[2])
        t12 = t1 + t2
        x = c.l1 * math.cos(t1) + c.l2 * math.cos(t12)
        y = c.l1 * math.sin(t1) + c.l2 * math.sin(t12)
        yaw = t12 + (float(joints[3]) if c.has_wrist else 0.0)
        return Pose(x, y, d3, 0.0, 0.0, wrap_angle(yaw))

    def link_points(self, joints: Sequence[float]) -> tuple[tuple[float, float], tuple[float, float], float]:
        """Seen from above, where the elbow (end of the inner link) and the quill (end of the outer link)
        stand, and the tool's height (mm, base frame): what the arm's volumes are hung on."""
        c = self.config
        t1, t2 = float(joints[0]), float(joints[1])
        elbow = (c.l1 * math.cos(t1), c.l1 * math.sin(t1))
        quill = (elbow[0] + c.l2 * math.cos(t1 + t2), elbow[1] + c.l2 * math.sin(t1 + t2))
        return elbow, quill, float(joints[2])

    def elbow_of(self, joints: Sequence[float]) -> Elbow:
        """Which elbow a joint vector is in: right when t2 >= 0 (the elbow lies right of the line
        from the base to the tool, seen from above)."""
        return "right" if joints[1] >= 0.0 else "left"

    # -- inverse ----------------------------------------------------------------------------------
    def inverse(self, pose: Pose, elbow: ElbowChoice | None = None,
                near: Sequence[float] | None = None) -> tuple[float, ...]:
        """Joint values that put the tool at `pose`; raises `UnreachableError` with the reason.

        `elbow` is ``"right"``, ``"left"`` or ``"nearest"`` (whichever valid solution is closest to
        `near`, the current joints); default: the configured elbow. Revolute joints are taken
        modulo 2 pi into their limits, preferring the value nearest `near`.
        """
        c = self.config
        if not pose.is_finite():
            raise UnreachableError("not_finite", f"target {pose} has a coordinate that is not finite")
        if abs(pose.rx) > _TILT_TOLERANCE or abs(pose.ry) > _TILT_TOLERANCE:
            raise UnreachableError(
                "tilt", f"target {pose} is tilted (rx, ry = {pose.rx:.6g}, {pose.ry:.6g} rad): "
                "a SCARA tool only turns about the vertical axis")
        x, y = pose.x, pose.y
        r2 = x * x + y * y
        r = math.sqrt(r2)
        if r > self.r_max + _REACH_TOLERANCE:
            raise UnreachableError(
                "too_far", f"target ({x:.3f}, {y:.3f}) mm is {r:.3f} mm from the base, beyond the reach "
                f"of {self.r_max:.3f} mm (l1 + l2)")
        if r < self.r_min - _REACH_TOLERANCE:
            raise UnreachableError(
                "too_close", f"target ({x:.3f}, {y:.3f}) mm is {r:.3f} mm from the base, inside the "
                f"inner limit of {self.r_min:.3f} mm (|l1 - l2|)")
        c2 = max(-1.0, min(1.0, (r2 - c.l1 ** 2 - c.l2 ** 2) / (2.0 * c.l1 * c.l2)))
        t2_abs = math.acos(c2)
        # The margin is inclusive; `_ANGLE_TOLERANCE` absorbs the round-off of acos at its edge.
        m = c.singularity_margin - _ANGLE_TOLERANCE
        if t2_abs < m:
            raise UnreachableError(
                "singularity", f"target ({x:.3f}, {y:.3f}) mm at r = {r:.3f} mm needs the arm within "
                f"{c.singularity_margin:g} rad of straight (|t2| = {t2_abs:.4f} rad); usable reach is "
                f"{self.r_usable_max:.3f} mm")
        if math.pi - t2_abs < m:
            raise UnreachableError(
                "singularity", f"target ({x:.3f}, {y:.3f}) mm at r = {r:.3f} mm needs the arm within "
                f"{c.singularity_margin:g} rad of fully folded; usable inner limit is "
                f"{self.r_usable_min:.3f} mm")
        choice = elbow if elbow is not None else c.elbow
        order: list[Elbow]
        if choice == "nearest":
            order = ["right", "left"]
        else:
            order = [choice]
        solutions: list[tuple[float, ...]] = []
        errors: list[UnreachableError] = []
        for side in order:
            try:
                solutions.append(self._solve(pose, r, t2_abs if side == "right" else -t2_abs, near))
            except UnreachableError as exc:
                errors.append(exc)
        if not solutions:
            raise errors[0] if len(errors) == 1 else UnreachableError(
                "joint_limit", "both elbows leave the joint limits: " + "; ".join(str(e) for e in errors))
        if len(solutions) == 1 or near is None:
            return solutions[0]
        return min(solutions, key=lambda q: self._distance(q, near))

    def _solve(self, pose: Pose, r: float, t2: float, near: Sequence[float] | None) -> tuple[float, ...]:
        c = self.config
        side = "right" if t2 >= 0 else "left"
        # t1 = direction to the target minus the angle the forearm adds at the shoulder.
        t1 = math.atan2(pose.y, pose.x) - math.atan2(c.l2 * math.sin(t2), c.l1 + c.l2 * math.cos(t2))
        a1, a2, a3 = self._axes[0], self._axes[1], self._axes[2]
        t1v = self._fit(a1, t1, near[0] if near is not None else None)
        if t1v is None:
            raise UnreachableError(
                "joint_limit", f"elbow {side}: t1 = {wrap_angle(t1):.4f} rad is outside its limits "
                f"[{a1.low:g}, {a1.high:g}] rad")
        if not a2.within(t2):
            raise UnreachableError(
                "joint_limit", f"elbow {side}: t2 = {t2:.4f} rad is outside its limits "
                f"[{a2.low:g}, {a2.high:g}] rad")
        if not a3.within(pose.z):
            raise UnreachableError(
                "joint_limit", f"z = {pose.z:.3f} mm is outside the d3 stroke [{a3.low:g}, {a3.high:g}] mm")
        if not c.has_wrist:
            return (t1v, t2, pose.z)
        aw = self._axes[3]
        wrist = self._fit(aw, pose.rz - t1v - t2, near[3] if near is not None and len(near) > 3 else None)
        if wrist is None:
            raise UnreachableError(
                "joint_limit", f"elbow {side}: wrist = {wrap_angle(pose.rz - t1v - t2):.4f} rad for yaw "
                f"{pose.rz:.4f} rad is outside its limits [{aw.low:g}, {aw.high:g}] rad")
        return (t1v, t2, pose.z, wrist)

    @staticmethod
    def _fit(axis: AxisConfig, angle: float, near: float | None) -> float | None:
        """`angle` + k 2 pi inside the axis limits, nearest `near` (or 0); None when no k fits."""
        target = near if near is not None else 0.0
        base = angle + _TAU * round((target - angle) / _TAU)
        candidates = [v for v in (base - _TAU, base, base + _TAU) if axis.within(v)]
        if not candidates:
            return None
        return min(candidates, key=lambda v: abs(v - target))

    @staticmethod
    def _distance(a: Sequence[float], b: Sequence[float]) -> float:
        return max(abs(x - y) for x, y in zip(a, b))

    # -- checks ------------------------------------------------------------------------------------
    def reach_error(self, pose: Pose, elbow: ElbowChoice | None = None) -> str | None:
        """Why `pose` cannot be reached, or None."""
        try:
            self.inverse(pose, elbow)
        except UnreachableError as exc:
            return str(exc)
        return None

    def joints_error(self, joints: Sequence[float]) -> str | None:
        """Why a joint target is refused (count, not finite, limits, singularity margin), or None."""
        problem = self.joints_problem(joints)
        return problem[1] if problem is not None else None

    def joints_problem(self, joints: Sequence[float]) -> tuple[JointProblem, str] | None:
        """(code, reason) for a refused joint target: ``bad_target`` (wrong count, not finite) or
        ``joint_limit`` (outside a limit or inside the singularity margin); None when it is fine."""
        if len(joints) != self.joint_count:
            names = ", ".join(a.name for a in self._axes)
            return "bad_target", f"expected {self.joint_count} joint values ({names}), got {len(joints)}"
        for axis, value in zip(self._axes, joints):
            if not math.isfinite(value):
                return "bad_target", f"{axis.name} = {value} is not a finite number"
            if not axis.within(value):
                unit = "rad" if axis.revolute else "mm"
                return "joint_limit", (f"{axis.name} = {value:.4f} {unit} is outside its limits "
                                       f"[{axis.low:g}, {axis.high:g}] {unit}")
        t2 = abs(joints[1])
        m = self.config.singularity_margin
        if t2 < m or abs(math.pi - t2) < m:
            return "joint_limit", (f"t2 = {joints[1]:.4f} rad is within {m:g} rad of a singularity "
                                   "(arm straight or folded)")
        return None

    def linear_path_error(self, start: Sequence[float], pose: Pose, step_mm: float = 1.0) -> str | None:
        """Why the straight line from joints `start` to `pose` cannot be followed in the same elbow
        (any point on it unreachable), or None. Samples every `step_mm` and the end point."""
        try:
            self.linear_path(start, pose, step_mm)
        except UnreachableError as exc:
            return str(exc)
        return None

    def linear_path(self, start: Sequence[float], pose: Pose,
                    step_mm: float = 1.0) -> list[tuple[float, ...]]:
        """Joint values at samples along the straight line from `start` to `pose` (end included),
        staying in the start's elbow; raises `UnreachableError` naming the first bad point."""
        p0 = self.forward(start)
        end = self.inverse(pose, self.elbow_of(start), near=start)
        yaw0 = p0.rz
        dyaw = wrap_angle(pose.rz - yaw0) if self.config.has_wrist else 0.0
        length = p0.distance_to(pose)
        n = max(8, min(4000, math.ceil(length / step_mm)))
        samples: list[tuple[float, ...]] = [tuple(float(v) for v in start)]
        elbow = self.elbow_of(start)
        for i in range(1, n):
            s = i / n
            point = Pose(p0.x + s * (pose.x - p0.x), p0.y + s * (pose.y - p0.y), p0.z + s * (pose.z - p0.z),
                         0.0, 0.0, yaw0 + s * dyaw)
            try:
                samples.append(self.inverse(point, elbow, near=samples[-1]))
            except UnreachableError as exc:
                raise UnreachableError(exc.reason, f"the straight line to {pose} passes a point the arm "
                                       f"cannot reach in the {elbow} elbow: {exc}") from None
        samples.append(end)
        return samples

    # -- motor side ----------------------------------------------------------------------------------
    def motor_counts(self, joints: Sequence[float]) -> tuple[float, ...]:
        """Motor counts for joint values (through the belt ratio / lead screw)."""
        return tuple(a.to_counts(v) for a, v in zip(self._axes, joints))

    def joints_from_counts(self, counts: Sequence[float]) -> tuple[float, ...]:
        return tuple(a.from_counts(n) for a, n in zip(self._axes, counts))

    def motor_turns(self, joints: Sequence[float]) -> tuple[float, ...]:
        """Motor shaft turns from the home position (5 turns per joint turn through the belt)."""
        return tuple(n / self.config.counts_per_rev for n in self.motor_counts(joints))

    def quantized(self, joints: Sequence[float]) -> tuple[float, ...]:
        """The joint values the motors actually hold for a target: whole motor counts."""
        return tuple(a.quantized(v) for a, v in zip(self._axes, joints))
