"""The fixed camera over the SCARA's work table: a pinhole looking straight down, with a real lens.

The SCARA study (seed 001, sections II-IV) watches regions A and B of the table from one fixed view
with a Chameleon3 (1288 x 964 px, mono 8 bit) and removes the lens distortion before measuring. This
model is that camera, as the truth a calibration has to recover:

- a pinhole (focal length, principal point) whose optical centre sits at `at_mm` in the robot base
  frame, its axis straight down, its image x axis along the robot direction `yaw_rad`;
- Brown-Conrady lens distortion in OpenCV's order (k1, k2, p1, p2, k3), the model
  `cv2.calibrateCamera` fits, so `worlds.imaging.calibration_boards` can render checkerboards through the same lens.

Image formation of one frame (`FixedCamera.render`):

1. everything seen is flat and horizontal (a plate's top face, a cylinder's top face) at its own
   height; central projection maps a horizontal plane at height z onto the reference plane
   by a scaling about the nadir (the point below the optical centre) by ``(Zc - z_ref) / (Zc - z)``,
   so every shape is scaled that way and all are rasterised in one exact-coverage pass
   (`worlds.imaging.render.coverage`) on the reference plane's ideal pinhole image, blurred by a
   Gaussian point-spread function and lit as `worlds.imaging.render` lights a scene;
2. the lens: each raw pixel takes the ideal image's value where `cv2.undistortPoints` puts it (one
   remap table, built once);
3. sensor noise (read noise plus shot noise), rounded to 8 bits.

Vertical faces (a cylinder's side, a hole's wall) are not drawn: under the ring light around the
lens they get light at grazing angles only and show no contrast to the dark table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from statistics import NormalDist

import cv2
import numpy as np

from algo import polygon
from catalog.parts import HoleSpec, PartGeometry
from worlds.imaging.render import CameraView, Lighting, PlacedPart, coverage

# The Chameleon3 CM3-U3-13S2 of seed 001: 1288 x 964 px, mono 8 bit (section V.A).
CHAMELEON3_SIZE = (1288, 964)


@dataclass(frozen=True)
class Flat:
    """Something flat and horizontal the camera sees: `part` drawn in robot mm, lying at height `z_mm`."""

    part: PlacedPart
    z_mm: float


@dataclass(frozen=True, eq=False)
class FixedCameraModel:
    """A pinhole camera looking straight down, with a Brown-Conrady lens. Lengths in mm, robot frame."""

    size: tuple[int, int] = CHAMELEON3_SIZE
    focal_px: float = 1400.0
    principal_px: tuple[float, float] = (650.3, 478.9)
    lens: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)     # k1, k2, p1, p2, k3
    at_mm: tuple[float, float, float] = (300.0, 0.0, 280.0)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        w, h = self.size
        if w < 16 or h < 16:
            raise ValueError(f"camera size {w}x{h} px is too small")
        if not (math.isfinite(self.focal_px) and self.focal_px > 0):
            raise ValueError(f"focal length must be a positive number of px, got {self.focal_px!r}")
        if len(self.lens) != 5 or not all(math.isfinite(k) for k in self.lens):
            raise ValueError("lens is 5 finite numbers: k1, k2, p1, p2, k3 (OpenCV's order)")

    @property
    def camera_matrix(self) -> np.ndarray:
        cx, cy = self.principal_px
        return np.array([[self.focal_px, 0.0, cx], [0.0, self.focal_px, cy], [0.0, 0.0, 1.0]])

    @property
    def dist_coeffs(self) -> np.ndarray:
        return np.asarray(self.lens, dtype=np.float64)

    @property
    def has_lens_distortion(self) -> bool:
        return any(k != 0.0 for k in self.lens)

    @property
    def rotation(self) -> np.ndarray:
        """Rows: the camera's x, y, z axes in the robot frame (z down the optical axis)."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])

    def depth(self, z_mm: float) -> float:
        """Distance along the optical axis from the camera to the horizontal plane at height `z_mm`."""
        d = self.at_mm[2] - z_mm
        if d <= 0:
            raise ValueError(f"the plane at z = {z_mm:g} mm is not below the camera (at z = {self.at_mm[2]:g} mm)")
        return d

    def view_at(self, z_mm: float) -> CameraView:
        """The ideal (undistorted) image of the horizontal plane at height `z_mm`, as an exact px <-> mm map."""
        scale = self.depth(z_mm) / self.focal_px
        r = self.rotation
        lin = scale * np.column_stack((r[0, :2], r[1, :2]))     # robot xy per px along image x and y
        m = np.eye(3)
        m[:2, :2] = lin
        m[:2, 2] = np.asarray(self.at_mm[:2]) - lin @ np.asarray(self.principal_px)
        return CameraView(self.size[0], self.size[1], m)

    def pose_of(self, origin_mm: Sequence[float], x_dir: Sequence[float], y_dir: Sequence[float]
                ) -> tuple[np.ndarray, np.ndarray]:
        """(rvec, tvec) of a frame given in the robot frame (origin, unit x and y axes): frame -> camera."""
        a = np.asarray(x_dir, dtype=float)
        b = np.asarray(y_dir, dtype=float)
        frame = np.column_stack((a, b, np.cross(a, b)))          # robot from frame
        r = self.rotation @ frame
        t = self.rotation @ (np.asarray(origin_mm, dtype=float) - np.asarray(self.at_mm, dtype=float))
        rvec, _ = cv2.Rodrigues(r)
        return rvec.ravel(), t

    def project(self, points_mm: np.ndarray) -> np.ndarray:
        """Robot-frame points (N, 3) to raw (distorted) pixel positions (N, 2)."""
        rvec, tvec = self.pose_of((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
        pts = np.asarray(points_mm, dtype=np.float64).reshape(-1, 1, 3)
        px, _ = cv2.projectPoints(pts, rvec, tvec, self.camera_matrix, self.dist_coeffs)
        return np.asarray(px).reshape(-1, 2)

    def lift_scale(self, z_mm: float, reference_z_mm: float) -> float:
        """How much larger a shape at height `z_mm` looks than the same shape on the reference plane."""
        return self.depth(reference_z_mm) / self.depth(z_mm)

    def nadir(self) -> tuple[float, float]:
        return (float(self.at_mm[0]), float(self.at_mm[1]))


def _scaled(part: PartGeometry, k: float) -> PartGeometry:
    holes = tuple(HoleSpec(h.x_mm * k, h.y_mm * k, h.diameter_mm * k) for h in part.holes)
    circle = part.circle_diameter_mm * k if part.circle_diameter_mm is not None else None
    return replace(part, outline_mm=np.asarray(part.outline_mm) * k, holes=holes, circle_diameter_mm=circle)


@dataclass(eq=False)
class FixedCamera:
    """Renders frames of `FixedCameraModel` on the reference plane `reference_z_mm` (see the module)."""

    model: FixedCameraModel
    reference_z_mm: float
    lighting: Lighting = field(default_factory=Lighting.room)
    blur_px: float = 1.0
    read_noise_dn: float = 1.5
    shot_noise_gain: float = 0.03
    _maps: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)
    _illumination: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.view = self.model.view_at(self.reference_z_mm)

    def lifted(self, flat: Flat) -> PlacedPart:
        """`flat` as the shape on the reference plane that covers the same pixels (exact for a pinhole)."""
        k = self.model.lift_scale(flat.z_mm, self.reference_z_mm)
        n = np.asarray(self.model.nadir())
        at = n + (np.array([flat.part.x_mm, flat.part.y_mm]) - n) * k
        return PlacedPart(_scaled(flat.part.part, k), float(at[0]), float(at[1]), flat.part.angle_rad)

    def _lens_maps(self) -> tuple[np.ndarray, np.ndarray]:
        if self._maps is None:
            m = self.model
            self._maps = _lens_maps(m.size, m.focal_px, m.principal_px, tuple(m.lens))
        return self._maps

    def _field(self) -> np.ndarray:
        """The lighting over the ideal image: a linear gradient and a radial fall-off (vignetting),
        the same model as `worlds.imaging.render`."""
        if self._illumination is None:
            w, h = self.model.size
            u = (np.arange(w, dtype=np.float32) - (w - 1) / 2) / w
            v = (np.arange(h, dtype=np.float32) - (h - 1) / 2) / h
            gx, gy = self.lighting.gradient
            r2 = (u[None, :] ** 2 + v[:, None] ** 2) / 0.5
            lit = (1.0 + gx * u[None, :] + gy * v[:, None]) * (1.0 - self.lighting.vignetting * r2)
            self._illumination = np.ascontiguousarray(lit, dtype=np.float32)
        return self._illumination

    def render(self, flats: Sequence[Flat], rng: np.random.Generator) -> np.ndarray:
        """One raw 8-bit mono frame of `flats`."""
        parts = [self.lifted(f) for f in flats]
        lit = self._field()
        bright, dark = np.float32(self.lighting.part), np.float32(self.lighting.background)
        ideal: np.ndarray = lit * dark
        margin = math.ceil(4.0 * self.blur_px) + 2 if self.blur_px > 0 else 1
        x0, y0, cov = coverage(self.view, parts, margin_px=margin)
        if cov.size:
            if self.blur_px > 0:
                cov = cv2.GaussianBlur(cov, (0, 0), sigmaX=self.blur_px, sigmaY=self.blur_px,
                                       borderType=cv2.BORDER_CONSTANT)
            rows, cols = slice(y0, y0 + cov.shape[0]), slice(x0, x0 + cov.shape[1])
            ideal[rows, cols] = lit[rows, cols] * (dark + (bright - dark) * cov)
        if self.model.has_lens_distortion:
            mx, my = self._lens_maps()
            ideal = cv2.remap(ideal, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        # Read noise plus shot noise whose variance grows with the signal (EMVA 1288), after the lens.
        # Random bytes looked up in a table of Gaussian quantiles: Gaussian noise at a fraction of the
        # cost of drawing floats.
        w, h = self.model.size
        unit = cv2.LUT(np.frombuffer(rng.bytes(w * h), dtype=np.uint8).reshape(h, w), _QUANTILES)
        sd = cv2.sqrt(np.float32(self.read_noise_dn ** 2) + np.float32(self.shot_noise_gain) * ideal)
        frame = cv2.add(ideal, cv2.multiply(sd, unit))
        return np.asarray(cv2.convertScaleAbs(frame))   # rounds to nearest and saturates at 255


@lru_cache(maxsize=4)
def _lens_maps(size: tuple[int, int], focal_px: float, principal_px: tuple[float, float],
               lens: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """For every raw pixel, where it looks in the ideal image (shared by every camera with this lens)."""
    w, h = size
    us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    raw = np.stack([us.ravel(), vs.ravel()], axis=1).reshape(-1, 1, 2)
    k = np.array([[focal_px, 0.0, principal_px[0]], [0.0, focal_px, principal_px[1]], [0.0, 0.0, 1.0]])
    # Brown-Conrady has no closed-form inverse: iterate to convergence so edges land where
    # projectPoints puts them (the same criteria as worlds.imaging.calibration_boards).
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    ideal = cv2.undistortPoints(raw, k, np.asarray(lens, dtype=np.float64), R=None, P=k,
                                criteria=criteria).reshape(h, w, 2)
    mx = np.ascontiguousarray(ideal[..., 0], dtype=np.float32)
    my = np.ascontiguousarray(ideal[..., 1], dtype=np.float32)
    mx.setflags(write=False)
    my.setflags(write=False)
    return mx, my


# 256 equiprobable levels of a unit Gaussian (the table `worlds.imaging.render` draws its noise from).
_QUANTILES = np.array([[NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)]], dtype=np.float32)
_QUANTILES /= np.float32(np.sqrt(np.mean(_QUANTILES.astype(np.float64) ** 2)))


def disc(diameter_mm: float) -> PartGeometry:
    """A round top face (a cylinder seen from above), centred on its frame's origin."""
    return PartGeometry(name=None, outline_mm=polygon.circle_polygon((0.0, 0.0), diameter_mm, 720),
                        circle_diameter_mm=diameter_mm)
