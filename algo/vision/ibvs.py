"""Image-based visual servoing of one image point (paper 2.3.1): bring the tracked target to the
image centre by moving the camera, with the classic control law

    v_c = -lambda L_s^+ e,    e = s - s*

where s = (x, y) is the target's normalised image point, s* the desired one and L_s the point's
interaction matrix at the current depth estimate Z (F. Chaumette and S. Hutchinson, "Visual servo
control, Part I: Basic approaches", IEEE Robotics & Automation Magazine 13(4), 2006, eqs. (3)-(5)
for the law and (11) for L):

    L = [[-1/Z,  0,   x/Z,  x y,     -(1 + x^2),  y],
         [ 0,   -1/Z, y/Z,  1 + y^2, -x y,       -x]]

A SCARA at constant height and yaw commands only the camera's x and y translation: the law is
applied to those columns of L (`ServoSettings.dofs`). The error then decays as exp(-lambda t), and
in steps of one frame by the factor (1 - gain) with gain = lambda * period.

`PointServo.step` is pure bookkeeping over one frame: it takes where the target is (or None when
the tracker lost it) and returns the camera velocity, the displacement to command in the robot's
base frame, and whether the servo has converged or failed (lost track, target left the image,
diverging error, too many iterations) with the reason. `IbvsAlignment` runs a tracker in front of it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from algo.vision.tracking import MotionAware, PointTracker, Roi


@dataclass(frozen=True, slots=True)
class CameraIntrinsics:
    """Pinhole intrinsics in px (OpenCV convention: integer pixel coordinates are pixel centres)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @classmethod
    def from_diagonal_fov(cls, width: int, height: int, dfov_deg: float) -> CameraIntrinsics:
        """An ideal camera from its datasheet field of view (the C270: 1280x720, 55 deg diagonal)."""
        f = 0.5 * math.hypot(width, height) / math.tan(math.radians(dfov_deg) / 2.0)
        return cls(f, f, (width - 1) / 2.0, (height - 1) / 2.0, width, height)

    @classmethod
    def from_matrix(cls, k: np.ndarray, width: int, height: int) -> CameraIntrinsics:
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), width, height)

    def normalise(self, u: float, v: float) -> tuple[float, float]:
        return ((u - self.cx) / self.fx, (v - self.cy) / self.fy)

    @property
    def principal(self) -> tuple[float, float]:
        return (self.cx, self.cy)


def point_interaction_matrix(x: float, y: float, depth_mm: float) -> np.ndarray:
    """2x6 interaction matrix of a normalised image point at depth Z (Chaumette & Hutchinson, eq. 11).

    Columns: camera velocity (vx, vy, vz) in mm/s and (wx, wy, wz) in rad/s.
    """
    if not depth_mm > 0:
        raise ValueError(f"depth must be positive, got {depth_mm!r}")
    iz = 1.0 / depth_mm
    return np.array([[-iz, 0.0, x * iz, x * y, -(1.0 + x * x), y],
                     [0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x]])


def control_velocity(interaction: np.ndarray, error: np.ndarray, gain: float) -> np.ndarray:
    """v = -lambda L^+ e (Chaumette & Hutchinson, eq. 5), by the Moore-Penrose pseudo-inverse."""
    return -gain * (np.linalg.pinv(interaction) @ error)


def looking_down_rotation(yaw_rad: float, mount_yaw_rad: float = 0.0) -> np.ndarray:
    """Camera-to-base rotation of a camera looking straight down from a SCARA tool at `yaw_rad`.

    Columns are the camera axes in the base frame: camera x along the tool's x, camera y along
    minus the tool's y, the optical axis down (the simulator's mounting, `worlds.pcb.optics`).
    """
    a = yaw_rad + mount_yaw_rad
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def back_project(pixel: Sequence[float], depth_mm: float, intrinsics: CameraIntrinsics,
                 camera_centre_mm: Sequence[float], camera_to_base: np.ndarray) -> np.ndarray:
    """Base-frame point (3,) seen at `pixel` on a surface `depth_mm` along the optical axis."""
    x, y = intrinsics.normalise(float(pixel[0]), float(pixel[1]))
    return np.asarray(camera_centre_mm, float) + camera_to_base @ np.array([x * depth_mm, y * depth_mm, depth_mm])


