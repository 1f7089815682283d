"""Flat parts on a backlight or a table, seen from above, by the second image model.

The same scene description as the first model (`CameraView`, `PlacedPart`, `Lighting`, `Optics`) so
a simulated camera or a benchmark can render one scene with either; the image is formed otherwise:

1. each part's outline gets rounded corners (`Look.corner_radius_mm`), holes stay round;
2. coverage by scanlines: 16 sample rows per pixel, on each the exact covered length per pixel
   between the even-odd crossings, averaged over the rows;
3. surfaces: a backlight's diffuser grain, or a woven table cloth; brushed metal on a lit part;
4. the whole frame through a PSF (Gaussian x defocus disc x motion path), then cos^4 vignetting and
   a light gradient, then Poisson electrons, read noise, 8-bit saturation and optionally JPEG.

What each frame looks like beyond the given `Lighting` and `Optics` is drawn from the generator
within the ranges of `Look`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from worlds.imaging.camera_model.outline import rounded
from worlds.imaging.camera_model.sensor import Lens, Sensor, illumination
from worlds.imaging.camera_model.textures import brushed, smooth_noise, woven
from worlds.imaging.render import CameraView, Lighting, Optics, PlacedPart

SUPERSAMPLE = 16                               # sample rows per pixel


@dataclass(frozen=True, slots=True)
class Look:
    """Ranges the per-frame extras are drawn from (uniform)."""

    corner_radius_mm: tuple[float, float] = (0.3, 1.5)
    defocus_radius_px: tuple[float, float] = (0.3, 1.2)
    motion_px: tuple[float, float] = (0.0, 0.0)         # the flange camera: see `for_view`
    table_texture: tuple[float, float] = (0.08, 0.2)    # woven cloth, relative amplitude
    diffuser_grain: float = 0.01
    metal_texture: float = 0.04
    full_well_e: float = 6000.0
    jpeg_quality: int | None = None

    @classmethod
    def for_view(cls, view: CameraView) -> Look:
        """A flange webcam (coarser than 0.2 mm/px here): MJPEG and a little motion while it settles."""
        if view.mm_per_px > 0.2:
            return cls(motion_px=(0.0, 1.2), jpeg_quality=92, full_well_e=4000.0)
        return cls()


def coverage(size: tuple[int, int], loops_px: Sequence[tuple[np.ndarray, bool]], margin_px: int
             ) -> tuple[int, int, np.ndarray]:
    """Covered fraction of each pixel of a `size` (w, h) image in the loops' bounding box: (x0, y0, cov).

    `loops_px` are (points, is_hole) in image px; holes lie inside their outlines and parts do not
    overlap, so the even-odd rule cuts the holes out.
    """
    if not loops_px:
        return 0, 0, np.zeros((0, 0), np.float32)
    pts = np.concatenate([lp for lp, _ in loops_px])
    x0 = max(math.floor(pts[:, 0].min()) - margin_px, 0)
    y0 = max(math.floor(pts[:, 1].min()) - margin_px, 0)
    x1 = min(math.ceil(pts[:, 0].max()) + margin_px + 1, size[0])
    y1 = min(math.ceil(pts[:, 1].max()) + margin_px + 1, size[1])
    if x1 <= x0 or y1 <= y0:
        return 0, 0, np.zeros((0, 0), np.float32)
    s = SUPERSAMPLE
    h, w = y1 - y0, x1 - x0
    # x exact, y sampled: pixel row c spans [c - 0.5, c + 0.5); its s sample rows sit at
    # c - 0.5 + (j + 0.5) / s, which is sample row c * s + j in Y = (y - y0 + 0.5) * s - 0.5.
    xa, ya, xb, yb = [], [], [], []
    for lp, _ in loops_px:
        f = np.asarray(lp, float) - (x0, y0) + 0.5
        f[:, 1] = f[:, 1] * s - 0.5
        nxt = np.concatenate([f[1:], f[:1]])
        xa.append(f[:, 0])
        ya.append(f[:, 1])
        xb.append(nxt[:, 0])
        yb.append(nxt[:, 1])
    ax, ay, bx, by = (np.concatenate(v) for v in (xa, ya, xb, yb))
    cov = _row_coverage(ax, ay, bx, by, h * s, w).reshape(h, s, w).mean(axis=1)
    return x0, y0, np.clip(cov, 0.0, 1.0).astype(np.float32)


def _row_coverage(ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray, rows: int,
                  cols: int) -> np.ndarray:
    """Covered length of each pixel along sample rows, by the even-odd rule; (rows, cols) float32.

    Coordinates: x in pixel-edge units (pixel c spans [c, c + 1)), y in sample rows (integer y is
    a row). Every edge crossing of a row is listed (half-open in y so a corner on a row counts
    once) and the crossings of a row sorted; between the 1st and 2nd, 3rd and 4th ... the row is
    inside. A span [a, b) adds exactly its length to each pixel it passes: a running sum over
    the row of +(1 - frac a), +frac a at its start and the same negated at its end.
    """
    lo, hi = np.minimum(ay, by), np.maximum(ay, by)
    first = np.maximum(np.ceil(lo).astype(np.int64), 0)
    last = np.minimum(np.ceil(hi).astype(np.int64) - 1, rows - 1)     # rows r with lo <= r < hi
    n = np.maximum(last - first + 1, 0)
    edge = np.repeat(np.arange(len(ax)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    r = np.repeat(first, n) + (np.arange(int(n.sum())) - start)
    t = (r - ay[edge]) / (by[edge] - ay[edge])
    x = np.clip(ax[edge] + t * (bx[edge] - ax[edge]), 0.0, cols)
    order = np.lexsort((x, r))
    r, x = r[order], x[order]
    diff = np.zeros((rows, cols + 2), np.float64)
    if len(r) >= 2:
        # Crossings pair up within each row (closed loops cross every row an even number of times).
        for ends, sign in ((x[0::2], 1.0), (x[1::2], -1.0)):
            cell = np.floor(ends).astype(np.int64)
            frac = ends - cell
            np.add.at(diff, (r[0::2], cell), sign * (1.0 - frac))
            np.add.at(diff, (r[0::2], cell + 1), sign * frac)
    return np.cumsum(diff[:, :cols], axis=1).astype(np.float32)


def part_loops_px(view: CameraView, placed: PlacedPart, corner_radius_mm: float) -> list[tuple[np.ndarray, bool]]:
    """Outline (rounded unless it is a disc) and holes of one placed part, in image px."""
    loops = placed.loops_mm()
    outline = loops[0]
    if placed.part.circle_diameter_mm is None:
        outline = rounded(outline, corner_radius_mm)
    return [(view.to_px(outline), False)] + [(view.to_px(h), True) for h in loops[1:]]


def render(view: CameraView, parts: Sequence[PlacedPart], lighting: Lighting, optics: Optics,
           rng: np.random.Generator, look: Look | None = None) -> np.ndarray:
    """One 8-bit mono frame of `parts` (drop-in for `worlds.imaging.render.render`)."""
    look = look or Look.for_view(view)
    w, h = view.size
    backlit = lighting.background > lighting.part
    lens = Lens(sigma_px=max(0.3, 0.85 * optics.blur_sigma_px),
                defocus_radius_px=float(rng.uniform(*look.defocus_radius_px)),
                motion_px=float(rng.uniform(*look.motion_px)),
                motion_angle_rad=float(rng.uniform(0.0, math.pi)))
    # The empty field: a backlight's diffuser, or the table's cloth under the room light.
    if backlit:
        field = lighting.background * (1.0 + look.diffuser_grain * smooth_noise((h, w), 2.0, rng))
    else:
        amp = float(rng.uniform(*look.table_texture))
        pitch = float(rng.uniform(1.5, 3.0)) / view.mm_per_px * 0.25
        field = lighting.background * (1.0 + amp * woven((h, w), max(pitch, 2.5), float(rng.uniform(0, math.pi)), rng))
    scene = np.asarray(field, dtype=np.float32)
    margin = 4
    loops: list[tuple[np.ndarray, bool]] = []
    for placed in parts:
        loops += part_loops_px(view, placed, float(rng.uniform(*look.corner_radius_mm)))
    x0, y0, cov = coverage(view.size, loops, margin)
    if cov.size:
        rows, cols = slice(y0, y0 + cov.shape[0]), slice(x0, x0 + cov.shape[1])
        if backlit:
            # An opaque part over the backlight: only a little stray light on its face.
            surface = np.full(cov.shape, lighting.part, np.float32)
        else:
            grain = brushed(cov.shape, float(rng.uniform(0, math.pi)), rng)
            surface = lighting.part * (1.0 + look.metal_texture * grain)
        scene[rows, cols] = scene[rows, cols] * (1.0 - cov) + surface * cov
    blurred = lens.apply(scene)
    focal = 1.0 / max(view.mm_per_px, 1e-9)         # only the shape of the fall-off matters here
    lit = blurred * illumination((w, h), focal, lighting.gradient, lighting.vignetting,
                                 float(rng.uniform(0.0, 2.0 * math.pi)))
    sensor = Sensor(full_well_e=look.full_well_e, read_noise_dn=optics.read_noise_dn, jpeg_quality=look.jpeg_quality)
    return sensor.expose(lit, rng)
