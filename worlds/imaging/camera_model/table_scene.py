"""The SCARA cell's work table seen by its fixed camera, drawn by the second image model (issue 19).

The first model (`worlds.scara.camera`) lifts every flat face onto one reference plane, covers it
exactly there and bends the finished image through the lens with a remap table. This one goes
another way, from the same camera geometry (`FixedCameraModel.project`, the world's layout):

- every outline is a solid in the robot frame with a top and a bottom at their true heights, its
  points (edges split every 0.5 mm, corners rounded, circles at 0.5 degree) sent through the
  camera's projection with its lens distortion, so the outlines are bent, not the image;
- what an oblique view shows beside the top faces: a cylinder's side and the plate's edges as dim
  walls (ring light at grazing angles), and inside each hole its far wall, with the table seen
  only where the top and the bottom opening overlap;
- faces painted in layers by scanline coverage (`parts_image.coverage`) in raw pixels: the table's
  woven cloth (one cloth for the camera's life, it is the same table), walls, brushed metal tops;
- the PSF (Gaussian x defocus disc), cos^4 vignetting times the light gradient, Poisson electrons,
  read noise and 8-bit saturation (`sensor`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from worlds.imaging.camera_model.outline import rounded
from worlds.imaging.camera_model.parts_image import Look, coverage
from worlds.imaging.camera_model.sensor import Lens, Sensor, illumination
from worlds.imaging.camera_model.textures import brushed, woven
from worlds.imaging.render import Lighting
from worlds.scara.camera import FixedCameraModel

_EDGE_STEP_MM = 0.5            # straight edges split this finely before the lens bends them
_CIRCLE_POINTS = 720


@dataclass(frozen=True)
class Solid:
    """Something standing on the table, seen from above: an outline (robot frame xy, mm) extruded
    from `bottom_z_mm` to `top_z_mm`, with through-holes (loops in the same frame)."""

    outline_mm: np.ndarray
    bottom_z_mm: float
    top_z_mm: float
    holes_mm: tuple[np.ndarray, ...] = ()


def circle(center: tuple[float, float], diameter_mm: float) -> np.ndarray:
    t = np.arange(_CIRCLE_POINTS) * (2.0 * math.pi / _CIRCLE_POINTS)
    r = 0.5 * diameter_mm
    return np.column_stack((center[0] + r * np.cos(t), center[1] + r * np.sin(t)))


def cylinder(x_mm: float, y_mm: float, diameter_mm: float, bottom_z_mm: float, top_z_mm: float) -> Solid:
    return Solid(circle((x_mm, y_mm), diameter_mm), bottom_z_mm, top_z_mm)


def plate(center: tuple[float, float], angle_rad: float, size_mm: tuple[float, float], bottom_z_mm: float,
          top_z_mm: float, round_hole: tuple[tuple[float, float], float] | None,
          square_hole: tuple[tuple[float, float], float] | None, corner_radius_mm: float) -> Solid:
    """A rectangular plate turned by `angle_rad` about `center`; holes given in the plate frame as
    (centre, diameter) and (centre, side). Punched corners and a milled square hole are rounded."""
    w, h = size_mm
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    rot = np.array([[c, -s], [s, c]])

    def place(local: np.ndarray) -> np.ndarray:
        return np.asarray(local) @ rot.T + np.asarray(center)

    outline = rounded(np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]]), corner_radius_mm)
    holes = []
    if round_hole is not None:
        holes.append(place(circle(round_hole[0], round_hole[1])))
    if square_hole is not None:
        (sx, sy), side = square_hole
        q = 0.5 * side
        square = np.array([[sx - q, sy - q], [sx + q, sy - q], [sx + q, sy + q], [sx - q, sy + q]])
        holes.append(place(rounded(square, min(corner_radius_mm, 0.2 * side))))
    return Solid(place(outline), bottom_z_mm, top_z_mm, tuple(holes))


def _dense(loop: np.ndarray) -> np.ndarray:
    """`loop` with every edge longer than `_EDGE_STEP_MM` split evenly (the lens bends straight edges)."""
    p = np.asarray(loop, dtype=float)
    step = np.roll(p, -1, axis=0) - p
    n = np.maximum(1, np.ceil(np.hypot(step[:, 0], step[:, 1]) / _EDGE_STEP_MM).astype(np.int64))
    edge = np.repeat(np.arange(len(p)), n)
    t = (np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / n[edge]
    return p[edge] + step[edge] * t[:, None]


@dataclass(eq=False)
class TableCamera:
    """The fixed camera of `model` over the table, its frames formed by the second image model."""

    model: FixedCameraModel
    lighting: Lighting
    blur_px: float
    read_noise_dn: float
    rng: np.random.Generator
    look: Look = field(default_factory=Look)
    wall_level: float = 0.0          # 0: drawn from the rng (a fraction of the top faces' level)
    _table: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        rng = self.rng
        # What stays for the camera's life: its focus, the table cloth, the plates' punch radius.
        self.lens = Lens(sigma_px=max(0.3, 0.85 * self.blur_px),
                         defocus_radius_px=float(rng.uniform(*self.look.defocus_radius_px)))
        self.corner_radius_mm = float(rng.uniform(*self.look.corner_radius_mm))
        if self.wall_level <= 0.0:
            self.wall_level = float(rng.uniform(0.25, 0.4)) * self.lighting.part
        self._tilt = float(rng.uniform(0.0, 2.0 * math.pi))
        self._light = illumination(self.model.size, self.model.focal_px, self.lighting.gradient,
                                   self.lighting.vignetting, self._tilt)
        self.sensor = Sensor(full_well_e=self.look.full_well_e, read_noise_dn=self.read_noise_dn)

    def table(self) -> np.ndarray:
        """The empty table's cloth under the room light, in raw pixels (drawn once)."""
        if self._table is None:
            w, h = self.model.size
            rng = self.rng
            mm_per_px = self.model.depth(0.0) / self.model.focal_px
            pitch_px = max(2.5, float(rng.uniform(0.4, 0.75)) / mm_per_px)
            amp = float(rng.uniform(*self.look.table_texture))
            cloth = woven((h, w), pitch_px, float(rng.uniform(0.0, math.pi)), rng)
            self._table = np.asarray(self.lighting.background * (1.0 + amp * cloth), dtype=np.float32)
        return self._table

    def _px(self, loop_mm: np.ndarray, z_mm: float) -> np.ndarray:
        p = _dense(loop_mm)
        return self.model.project(np.column_stack((p, np.full(len(p), z_mm))))

    def _paint(self, scene: np.ndarray, loops_px: Sequence[tuple[np.ndarray, bool]],
               level: float | np.ndarray, brush: bool = False, under: np.ndarray | None = None) -> None:
        """Cover `scene` by `loops_px` (even-odd) with `level` (scalar, or a full frame to copy from);
        `under`: a second loop set whose coverage limits the first (an intersection, taken as the
        smaller coverage per pixel)."""
        x0, y0, cov = coverage(self.model.size, loops_px, 2)
        if not cov.size:
            return
        rows, cols = slice(y0, y0 + cov.shape[0]), slice(x0, x0 + cov.shape[1])
        if under is not None:
            ux, uy, ucov = coverage(self.model.size, [(under, False)], 2)
            limit = np.zeros_like(cov)
            lr = slice(max(uy, y0), min(uy + ucov.shape[0], y0 + cov.shape[0]))
            lc = slice(max(ux, x0), min(ux + ucov.shape[1], x0 + cov.shape[1]))
            if lr.start < lr.stop and lc.start < lc.stop:
                limit[lr.start - y0:lr.stop - y0, lc.start - x0:lc.stop - x0] = \
                    ucov[lr.start - uy:lr.stop - uy, lc.start - ux:lc.stop - ux]
            cov = np.minimum(cov, limit)
        if isinstance(level, np.ndarray):
            surface = level[rows, cols]
        elif brush:
            grain = brushed(cov.shape, float(self.rng.uniform(0.0, math.pi)), self.rng)
            surface = level * (1.0 + self.look.metal_texture * grain)
        else:
            surface = np.full(cov.shape, level, np.float32)
        scene[rows, cols] = scene[rows, cols] * (1.0 - cov) + surface * cov

    def render(self, solids: Sequence[Solid]) -> np.ndarray:
        """One raw 8-bit mono frame of the table with `solids` on it."""
        table = self.table()
        scene = table.copy()
        for solid in solids:
            top = self._px(solid.outline_mm, solid.top_z_mm)
            bottom = self._px(solid.outline_mm, solid.bottom_z_mm)
            # The outline is convex (a disc, a rectangle): its solid's silhouette is the hull of both ends.
            hull = cv2.convexHull(np.concatenate([top, bottom]).astype(np.float32)).reshape(-1, 2)
            self._paint(scene, [(hull.astype(float), False)], self.wall_level)
            holes_top = [self._px(h, solid.top_z_mm) for h in solid.holes_mm]
            self._paint(scene, [(top, False)] + [(h, True) for h in holes_top], self.lighting.part, brush=True)
            for hole_mm, hole_top in zip(solid.holes_mm, holes_top, strict=True):
                # Through a hole (the silhouette left its walls there): the table where the top and
                # bottom openings overlap.
                self._paint(scene, [(hole_top, False)], table, under=self._px(hole_mm, solid.bottom_z_mm))
        lit = self.lens.apply(scene) * self._light
        return self.sensor.expose(lit, self.rng)