def project(point_mm: Sequence[float], intrinsics: CameraIntrinsics, camera_centre_mm: Sequence[float],
            camera_to_base: np.ndarray) -> tuple[float, float]:
    """Pixel where a base-frame point appears (the inverse of `back_project`)."""
    pc = camera_to_base.T @ (np.asarray(point_mm, float) - np.asarray(camera_centre_mm, float))
    if pc[2] <= 0:
        raise ValueError("point is behind the camera")
    return (intrinsics.fx * pc[0] / pc[2] + intrinsics.cx, intrinsics.fy * pc[1] / pc[2] + intrinsics.cy)


@dataclass(frozen=True, slots=True)
class ServoSettings:
    """Gains and stopping rules of the point servo."""

    gain: float = 0.7                  # lambda * period: share of the error removed per frame
    period_s: float = 1.0 / 30.0       # camera frame period (the C270 runs 30 fps)
    converged_px: float = 0.5          # image error at which the target counts as centred
    max_iterations: int = 40
    divergence_ratio: float = 2.0      # error this many times its best so far ...
    divergence_patience: int = 3       # ... and growing this many frames in a row: diverged
    divergence_floor_px: float = 3.0   # errors below this never count as diverging (tracker jitter)
    max_step_mm: float = 30.0          # largest displacement commanded in one frame
    max_step_px: float | None = None   # and the image motion it may cause (a tracker's capture range)
    dofs: tuple[int, ...] = (0, 1)     # columns of L driven: camera vx, vy

    def __post_init__(self) -> None:
        if not 0.0 < self.gain <= 1.0:
            raise ValueError(f"servo gain must be in (0, 1], got {self.gain}")
        if not self.dofs or any(d not in range(6) for d in self.dofs):
            raise ValueError(f"servo dofs must be camera velocity indices 0..5, got {self.dofs}")


@dataclass(frozen=True)
class ServoCommand:
    """One servo iteration's outcome."""

    status: str                        # running, converged, failed
    code: str | None                   # failed: lost_track, left_image, diverged, max_iterations
    reason: str
    iteration: int
    feature_px: tuple[float, float] | None
    error_px: tuple[float, float]
    error_norm_px: float
    camera_velocity: np.ndarray = field(default_factory=lambda: np.zeros(6))   # mm/s, rad/s
    displacement_mm: np.ndarray = field(default_factory=lambda: np.zeros(3))   # base frame, this frame
    rotation_rad: float = 0.0          # about the base z axis, when wz is driven

    @property
    def done(self) -> bool:
        return self.status != "running"


