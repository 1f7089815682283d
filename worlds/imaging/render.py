"""Image formation for simulated cameras: flat parts on a table or a backlight, seen from above.

Shared by the simulated cameras of a station and by the vision benchmark, so both render the same
physics and read the truth through the same `CameraView` mapping:

1. exact area coverage of every pixel by the placed parts (outline minus holes), computed
   analytically per pixel with the signed-area accumulation used by font rasterisers (each edge
   piece inside a cell adds the area to its right; a running sum along the row gives the coverage),
   so no supersampling error and only the parts' bounding box is touched;
2. optical blur: a Gaussian point-spread function (0.6-1.6 px for the paper's cameras);
3. uneven illumination: a linear gradient and a radial fall-off (vignetting), multiplying the scene;
4. sensor noise: read noise plus shot noise whose variance grows with the signal, rounded to 8 bits.

A backlight (the QC station's measuring section, seed 004 section 3) gives a dark part on a bright
field; room light on the picking table gives a bright part on a dark table or the reverse.
Randomness comes only from the `numpy.random.Generator` passed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from statistics import NormalDist

import cv2
import numpy as np

from algo import polygon
from catalog.parts import PartGeometry

# Mako G-125B: 1292 x 964 px (seed 004, section 3); the measuring section is seen at ~0.1 mm/px.
MAKO_SIZE = (1292, 964)
MAKO_MM_PER_PX = 0.1
# Savio CAK-01 on the flange (a 1920 x 1080 webcam) run at 1280 x 720: the paper's calibration gives
# a focal length of 502.6 px at 640 px wide (seed 004, Table 2), so 1005.2 px here; 251.3 mm above
# the table gives the ~0.25 mm/px the locate targets assume, a 320 x 180 mm view of the picking zone.
FLANGE_SIZE = (1280, 720)
FLANGE_FOCAL_PX = 1005.2
FLANGE_WORKING_HEIGHT_MM = 251.3


@dataclass(frozen=True, eq=False)
class CameraView:
    """What one camera sees of the table plane: an exact map between table mm and image px.

    Table coordinates are the top view (x, y on the table, z up). Image coordinates are OpenCV's:
    x right, y down, pixel centres at integers (the image's top-left corner is at (-0.5, -0.5)).
    A camera looking down sees the table mirrored in those coordinates (its image y runs along the
    table's -y when it is not turned), which the map carries.
    """

    width_px: int
    height_px: int
    table_from_px: np.ndarray        # 3x3, homogeneous: table mm = M @ (x_px, y_px, 1)

    @classmethod
    def looking_down(cls, center_mm: tuple[float, float], mm_per_px: float, yaw_rad: float,
                     size: tuple[int, int]) -> CameraView:
        """A camera straight above `center_mm`, its image x axis along table angle `yaw_rad`."""
        if not (mm_per_px > 0 and math.isfinite(mm_per_px)):
            raise ValueError(f"mm_per_px must be a positive number, got {mm_per_px!r}")
        w, h = size
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        # Columns: table direction of image +x (c, s), of image +y (s, -c), both scaled.
        lin = mm_per_px * np.array([[c, s], [s, -c]])
        centre_px = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
        offset = np.asarray(center_mm, dtype=float) - lin @ centre_px
        m = np.eye(3)
        m[:2, :2] = lin
        m[:2, 2] = offset
        return cls(w, h, m)

    @classmethod
    def fixed(cls, center_mm: tuple[float, float] = (0.0, 0.0), mm_per_px: float = MAKO_MM_PER_PX,
              yaw_rad: float = 0.0, size: tuple[int, int] = MAKO_SIZE) -> CameraView:
        """The measuring-section camera above the backlight (the Mako G-125B of the paper)."""
        return cls.looking_down(center_mm, mm_per_px, yaw_rad, size)

    @classmethod
    def flange(cls, tool_x_mm: float, tool_y_mm: float, tool_yaw_rad: float, height_mm: float,
               focal_px: float = FLANGE_FOCAL_PX, size: tuple[int, int] = FLANGE_SIZE) -> CameraView:
        """The flange camera looking straight down from the tool.

        View centre = tool x/y, image rotation = tool yaw, scale from the pinhole model:
        ``mm_per_px = height_mm / focal_px`` (height of the camera over the table).
        """
        if not (height_mm > 0 and math.isfinite(height_mm)):
            raise ValueError(f"height over the table must be positive, got {height_mm!r}")
        return cls.looking_down((tool_x_mm, tool_y_mm), height_mm / focal_px, tool_yaw_rad, size)

    @property
    def size(self) -> tuple[int, int]:
        return (self.width_px, self.height_px)

    @property
    def mm_per_px(self) -> float:
        return float(math.sqrt(abs(np.linalg.det(self.table_from_px[:2, :2]))))

    @property
    def px_from_table(self) -> np.ndarray:
        return np.asarray(np.linalg.inv(self.table_from_px))

    def to_px(self, points_mm: np.ndarray) -> np.ndarray:
        return _apply(self.px_from_table, points_mm)

    def to_table(self, points_px: np.ndarray) -> np.ndarray:
        return _apply(self.table_from_px, points_px)

    def angle_to_image(self, angle_table_rad: float) -> float:
        """Image angle (rad, from +x toward +y in px) of a table direction."""
        d = self.px_from_table[:2, :2] @ np.array([math.cos(angle_table_rad), math.sin(angle_table_rad)])
        return math.atan2(float(d[1]), float(d[0]))


def _apply(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return np.asarray(p @ m[:2, :2].T + m[:2, 2])


@dataclass(frozen=True, slots=True)
class PlacedPart:
    """A part lying on the table: its part frame's origin at (x_mm, y_mm), turned by angle_rad."""

    part: PartGeometry
    x_mm: float
    y_mm: float
    angle_rad: float

    @classmethod
    def centred(cls, part: PartGeometry, x_mm: float, y_mm: float, angle_rad: float) -> PlacedPart:
        """The part turned by `angle_rad` with its centroid (not its frame's origin) at (x_mm, y_mm)."""
        c = polygon.rotate(np.array([part.centroid()]), angle_rad)[0]
        return cls(part, x_mm - float(c[0]), y_mm - float(c[1]), angle_rad)

    def loops_mm(self) -> list[np.ndarray]:
        """Outline then holes, in table mm."""
        loops = [self.part.outline_mm, *self.part.hole_polygons()]
        return [polygon.transform(p, self.angle_rad, (self.x_mm, self.y_mm)) for p in loops]

    def centroid_mm(self) -> tuple[float, float]:
        c = polygon.transform(np.array([self.part.centroid()]), self.angle_rad, (self.x_mm, self.y_mm))[0]
        return (float(c[0]), float(c[1]))

    def axis_angle(self) -> float:
        """The part's reference direction in the table frame (rad)."""
        return self.angle_rad + self.part.axis_angle()


@dataclass(frozen=True, slots=True)
class Lighting:
    """Levels of the scene (8-bit DN before noise) and how unevenly it is lit."""

    background: float            # empty field: the backlight, or the table
    part: float                  # the part's material
    gradient: tuple[float, float] = (0.0, 0.0)   # relative change across the image width, height
    vignetting: float = 0.0      # relative fall-off at the image corners

    @classmethod
    def backlight(cls) -> Lighting:
        """Dark part on the measuring section's backlight."""
        return cls(background=225.0, part=28.0, gradient=(0.06, -0.04), vignetting=0.08)

    @classmethod
    def room(cls) -> Lighting:
        """Bright part on the dark picking table under the room's light (no backlight on the flange)."""
        return cls(background=55.0, part=185.0, gradient=(0.12, 0.08), vignetting=0.15)


@dataclass(frozen=True, slots=True)
class Optics:
    """Blur and sensor noise of one camera."""

    blur_sigma_px: float = 1.0   # Gaussian PSF
    read_noise_dn: float = 1.5   # standard deviation at zero signal
    shot_noise_gain: float = 0.03  # noise variance added per DN of signal


def coverage(view: CameraView, parts: Sequence[PlacedPart], margin_px: int = 0
             ) -> tuple[int, int, np.ndarray]:
    """Exact area coverage of each pixel by the parts, in their common bounding box.

    Returns (x0, y0, cov): ``cov[r, c]`` is the covered fraction of pixel (x0 + c, y0 + r), 0..1.
    The box grows by `margin_px` on each side and is clipped to the image.
    """
    loops_px = []
    for placed in parts:
        # The outline counts up and its holes count down, whatever order their corners were drawn in.
        for k, loop in enumerate(placed.loops_mm()):
            px = view.to_px(loop)
            if (polygon.signed_area(px) > 0) != (k == 0):
                px = px[::-1]
            loops_px.append(px)
    if not loops_px:
        return 0, 0, np.zeros((0, 0), np.float32)
    # Cell coordinates: pixel (c, r) spans [c, c+1) x [r, r+1) (OpenCV centres are at c, r).
    cells = [loop + 0.5 for loop in loops_px]
    lo = np.floor(np.min([c.min(axis=0) for c in cells], axis=0)).astype(int) - margin_px
    hi = np.ceil(np.max([c.max(axis=0) for c in cells], axis=0)).astype(int) + margin_px
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), view.width_px), min(int(hi[1]), view.height_px)
    if x1 <= x0 or y1 <= y0:
        return 0, 0, np.zeros((0, 0), np.float32)
    # Rasterise in a box that holds every loop whole (clipping a polygon would be wrong), then cut.
    bx0, by0 = int(lo[0]), int(lo[1])
    bw, bh = int(hi[0]) - bx0 + 1, int(hi[1]) - by0 + 1
    full = _rasterise([c - (bx0, by0) for c in cells], bw, bh)
    cov = full[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0]
    return x0, y0, np.ascontiguousarray(cov, dtype=np.float32)


