"""UR5 forward and analytic inverse kinematics, in the cell's units (mm, rotation vectors, rad).

The arm is described by its standard Denavit-Hartenberg parameters as Universal Robots publishes
them ("DH parameters for calculations of kinematics and dynamics", UR support article; UR5:
d1 = 89.159, a2 = -425, a3 = -392.25, d4 = 109.15, d5 = 94.65, d6 = 82.3 mm, alpha = pi/2, 0, 0,
pi/2, -pi/2, 0). The closed-form inverse follows K. P. Hawkins, "Analytic Inverse Kinematics for
the Universal Robots UR-5/UR-10 Arms" (Georgia Tech, 2013): shoulder, wrist and elbow each have two
branches, so a pose has up to 8 solutions; the one nearest the current joints is used.

The same model checks targets in the simulator and, before anything reaches ur-rtde, in the real
adapter: a pose the model cannot reach is refused locally with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from algo.geometry import Pose, matrix_to_rotvec, rotvec_to_matrix
from devices.motion import LinearPath

TWO_PI = 2.0 * math.pi

# Joint angles as lists, tuples or numpy arrays (rad).
Joints = Sequence[float] | np.ndarray
_EPS = 1e-9
_TURNS = np.array([[0.0], [-1.0], [1.0], [-2.0], [2.0]])


@dataclass(frozen=True, slots=True)
class DHParameters:
    """Standard DH table of a 6-axis UR arm (lengths in mm)."""

    d: tuple[float, float, float, float, float, float]
    a: tuple[float, float, float, float, float, float]
    alpha: tuple[float, float, float, float, float, float]


UR5_DH = DHParameters(
    d=(89.159, 0.0, 0.0, 109.15, 94.65, 82.3),
    a=(0.0, -425.0, -392.25, 0.0, 0.0, 0.0),
    alpha=(math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0),
)

# Every UR5 joint turns +-360 deg (UR5 user manual, technical specifications).
UR5_JOINT_LIMITS: tuple[tuple[float, float], ...] = tuple((-TWO_PI, TWO_PI) for _ in range(6))


def _dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0.0, sa, ca, d],
                     [0.0, 0.0, 0.0, 1.0]])


def _dh_inverse(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Inverse of `_dh` in closed form: Rx(-alpha) Tx(-a) Tz(-d) Rz(-theta)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, st, 0.0, -a],
                     [-st * ca, ct * ca, sa, -d * sa],
                     [st * sa, -ct * sa, ca, -d * ca],
                     [0.0, 0.0, 0.0, 1.0]])


def pose_to_matrix(pose: Pose) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = pose.rotation_matrix()
    m[:3, 3] = pose.position()
    return m


def matrix_to_pose(m: np.ndarray) -> Pose:
    return Pose(float(m[0, 3]), float(m[1, 3]), float(m[2, 3]), *matrix_to_rotvec(m[:3, :3]))


def _inverse_rigid(m: np.ndarray) -> np.ndarray:
    inv = np.eye(4)
    inv[:3, :3] = m[:3, :3].T
    inv[:3, 3] = -m[:3, :3].T @ m[:3, 3]
    return inv


def _clip_unit(value: float, tolerance: float = _EPS) -> float | None:
    """`value` clipped to [-1, 1] when it is outside only by rounding; None when truly outside."""
    if value > 1.0 + tolerance or value < -1.0 - tolerance:
        return None
    return max(-1.0, min(1.0, value))


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


class URKinematics:
    """Forward / inverse kinematics of a UR arm with a tool (TCP) offset from the flange."""

    def __init__(self, dh: DHParameters = UR5_DH, tcp_offset: Pose | None = None,
                 joint_limits: Sequence[tuple[float, float]] = UR5_JOINT_LIMITS) -> None:
        self.dh = dh
        self.tcp_offset = tcp_offset if tcp_offset is not None else Pose(0.0, 0.0, 0.0)
        self._tcp = pose_to_matrix(self.tcp_offset)
        self._tcp_inv = _inverse_rigid(self._tcp)
        self.joint_limits = tuple((float(lo), float(hi)) for lo, hi in joint_limits)
        if len(self.joint_limits) != 6:
            raise ValueError(f"a UR arm has 6 joints, got {len(self.joint_limits)} joint limits")
        self._low = np.array([lo for lo, _ in self.joint_limits]) - 1e-12
        self._high = np.array([hi for _, hi in self.joint_limits]) + 1e-12
        # Outer bound of the wrist centre from the shoulder, for the "out of reach" message.
        self.reach_mm = abs(dh.a[1]) + abs(dh.a[2]) + dh.d[4] + dh.d[5]

    # -- forward --------------------------------------------------------------------------------
    def flange_matrix(self, q: Joints) -> np.ndarray:
        m = np.eye(4)
        for i in range(6):
            m = m @ _dh(float(q[i]), self.dh.d[i], self.dh.a[i], self.dh.alpha[i])
        return m

    def forward(self, q: Joints) -> Pose:
        """TCP pose for joint angles `q` (rad)."""
        return matrix_to_pose(self.flange_matrix(q) @ self._tcp)

    def link_frames(self, q: Joints) -> list[np.ndarray]:
        """The DH frames 0 (base) to 6 (flange) and the TCP's, as 4x4 matrices in the base frame: frame i
        sits on joint i+1's axis (its z), where the arm's link volumes are hung (devices.collision.arms)."""
        frames = [np.eye(4)]
        for i in range(6):
            frames.append(frames[-1] @ _dh(float(q[i]), self.dh.d[i], self.dh.a[i], self.dh.alpha[i]))
        frames.append(frames[-1] @ self._tcp)
        return frames

    # -- inverse --------------------------------------------------------------------------------
    def inverse_all(self, pose: Pose, q6_hint: float = 0.0) -> list[np.ndarray]:
        """Every solution for a TCP pose, each angle wrapped to (-pi, pi]; empty when unreachable.

        `q6_hint` fixes the last joint at the wrist singularity (q5 = 0), where any q6 works.
        """
        return [q for _, q in self._solve(pose, q6_hint)]

    def _solve(self, pose: Pose, q6_hint: float = 0.0,
               branch: tuple[float, float, float] | None = None) -> list[tuple[tuple[float, float, float], np.ndarray]]:
        """Solutions with their branch (shoulder, wrist, elbow signs); only `branch` when given.

        Following one branch along a path is an eighth of the work of solving all of them, and a path
        that stays on its branch is continuous unless it crosses a singularity (Hawkins 2013, sec. 2).
        """
        d, a, alpha = self.dh.d, self.dh.a, self.dh.alpha
        t06 = pose_to_matrix(pose) @ self._tcp_inv
        solutions: list[tuple[tuple[float, float, float], np.ndarray]] = []
        p05 = t06 @ np.array([0.0, 0.0, -d[5], 1.0])
        r_xy = math.hypot(p05[0], p05[1])
        if r_xy < _EPS:
            return []                                  # wrist centre on the base axis: shoulder singular
        cos_phi = _clip_unit(d[3] / r_xy)
        if cos_phi is None:
            return []                                  # inside the cylinder of radius d4 round the base
        psi = math.atan2(p05[1], p05[0])
        phi = math.acos(cos_phi)
        t60 = _inverse_rigid(t06)
        for shoulder in ((1.0, -1.0) if branch is None else (branch[0],)):
            q1 = psi + shoulder * phi + math.pi / 2
            s1, c1 = math.sin(q1), math.cos(q1)
            cos_q5 = _clip_unit((t06[0, 3] * s1 - t06[1, 3] * c1 - d[3]) / d[5])
            if cos_q5 is None:
                continue
            for wrist in ((1.0, -1.0) if branch is None else (branch[1],)):
                q5 = wrist * math.acos(cos_q5)
                s5 = math.sin(q5)
                if abs(s5) < 1e-6:              # wrist singular: acos near 1 is only good to ~1e-8
                    q6 = q6_hint
                else:
                    q6 = math.atan2((-t60[1, 0] * s1 + t60[1, 1] * c1) / s5,
                                    (t60[0, 0] * s1 - t60[0, 1] * c1) / s5)
                t14 = (_dh_inverse(q1, d[0], a[0], alpha[0]) @ t06
                       @ _dh_inverse(q6, d[5], a[5], alpha[5]) @ _dh_inverse(q5, d[4], a[4], alpha[4]))
                p13 = t14 @ np.array([0.0, -d[3], 0.0, 1.0])
                norm_p13 = math.hypot(p13[0], p13[1])
                # The arm stretched out (q3 = 0) sits on this boundary; near the wrist singularity
                # q5 is only good to ~1e-8 rad, so allow 1e-6 (a few nm of reach) before giving up.
                cos_q3 = _clip_unit((norm_p13 ** 2 - a[1] ** 2 - a[2] ** 2) / (2.0 * a[1] * a[2]), 1e-6)
                if cos_q3 is None:
                    continue                           # elbow cannot stretch (or fold) that far
                for elbow in ((1.0, -1.0) if branch is None else (branch[2],)):
                    q3 = elbow * math.acos(cos_q3)
                    sin_arg = _clip_unit(a[2] * math.sin(q3) / norm_p13) if norm_p13 > _EPS else None
                    if sin_arg is None:
                        continue
                    q2 = -math.atan2(p13[1], -p13[0]) + math.asin(sin_arg)
                    t34 = _dh_inverse(q3, d[2], a[2], alpha[2]) @ _dh_inverse(q2, d[1], a[1], alpha[1]) @ t14
                    q4 = math.atan2(t34[1, 0], t34[0, 0])
                    solutions.append(((shoulder, wrist, elbow),
                                      np.array([_wrap(v) for v in (q1, q2, q3, q4, q5, q6)])))
        return solutions

    def branch_of(self, q: Joints) -> tuple[float, float, float] | None:
        """The (shoulder, wrist, elbow) branch joints `q` are on, or None at a singularity."""
        wrapped = np.array([_wrap(float(v)) for v in q])
        for branch, sol in self._solve(self.forward(q), q6_hint=float(wrapped[5])):
            if float(np.max(np.abs(np.array([_wrap(v) for v in sol - wrapped])))) < 1e-4:
                return branch
        return None

    def follow(self, pose: Pose, q_near: Joints, branch: tuple[float, float, float] | None,
               max_joint_step: float = 0.5) -> np.ndarray | None:
        """The solution for `pose` on `branch` nearest `q_near` (a step along a path); the full search
        when there is no branch or the step would jump."""
        near = np.asarray(q_near, dtype=float)
        if branch is not None:
            found = self._solve(pose, q6_hint=float(near[5]), branch=branch)
            if found:
                fitted = self._fit_to_limits(found[0][1], near)
                if fitted is not None and float(np.max(np.abs(fitted - near))) <= max_joint_step:
                    return fitted
        return self.inverse(pose, near)

    def _matches(self, q: np.ndarray, pose: Pose, tol_mm: float = 1e-3, tol_rad: float = 1e-5) -> bool:
        """FK of `q` lands on `pose` (guards the branches clipped by rounding at the reach boundary)."""
        got = self.flange_matrix(q) @ self._tcp
        want = pose_to_matrix(pose)
        if float(np.linalg.norm(got[:3, 3] - want[:3, 3])) > tol_mm:
            return False
        turn = got[:3, :3].T @ want[:3, :3]
        return float(np.linalg.norm(matrix_to_rotvec(turn))) < tol_rad

    def inverse(self, pose: Pose, q_near: Joints | None = None) -> np.ndarray | None:
        """The solution within the joint limits nearest `q_near` (each joint unwrapped by 2 pi as
        the limits allow), or None when there is none."""
        near = np.zeros(6) if q_near is None else np.asarray(q_near, dtype=float)
        ranked: list[tuple[float, int, np.ndarray]] = []
        for i, q in enumerate(self.inverse_all(pose, q6_hint=float(near[5]))):
            fitted = self._fit_to_limits(q, near)
            if fitted is not None:
                ranked.append((float(np.max(np.abs(fitted - near))), i, fitted))
        for _, _, fitted in sorted(ranked, key=lambda r: (r[0], r[1])):
            if self._matches(fitted, pose):
                return fitted
        return None

    def _fit_to_limits(self, q: np.ndarray, near: np.ndarray) -> np.ndarray | None:
        """Each angle moved by the multiple of 2 pi that brings it nearest `near` within the limits."""
        k = np.round((near - q) / TWO_PI)
        candidates = q + TWO_PI * (k + _TURNS)                      # 5 x 6: k-2 .. k+2 turns
        inside = (candidates >= self._low) & (candidates <= self._high)
        if not inside.any(axis=0).all():
            return None
        distance = np.where(inside, np.abs(candidates - near), np.inf)
        return candidates[np.argmin(distance, axis=0), np.arange(6)]

    # -- checks ---------------------------------------------------------------------------------
    def joints_error(self, q: Joints) -> str | None:
        """Why joint target `q` is not acceptable (count, finiteness, limits), or None."""
        if len(q) != 6:
            return f"a UR arm has 6 joints, got {len(q)} values"
        for i, (value, (lo, hi)) in enumerate(zip(q, self.joint_limits)):
            if not math.isfinite(value):
                return f"joint {i} target is not a finite number ({value!r})"
            if not lo <= value <= hi:
                return (f"joint {i} target {math.degrees(value):.1f} deg is outside its limits "
                        f"[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] deg")
        return None

    def reach_error(self, pose: Pose, q_near: Joints | None = None) -> str | None:
        """Why `pose` cannot be reached (not finite, out of reach, limits), or None."""
        error = pose_error(pose)
        if error is not None:
            return error
        solutions = self.inverse_all(pose)
        if solutions:
            if self.inverse(pose, q_near) is None:
                if any(self._matches(q, pose) for q in solutions):
                    return f"pose {pose} is reachable only with a joint outside its limits"
            else:
                return None
        wrist = (pose_to_matrix(pose) @ self._tcp_inv) @ np.array([0.0, 0.0, -self.dh.d[5], 1.0])
        from_shoulder = float(np.linalg.norm(wrist[:3] - np.array([0.0, 0.0, self.dh.d[0]])))
        return (f"pose {pose} is out of reach of the arm (wrist {from_shoulder:.0f} mm from the shoulder, "
                f"reach about {self.reach_mm:.0f} mm, or too close to the base axis)")

    def linear_path_error(self, q_start: Joints, target: Pose, *, spacing_mm: float = 25.0,
                          spacing_rad: float = 0.1, max_joint_step: float = 0.5) -> str | None:
        """Why a straight tool move from joints `q_start` to `target` cannot be followed, or None.

        The line is sampled every `spacing_mm` of travel (or `spacing_rad` of tool rotation, 2 to 40
        samples); each sample must have a solution within the limits near the previous one, and no
        joint may jump by more than `max_joint_step` rad between samples (which happens when the line
        passes through a singularity or needs a branch flip, where a UR would protective-stop).
        """
        error = self.reach_error(target, q_start)
        if error is not None:
            return error
        path = LinearPath(self.forward(q_start), target)
        count = int(min(40, max(2, math.ceil(max(path.distance / spacing_mm, path.angle / spacing_rad)))))
        q = np.asarray(q_start, dtype=float)
        # The branch the arm is on now: follow it along the line (a branch change is a singularity).
        wrapped = np.array([_wrap(v) for v in q])
        start = [(b, sol) for b, sol in self._solve(self.forward(q), q6_hint=float(q[5]))
                 if float(np.max(np.abs(np.array([_wrap(v) for v in sol - wrapped])))) < 1e-4]
        branch = start[0][0] if start else None
        for i, pose in enumerate(path.samples(count)[1:], start=1):
            nxt = None
            if branch is not None:
                found = self._solve(pose, q6_hint=float(q[5]), branch=branch)
                if found:
                    nxt = self._fit_to_limits(found[0][1], q)
            if nxt is None or float(np.max(np.abs(nxt - q))) > max_joint_step:
                nxt = self.inverse(pose, q)          # off the branch: the full search decides
            if nxt is None:
                return f"the straight line to {target} leaves the reach of the arm at {100 * i // count}%"
            jump = float(np.max(np.abs(nxt - q)))
            if jump > max_joint_step:
                return (f"the straight line to {target} passes through a singularity at "
                        f"{100 * i // count}% (a joint would jump {jump:.2f} rad)")
            q = nxt
        return None


def pose_error(pose: object) -> str | None:
    """Why `pose` is not a usable target (not a Pose, a value that is not a finite number), or None."""
    if not isinstance(pose, Pose):
        return f"target {pose!r} is not a pose"
    for name, value in zip(("x", "y", "z", "rx", "ry", "rz"), pose):
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            return f"pose {name} is not a number ({value!r})"
        if not math.isfinite(value):
            return f"pose {pose} is not finite"
    return None


def joint_values(joints: object) -> tuple[float, ...] | None:
    """`joints` as floats when it is a sequence of real numbers (not text, not booleans), else None."""
    if isinstance(joints, str | bytes) or not isinstance(joints, Sequence | np.ndarray):
        return None
    out = []
    for value in joints:
        if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
            return None
        out.append(float(value))
    return tuple(out)


def rotation_between(a: Pose, b: Pose) -> float:
    """Angle (rad) of the rotation from orientation `a` to orientation `b`."""
    turn = rotvec_to_matrix((a.rx, a.ry, a.rz)).T @ rotvec_to_matrix((b.rx, b.ry, b.rz))
    return float(np.linalg.norm(matrix_to_rotvec(turn)))
