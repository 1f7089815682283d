"""Two laser spots on a circuit board, seen by the flange webcam, as the second image model forms them.

Geometry (all in the camera frame: x right, y down, z along the optical axis, mm): the board is a
plane whose point under the optical axis is at depth Z, tilted a little from square to the axis
(`tilt_rad`), and the camera is rolled about its axis (`roll_rad`) relative to the board's rows. Each
beam leaves its exit E in direction d; it meets the board at P = E + t d with t = n.(T - E) / n.d.

Irradiance at a board point q is that of a Gaussian beam, I0 exp(-2 rho^2 / w(t)^2), rho being the
distance of q from the beam axis (so the footprint is stretched along the incidence direction by
itself) and w(t) = sqrt(w0^2 + (theta t)^2) (Siegman, "Lasers", ch. 17). What comes back is that
times the surface's reflectance, times a speckle pattern (fully developed speckle, exponential
intensity, averaged over a few grains per pixel: Goodman, "Speckle Phenomena in Optics", ch. 3-5),
plus a halo scattered under translucent surfaces. The webcam adds the LEDs' light on the board
with natural vignetting, a PSF with the defocus of a fixed-focus lens away from its focus distance,
red-channel saturation with leakage into green and blue (the Bayer filters pass some 650 nm light),
Poisson and read noise, and MJPEG with 4:2:0 chroma (the C270 at 720p sends MJPEG).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from worlds.imaging.camera_model.board_art import MATERIALS, TEXEL_MM, BoardArt
from worlds.imaging.camera_model.sensor import Lens, Sensor, illumination

# The C270's colour response to the 650 nm line, per unit of red: (B, G, R).
LASER_BGR = np.array([0.035, 0.08, 1.0], np.float32)


def _rot(axis: int, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


@dataclass(frozen=True)
class LaserRig:
    """The flange camera and its two lasers: intrinsics, roll, and each beam as actually mounted."""

    width: int
    height: int
    focal_px: float
    exits: tuple[np.ndarray, np.ndarray]         # camera frame, mm
    directions: tuple[np.ndarray, np.ndarray]    # unit vectors
    roll_rad: float
    waist_mm: float = 0.45                        # 1/e^2 radius at the exit
    divergence_rad: float = 1.2e-3
    focus_mm: float = 300.0                       # the fixed-focus lens is sharpest here
    defocus_px_per_inv_mm: float = 900.0          # blur-disc radius (px) per |1/Z - 1/Z_focus| (1/mm)

    @classmethod
    def build(cls, rng: np.random.Generator, *, width: int = 1280, height: int = 720, dfov_deg: float = 55.0,
              baseline_mm: float = 146.0, tilt_deg: float = 70.0, exit_below_mm: float = 100.0,
              stagger_mm: float = 12.0) -> LaserRig:
        """Lasers on either side of the camera along its x axis, tipped toward the axis by
        90 - `tilt_deg`; each one's exit and pointing off by its own mounting error, so the two are
        not mirror images, and the camera rolled by up to a degree."""
        focal = 0.5 * math.hypot(width, height) / math.tan(math.radians(dfov_deg) / 2.0)
        alpha = math.radians(90.0 - tilt_deg)
        exits, dirs = [], []
        for side in (-1.0, 1.0):
            e = np.array([side * 0.5 * baseline_mm, side * 0.5 * stagger_mm, exit_below_mm])
            e[:2] += rng.normal(0.0, 0.6, 2)
            a = alpha + math.radians(float(rng.normal(0.0, 0.5)))
            d = np.array([-side * math.sin(a), 0.0, math.cos(a)])
            d = _rot(0, math.radians(float(rng.normal(0.0, 0.4)))) @ d
            exits.append(e)
            dirs.append(d / np.linalg.norm(d))
        roll = math.radians(float(rng.uniform(-1.0, 1.0)))
        return cls(width, height, focal, (exits[0], exits[1]), (dirs[0], dirs[1]), roll)

    def intrinsics(self) -> np.ndarray:
        return np.array([[self.focal_px, 0.0, (self.width - 1) / 2.0], [0.0, self.focal_px, (self.height - 1) / 2.0],
                         [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class BoardView:
    """Where the board is for one frame: the board point on the optical axis, its depth, its turn
    about the axis and its small tilt from square."""

    centre_mm: tuple[float, float]
    depth_mm: float
    yaw_rad: float
    tilt_rad: tuple[float, float] = (0.0, 0.0)

    def frame(self, rig: LaserRig) -> tuple[np.ndarray, np.ndarray]:
        """(R, T): board axes as columns in the camera frame, and the camera-frame point on the axis."""
        # Looking down: board x along camera x, board y along camera -y, board normal toward the camera.
        base = np.diag([1.0, -1.0, -1.0])
        r = _rot(2, self.yaw_rad + rig.roll_rad) @ _rot(0, self.tilt_rad[0]) @ _rot(1, self.tilt_rad[1]) @ base
        return r, np.array([0.0, 0.0, self.depth_mm])

    def homography(self, rig: LaserRig) -> np.ndarray:
        """3x3 from board mm (x, y, 1) to image px."""
        r, t = self.frame(rig)
        cx, cy = self.centre_mm
        return rig.intrinsics() @ np.column_stack([r[:, 0], r[:, 1], t - r[:, 0] * cx - r[:, 1] * cy])


@dataclass(frozen=True)
class SpotTruth:
    board_mm: tuple[float, float]
    pixel: tuple[float, float]       # where the beam axis meets the board, projected
    path_mm: float


def spot_truth(rig: LaserRig, view: BoardView) -> list[SpotTruth | None]:
    r, t = view.frame(rig)
    n = r[:, 2]
    out: list[SpotTruth | None] = []
    k = rig.intrinsics()
    for e, d in zip(rig.exits, rig.directions):
        den = float(n @ d)
        if abs(den) < 1e-9:
            out.append(None)
            continue
        s = float(n @ (t - e)) / den
        p = e + s * d
        q = k @ p
        bx = view.centre_mm[0] + float(r[:, 0] @ (p - t))
        by = view.centre_mm[1] + float(r[:, 1] @ (p - t))
        out.append(SpotTruth((bx, by), (float(q[0] / q[2]), float(q[1] / q[2])), s))
    return out


def render(rig: LaserRig, board: BoardArt, view: BoardView, rng: np.random.Generator, *, lasers: bool = True,
           exposure: float = 0.5, power: float = 20000.0, jpeg_quality: int | None = 88) -> np.ndarray:
    """One BGR frame of the board with the lasers on or off.

    `power` is the beam's peak level on a white diffuse surface at full exposure: a class-2 diode
    (1 mW and up) into a webcam with a manual exposure saturates the red channel many times over.
    """
    w, h = rig.width, rig.height
    hom = view.homography(rig)
    texel = board.board_from_texel()
    to_image = hom @ texel
    px_per_mm = rig.focal_px / view.depth_mm
    colour, scale = _texture_for(board, px_per_mm)
    to_image = to_image @ np.diag([scale, scale, 1.0]) @ np.array([[1.0, 0.0, 0.5 - 0.5 / scale],
                                                                   [0.0, 1.0, 0.5 - 0.5 / scale], [0.0, 0.0, 1.0]])
    lit = np.asarray(cv2.warpPerspective(colour, to_image, (w, h), flags=cv2.INTER_LINEAR,
                                         borderMode=cv2.BORDER_CONSTANT, borderValue=(25, 25, 27)), np.float32)
    light = illumination((w, h), rig.focal_px, (float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1))),
                         0.18)
    scene = lit * (light * exposure)[:, :, None]
    if lasers:
        for i, truth in enumerate(spot_truth(rig, view)):
            if truth is not None:
                _add_spot(scene, rig, board, view, hom, i, truth, rng, power * exposure)
    defocus = rig.defocus_px_per_inv_mm * abs(1.0 / view.depth_mm - 1.0 / rig.focus_mm)
    lens = Lens(sigma_px=0.7, defocus_radius_px=min(defocus, 3.0))
    blurred = np.dstack([lens.apply(np.ascontiguousarray(scene[:, :, c])) for c in range(3)])
    return Sensor(full_well_e=5000.0, read_noise_dn=2.2, jpeg_quality=jpeg_quality).expose(blurred, rng)


@lru_cache(maxsize=8)
def _texture_level(board: BoardArt, factor: int) -> np.ndarray:
    if factor == 1:
        return board.colour
    h, w = board.colour.shape[:2]
    return np.asarray(cv2.resize(board.colour, (w // factor, h // factor), interpolation=cv2.INTER_AREA), np.float32)


def _texture_for(board: BoardArt, px_per_mm: float) -> tuple[np.ndarray, float]:
    """The board's colours averaged down to texels no finer than half a pixel (so the bilinear warp
    does not alias), and the texel size in original texels."""
    factor = max(1, int(0.5 / (px_per_mm * TEXEL_MM)))
    return _texture_level(board, factor), float(factor)


def _add_spot(scene: np.ndarray, rig: LaserRig, board: BoardArt, view: BoardView, hom: np.ndarray, i: int,
              truth: SpotTruth, rng: np.random.Generator, level: float) -> None:
    """Add one beam's reflected light around its spot (an image window of +-5 beam radii + halo)."""
    h, w = scene.shape[:2]
    beam = math.hypot(rig.waist_mm, rig.divergence_rad * truth.path_mm)
    px_per_mm = rig.focal_px / view.depth_mm
    reach = (5.0 * beam + 3.0) * px_per_mm
    u, v = truth.pixel
    x0, x1 = max(0, int(u - reach)), min(w, int(u + reach) + 1)
    y0, y1 = max(0, int(v - reach)), min(h, int(v + reach) + 1)
    if x1 <= x0 or y1 <= y0:
        return
    # Board coordinates of every pixel centre in the window, then the distance from the beam axis.
    inv = np.linalg.inv(hom)
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    q = inv @ np.stack([xx.ravel(), yy.ravel(), np.ones(xx.size)])
    bx, by = q[0] / q[2], q[1] / q[2]
    r, t = view.frame(rig)
    cx, cy = view.centre_mm
    pts = t[:, None] + r[:, 0:1] * (bx - cx) + r[:, 1:2] * (by - cy)            # camera frame
    e, d = rig.exits[i], rig.directions[i]
    rel = pts - (e + truth.path_mm * d)[:, None]
    along = d @ rel
    rho2 = (rel * rel).sum(axis=0) - along * along
    irr = np.exp(-2.0 * rho2 / (beam * beam)).reshape(xx.shape)
    # Materials under each pixel (nearest texel) and their optical properties.
    cols = np.clip(np.rint(bx / TEXEL_MM - 0.5).astype(int), 0, board.material.shape[1] - 1)
    rows = np.clip(np.rint((board.height_mm - by) / TEXEL_MM - 0.5).astype(int), 0, board.material.shape[0] - 1)
    mat = board.material[rows, cols].reshape(xx.shape)
    props = np.array([m[2:] for m in MATERIALS], np.float32)[mat]
    refl, frac, halo_mm = props[:, :, 0], props[:, :, 1], props[:, :, 2]
    # Speckle: a random phase screen, low-passed to a grain of ~0.5 px, averaged over 2 x 2 grains.
    fine = (2 * (y1 - y0), 2 * (x1 - x0))
    field = rng.standard_normal(fine) + 1j * rng.standard_normal(fine)
    field = cv2.GaussianBlur(field.real.astype(np.float32), (0, 0), 0.6) \
        + 1j * cv2.GaussianBlur(field.imag.astype(np.float32), (0, 0), 0.6)
    speckle = np.abs(field) ** 2
    speckle = speckle.reshape(y1 - y0, 2, x1 - x0, 2).mean(axis=(1, 3))
    speckle = (speckle / speckle.mean()).astype(np.float32)
    direct = level * irr * refl * (1.0 - frac) * speckle
    scattered = level * irr * refl * frac
    sigma = max(float(np.median(halo_mm)) * px_per_mm, 0.5)
    halo = cv2.GaussianBlur(scattered.astype(np.float32), (0, 0), sigma)
    light = (direct + halo).astype(np.float32)
    scene[y0:y1, x0:x1] += light[:, :, None] * LASER_BGR[None, None, :]