class PointServo:
    """The control law with convergence and failure detection, one frame at a time."""

    def __init__(self, intrinsics: CameraIntrinsics, settings: ServoSettings | None = None, *,
                 desired_px: tuple[float, float] | None = None) -> None:
        self.intrinsics = intrinsics
        self.settings = settings or ServoSettings()
        self.desired_px = desired_px if desired_px is not None else intrinsics.principal
        self.reset()

    def reset(self) -> None:
        self.iteration = 0
        self.errors_px: list[float] = []
        self._best = math.inf
        self._growing = 0

    def _fail(self, code: str, reason: str, feature: tuple[float, float] | None,
              err: tuple[float, float] = (math.nan, math.nan)) -> ServoCommand:
        norm = math.hypot(*err) if all(math.isfinite(e) for e in err) else math.nan
        return ServoCommand("failed", code, reason, self.iteration, feature, err, norm)

    def step(self, feature_px: tuple[float, float] | None, depth_mm: float,
             camera_to_base: np.ndarray) -> ServoCommand:
        """One iteration: where the target is now (None: lost) at the depth estimate -> command."""
        s = self.settings
        self.iteration += 1
        if feature_px is None:
            return self._fail("lost_track", f"tracker lost the target at iteration {self.iteration}", None)
        u, v = float(feature_px[0]), float(feature_px[1])
        k = self.intrinsics
        if not (0.0 <= u <= k.width - 1 and 0.0 <= v <= k.height - 1):
            return self._fail("left_image", f"target at ({u:.0f}, {v:.0f}) px left the {k.width}x{k.height} image",
                              (u, v))
        err_px = (u - self.desired_px[0], v - self.desired_px[1])
        norm = math.hypot(*err_px)
        self.errors_px.append(norm)
        if norm <= s.converged_px:
            return ServoCommand("converged", None, f"image error {norm:.3f} px <= {s.converged_px:g} px after "
                                f"{self.iteration} iteration(s)", self.iteration, (u, v), err_px, norm)
        if len(self.errors_px) >= 2 and norm > self.errors_px[-2]:
            self._growing += 1
        else:
            self._growing = 0
        self._best = min(self._best, norm)
        if (self._growing >= s.divergence_patience and norm > s.divergence_ratio * self._best
                and norm > s.divergence_floor_px):
            return ServoCommand("failed", "diverged", f"image error grew {self._growing} frames in a row to "
                                f"{norm:.1f} px (best {self._best:.1f} px): wrong sign or frame of the camera "
                                "mounting, or a wrong depth", self.iteration, (u, v), err_px, norm)
        if self.iteration >= s.max_iterations:
            return ServoCommand("failed", "max_iterations", f"not converged after {self.iteration} iterations "
                                f"(error {norm:.2f} px)", self.iteration, (u, v), err_px, norm)
        x, y = k.normalise(u, v)
        xd, yd = k.normalise(*self.desired_px)
        error = np.array([x - xd, y - yd])
        interaction = point_interaction_matrix(x, y, depth_mm)[:, list(s.dofs)]
        v_sub = control_velocity(interaction, error, s.gain / s.period_s)
        velocity = np.zeros(6)
        velocity[list(s.dofs)] = v_sub
        lin = camera_to_base @ velocity[:3] * s.period_s
        step = float(np.linalg.norm(lin))
        limit = s.max_step_mm
        if s.max_step_px is not None:
            limit = min(limit, s.max_step_px * depth_mm / max(k.fx, k.fy))
        if step > limit:
            lin *= limit / step
        rot = float((camera_to_base @ velocity[3:])[2] * s.period_s)
        return ServoCommand("running", None, f"error {norm:.2f} px", self.iteration, (u, v), err_px, norm,
                            velocity, lin, rot)


class IbvsAlignment:
    """A tracker in front of the point servo: image in, command out."""

    def __init__(self, tracker: PointTracker, servo: PointServo) -> None:
        self.tracker = tracker
        self.servo = servo
        self.last_track_score = math.nan

    def start(self, image: np.ndarray, roi: Roi, point: tuple[float, float] | None = None) -> None:
        self.servo.reset()
        self.tracker.start(image, roi, point)

    def step(self, image: np.ndarray, depth_mm: float, camera_to_base: np.ndarray) -> ServoCommand:
        track = self.tracker.update(image)
        self.last_track_score = track.score if track is not None else math.nan
        command = self.servo.step(None if track is None else (track.x, track.y), depth_mm, camera_to_base)
        if command.status == "running" and isinstance(self.tracker, MotionAware):
            # A static target moves in the image opposite to the camera: -f d_c / Z.
            d_cam = camera_to_base.T @ command.displacement_mm
            k = self.servo.intrinsics
            self.tracker.expect_motion(-k.fx * d_cam[0] / depth_mm, -k.fy * d_cam[1] / depth_mm)
        return command