def _rasterise(loops: Sequence[np.ndarray], width: int, height: int) -> np.ndarray:
    """Exact coverage of a width x height grid of unit cells by closed loops.

    Outlines must have a positive `polygon.signed_area`, holes a negative one; loops must not overlap
    except holes inside their outline.
    """
    # Cells that no edge passes through are wholly inside or outside: a scanline fill of the cell
    # centres decides them (a centre is then at least half a cell from every edge, far beyond the
    # fill's 1/256-cell precision). Only the cells an edge crosses need the exact area.
    cover = np.zeros((height, width), np.uint8)
    shift = 8
    fixed = [np.round((lp - 0.5) * (1 << shift)).astype(np.int32) for lp in loops]
    outer = [f for f, lp in zip(fixed, loops) if polygon.signed_area(lp) > 0]
    holes = [f for f, lp in zip(fixed, loops) if polygon.signed_area(lp) <= 0]
    cv2.fillPoly(cover, outer, 1, lineType=cv2.LINE_8, shift=shift)
    if holes:
        cv2.fillPoly(cover, holes, 0, lineType=cv2.LINE_8, shift=shift)
    out = cover.astype(np.float32)

    # Split every edge where it crosses a cell border; each piece then lies in one cell, where the
    # area to its right within the cell's row is dy * (1 - mean x offset in the cell) (font-rs).
    xa = np.concatenate([lp[:, 0] for lp in loops])
    ya = np.concatenate([lp[:, 1] for lp in loops])
    xb = np.concatenate([polygon.following(lp)[:, 0] for lp in loops])
    yb = np.concatenate([polygon.following(lp)[:, 1] for lp in loops])
    flat = ya == yb
    # Horizontal edges enclose no area, but the cells they cross are partly covered: they take the
    # running value of their row, so they are listed with empty pieces.
    hx0, hx1 = np.minimum(xa[flat], xb[flat]), np.maximum(xa[flat], xb[flat])
    h_first = np.floor(hx0).astype(np.int64)
    h_count = np.floor(np.nextafter(hx1, -np.inf)).astype(np.int64) - h_first + 1
    h_count = np.maximum(h_count, 1)
    h_start = np.repeat(np.cumsum(h_count) - h_count, h_count)
    h_ix = np.repeat(h_first, h_count) + (np.arange(int(h_count.sum())) - h_start)
    h_iy = np.repeat(np.floor(ya[flat]).astype(np.int64), h_count)
    xa, ya, xb, yb = xa[~flat], ya[~flat], xb[~flat], yb[~flat]
    dx, dy = xb - xa, yb - ya
    edges = np.arange(len(xa))

    def crossings(a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lo = np.floor(np.minimum(a, a + d)) + 1
        hi = np.ceil(np.maximum(a, a + d)) - 1
        count = np.maximum(hi - lo + 1, 0).astype(np.int64)
        count[d == 0] = 0
        idx = np.repeat(edges, count)
        start = np.repeat(np.cumsum(count) - count, count)
        k = np.repeat(lo, count) + (np.arange(idx.size) - start)
        return idx, (k - a[idx]) / d[idx]

    ex, tx = crossings(xa, dx)
    ey, ty = crossings(ya, dy)
    e_all = np.concatenate([edges, edges, ex, ey])
    t_all = np.concatenate([np.zeros(len(edges)), np.ones(len(edges)), tx, ty])
    order = np.lexsort((t_all, e_all))
    e_s, t_s = e_all[order], t_all[order]
    same = e_s[1:] == e_s[:-1]
    e_p, t0, t1 = e_s[:-1][same], t_s[:-1][same], t_s[1:][same]
    xm = xa[e_p] + 0.5 * (t0 + t1) * dx[e_p]
    ym = ya[e_p] + 0.5 * (t0 + t1) * dy[e_p]
    d = (t1 - t0) * dy[e_p]
    ix, iy = np.floor(xm).astype(np.int64), np.floor(ym).astype(np.int64)
    inside = d * (1.0 - (xm - ix))
    ix, iy = np.concatenate([ix, h_ix]), np.concatenate([iy, h_iy])
    d = np.concatenate([d, np.zeros(len(h_ix))])
    inside = np.concatenate([inside, np.zeros(len(h_ix))])

    # Per crossed cell, and per cell next to one (the scanline fill also marks cells that an edge
    # only passes near): the winding of everything to its left in its row, plus its own pieces.
    stride = width + 2                                 # a spare column on each side of every row
    key = iy * stride + (ix + 1)
    ring = (np.arange(-1, 2)[:, None] * stride + np.arange(-1, 2)[None, :]).ravel()
    near = np.unique((np.unique(key)[:, None] + ring[None, :]).ravel())
    rows_n, cols_n = near // stride, near % stride - 1
    near = near[(rows_n >= 0) & (rows_n < height) & (cols_n >= 0) & (cols_n < width)]
    keys = np.concatenate([key, near])
    d = np.concatenate([d, np.zeros(len(near))])
    inside = np.concatenate([inside, np.zeros(len(near))])
    cells, inverse = np.unique(keys, return_inverse=True)
    cell_d = np.bincount(inverse, weights=d, minlength=len(cells))
    cell_in = np.bincount(inverse, weights=inside, minlength=len(cells))
    rows = cells // stride
    total = np.concatenate(([0.0], np.cumsum(cell_d)))
    running = total[:-1]                               # sum of d over earlier cells in key order
    before = total[np.searchsorted(cells, rows * stride)]
    # Loops counter-clockwise with y up accumulate negative area here: the sign is flipped.
    value = -((running - before) + cell_in)
    out[rows, cells % stride - 1] = np.clip(value, 0.0, 1.0)
    return out


@lru_cache(maxsize=4)
def _illumination(width: int, height: int, lighting: Lighting) -> np.ndarray:
    u = (np.arange(width, dtype=np.float32) - (width - 1) / 2) / width
    v = (np.arange(height, dtype=np.float32) - (height - 1) / 2) / height
    gx, gy = lighting.gradient
    field = 1.0 + gx * u[None, :] + gy * v[:, None]
    r2 = (u[None, :] ** 2 + v[:, None] ** 2) / 0.5
    field = np.asarray(field * (1.0 - lighting.vignetting * r2), dtype=np.float32)
    field.setflags(write=False)
    return field


@lru_cache(maxsize=4)
def _empty_scene(width: int, height: int, lighting: Lighting, optics: Optics) -> tuple[np.ndarray, np.ndarray]:
    """The lit field with no part in it, and its noise standard deviation per pixel (cached)."""
    clean = _illumination(width, height, lighting) * np.float32(lighting.background)
    sd = _noise_sd(clean, optics)
    clean.setflags(write=False)
    sd.setflags(write=False)
    return clean, sd


def _noise_sd(clean: np.ndarray, optics: Optics) -> np.ndarray:
    # Photon shot noise has a variance proportional to the signal; read noise adds a floor (EMVA 1288).
    return np.asarray(np.sqrt(np.float32(optics.read_noise_dn ** 2) + np.float32(optics.shot_noise_gain) * clean),
                      dtype=np.float32)


# 256 equiprobable levels of a unit Gaussian: looking random bytes up in it gives Gaussian noise at a
# fraction of the cost of drawing floats, which keeps a full Mako frame within the simulation budget.
_QUANTILES = np.array([[NormalDist().inv_cdf((k + 0.5) / 256) for k in range(256)]], dtype=np.float32)
_QUANTILES /= np.float32(np.sqrt(np.mean(_QUANTILES.astype(np.float64) ** 2)))


def render(view: CameraView, parts: Sequence[PlacedPart], lighting: Lighting, optics: Optics,
           rng: np.random.Generator) -> np.ndarray:
    """One 8-bit mono frame of `parts` as the camera of `view` sees them."""
    w, h = view.size
    base, base_sd = _empty_scene(w, h, lighting, optics)
    draws = np.frombuffer(rng.bytes(w * h), dtype=np.uint8).reshape(h, w)
    unit = cv2.LUT(draws, _QUANTILES)
    frame = cv2.multiply(unit, base_sd)
    cv2.add(frame, base, dst=frame)
    sigma = float(optics.blur_sigma_px)
    margin = math.ceil(4.0 * sigma) + 2 if sigma > 0 else 1
    x0, y0, cov = coverage(view, parts, margin_px=margin)
    if cov.size:
        if sigma > 0:
            cov = cv2.GaussianBlur(cov, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_CONSTANT)
        rows, cols = slice(y0, y0 + cov.shape[0]), slice(x0, x0 + cov.shape[1])
        field = _illumination(w, h, lighting)[rows, cols]
        clean = field * (np.float32(lighting.background) + np.float32(lighting.part - lighting.background) * cov)
        frame[rows, cols] = clean + _noise_sd(clean, optics) * unit[rows, cols]
    cv2.max(frame, 0.0, dst=frame)
    return cv2.convertScaleAbs(frame)         # rounds to nearest and saturates at 255
