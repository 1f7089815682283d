"""Optics of the PCB repair end-effector: the flange camera and the two line-up lasers, as geometry.

The camera is a pinhole (Logitech C270: 1280x720, 55 deg diagonal field of view, paper 2.1) looking
straight down from the tool, so its image turns with the arm's yaw and its scale goes as f / Z. The
two 650 nm laser diodes sit on either side of the camera, `baseline_mm` apart, each beam tilted
toward the optical axis so that it meets the board plane at `tilt_deg` (70 deg in the paper, 2.1
and 2.3.2). At 70 deg a spot moves 0.36 mm sideways per mm of depth, so over the paper's 200-400 mm
the beams must cross mid-range to stay near the target: the default mount (146 mm baseline, exits
100 mm below the optical centre) crosses them at 300 mm, and staggers the exits 12 mm across the
baseline so the beams pass each other and the two spots never merge. A spot is where a beam's ray
meets the board plane; its radius is the Gaussian beam radius w(L) = sqrt(w0^2 + (theta L)^2) at the
path length L, stretched by 1/cos(incidence) along the beam's direction on the board.

Frames: the tool frame is the SCARA's (z up, yaw about z). The camera frame is OpenCV's: x along
image columns, y along image rows, z along the optical axis (down, toward the board). With no mount
yaw, camera x is tool x and camera y is minus tool y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from algo.geometry import Pose


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, slots=True)
class CameraSpec:
    """The flange camera and where it sits on the tool."""

    width: int = 1280
    height: int = 720
    dfov_deg: float = 55.0                       # Logitech C270 datasheet: 55 deg diagonal
    offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)   # optical centre in the tool frame
    mount_yaw_rad: float = 0.0                   # camera x axis relative to tool x, about tool z
    tilt_rad: tuple[float, float] = (0.0, 0.0)   # small mount tilt about camera x and y

    @property
    def focal_px(self) -> float:
        half_diag = 0.5 * math.hypot(self.width, self.height)
        return half_diag / math.tan(math.radians(self.dfov_deg) / 2.0)

    @property
    def principal_px(self) -> tuple[float, float]:
        return ((self.width - 1) / 2.0, (self.height - 1) / 2.0)

    def matrix(self) -> np.ndarray:
        f = self.focal_px
        cx, cy = self.principal_px
        return np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def tool_to_camera_rotation(self) -> np.ndarray:
        """Columns: camera axes in the tool frame (looking down: a half turn about tool x)."""
        return _rot_z(self.mount_yaw_rad) @ np.diag([1.0, -1.0, -1.0]) @ _rot_x(self.tilt_rad[0]) \
            @ _rot_y(self.tilt_rad[1])

    def world_pose(self, tool: Pose) -> tuple[np.ndarray, np.ndarray]:
        """(optical centre C, rotation R_wc whose columns are the camera axes) in the robot frame."""
        r_wt = tool.rotation_matrix()
        centre = tool.position() + r_wt @ np.asarray(self.offset_mm, float)
        return centre, r_wt @ self.tool_to_camera_rotation()

    def plane_homography(self, tool: Pose, plane_z_mm: float) -> np.ndarray:
        """3x3 map from robot-frame points (X, Y) on the plane z = plane_z_mm to image pixels."""
        centre, r_wc = self.world_pose(tool)
        r_cw = r_wc.T
        t = -r_cw @ centre
        m = np.column_stack([r_cw[:, 0], r_cw[:, 1], r_cw[:, 2] * plane_z_mm + t])
        return self.matrix() @ m

    def project(self, tool: Pose, points_mm: np.ndarray) -> np.ndarray:
        """Image pixels (N, 2) of robot-frame points (N, 3); NaN where behind the camera."""
        centre, r_wc = self.world_pose(tool)
        pc = (np.atleast_2d(points_mm) - centre) @ r_wc
        k = self.matrix()
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = (pc[:, :2] / pc[:, 2:3]) * np.array([k[0, 0], k[1, 1]]) + k[:2, 2]
        uv[pc[:, 2] <= 0] = np.nan
        return uv


@dataclass(frozen=True, slots=True)
class LaserMount:
    """Two line-up lasers on the end-effector, symmetric about the camera (paper 2.1, 2.3.2)."""

    baseline_mm: float = 146.0       # distance between the two exits along `axis_deg`
    tilt_deg: float = 70.0           # angle between each beam and the board plane, toward the axis
    exit_z_mm: float = 100.0         # exits this far below the optical centre, along the axis
    axis_deg: float = 0.0            # direction in the image along which the two exits sit
    stagger_mm: float = 12.0         # exits offset across the baseline, so the beams pass, never meet
    waist_mm: float = 0.6            # 1/e^2 beam radius at the exit
    divergence_mrad: float = 1.5     # half-angle divergence
    power: float = 4.0               # the core saturates on solder mask beyond 400 mm at half exposure
    misalign_deg: float = 0.3        # each beam's pointing error (1 sigma, drawn once)
    exit_error_mm: float = 0.3       # each exit's position error (1 sigma, drawn once)

    def __post_init__(self) -> None:
        if not 0.0 < self.tilt_deg <= 90.0:
            raise ValueError(f"laser tilt must be in (0, 90] deg from the board plane, got {self.tilt_deg}")
        if self.baseline_mm < 0:
            raise ValueError(f"laser baseline must be >= 0 mm, got {self.baseline_mm}")

    def rays(self, rng: np.random.Generator | None = None) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """(exit point, unit direction) of each beam in the camera frame, with the mount errors."""
        alpha = math.radians(90.0 - self.tilt_deg)    # from the optical axis
        axis = math.radians(self.axis_deg)
        u = np.array([math.cos(axis), math.sin(axis), 0.0])
        across = np.array([-math.sin(axis), math.cos(axis), 0.0])
        out = []
        for side in (-1.0, 1.0):
            exit_pt = (side * 0.5 * self.baseline_mm * u + side * 0.5 * self.stagger_mm * across
                       + np.array([0.0, 0.0, self.exit_z_mm]))
            direction = -side * math.sin(alpha) * u + np.array([0.0, 0.0, math.cos(alpha)])
            if rng is not None:
                exit_pt = exit_pt + rng.normal(0.0, self.exit_error_mm, 3) * np.array([1.0, 1.0, 0.0])
                tip = rng.normal(0.0, math.radians(self.misalign_deg), 2)
                direction = _rot_x(tip[0]) @ _rot_y(tip[1]) @ direction
            out.append((exit_pt, direction / np.linalg.norm(direction)))
        return tuple(out)

    def beam_radius_mm(self, path_mm: float) -> float:
        return math.hypot(self.waist_mm, self.divergence_mrad * 1e-3 * path_mm)


@dataclass(frozen=True, slots=True)
class SpotGeometry:
    """Where one beam meets the board: robot-frame point, image point and the spot's image shape."""

    point_mm: np.ndarray          # (3,) in the robot frame
    pixel: np.ndarray             # (2,) image (u, v)
    cov_px: np.ndarray            # (2, 2) covariance of the beam's 1-sigma footprint in the image
    px_per_mm: float              # local image scale at the spot
    path_mm: float


def laser_spots(camera: CameraSpec, mount: LaserMount, rays: tuple[tuple[np.ndarray, np.ndarray], ...],
                tool: Pose, plane_z_mm: float) -> list[SpotGeometry | None]:
    """Ray-plane intersection of each beam with the board plane (None when the beam misses it)."""
    centre, r_wc = camera.world_pose(tool)
    h = camera.plane_homography(tool, plane_z_mm)
    out: list[SpotGeometry | None] = []
    for exit_c, dir_c in rays:
        e = centre + r_wc @ exit_c
        d = r_wc @ dir_c
        if d[2] >= -1e-9:
            out.append(None)
            continue
        t = (plane_z_mm - e[2]) / d[2]
        if t <= 0:
            out.append(None)
            continue
        p = e + t * d
        q = h @ np.array([p[0], p[1], 1.0])
        uv = q[:2] / q[2]
        # Local Jacobian of the plane homography: board mm to image px at the spot.
        jac = (h[:2, :2] - np.outer(uv, h[2, :2])) / q[2]
        sigma = 0.5 * mount.beam_radius_mm(t)
        horiz = d[:2]
        cos_inc = abs(d[2])
        n = float(np.linalg.norm(horiz))
        cov = np.eye(2) * sigma ** 2
        if n > 1e-9:
            k = horiz / n
            cov = cov + (1.0 / cos_inc ** 2 - 1.0) * sigma ** 2 * np.outer(k, k)
        out.append(SpotGeometry(p, uv, jac @ cov @ jac.T, float(math.sqrt(abs(np.linalg.det(jac)))), float(t)))
    return out
