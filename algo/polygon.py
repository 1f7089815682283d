"""Plane polygon geometry shared by the part catalog, the camera simulator and the vision code.

A polygon is an ``(N, 2)`` float array of corners, implicitly closed (the last corner joins the
first), in any consistent unit (mm in the catalog, px in an image). Area moments are those of the
filled polygon, from Green's theorem over the edges (the shoelace formula and its second-order
form, e.g. Steger, "On the calculation of arbitrary moments of polygons", 1996), so they are exact
for any simple polygon and need no raster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# Below this ratio of the principal second moments a shape has no usable major axis: a disc, a
# square, a regular polygon (their inertia is the same in every direction, so the axis angle is
# decided by noise). Such shapes get their orientation from features instead.
ISOTROPIC_RATIO = 0.95


@dataclass(frozen=True, slots=True)
class AreaMoments:
    """Area, centroid and central second moments of a filled polygon."""

    area: float
    cx: float
    cy: float
    mu20: float     # integral of (x - cx)^2 over the area
    mu11: float     # integral of (x - cx)(y - cy)
    mu02: float     # integral of (y - cy)^2

    def major_axis(self) -> float:
        """Angle (rad, from +x toward +y) of the axis of least inertia, in (-pi/2, pi/2]."""
        return 0.5 * math.atan2(2.0 * self.mu11, self.mu20 - self.mu02)

    def inertia_ratio(self) -> float:
        """Minor over major principal second moment, 0..1 (1: no preferred direction)."""
        mean = 0.5 * (self.mu20 + self.mu02)
        half = math.hypot(0.5 * (self.mu20 - self.mu02), self.mu11)
        big, small = mean + half, mean - half
        return small / big if big > 0 else 1.0

    def is_isotropic(self) -> bool:
        return self.inertia_ratio() >= ISOTROPIC_RATIO


def following(points: np.ndarray) -> np.ndarray:
    """Each corner's successor around the loop (``np.roll(points, -1, axis=0)``, without its cost)."""
    return np.concatenate((points[1:], points[:1]))


def as_polygon(points: object) -> np.ndarray:
    """An ``(N, 2)`` float64 copy of `points` (any nested sequence or array of pairs)."""
    arr = np.asarray(points, dtype=float).reshape(-1, 2)
    return arr.copy()


def signed_area(poly: np.ndarray) -> float:
    """Positive when the corners run counter-clockwise in a frame with y up (x toward y)."""
    x, y = poly[:, 0], poly[:, 1]
    nxt = following(poly)
    return 0.5 * float(np.dot(x, nxt[:, 1]) - np.dot(nxt[:, 0], y))


def moments(poly: np.ndarray) -> AreaMoments:
    """Area moments of the filled polygon (orientation of the corners does not matter)."""
    # Shift to the first corner first: the second-order sums cancel badly far from the origin.
    origin = poly.mean(axis=0)
    p = poly - origin
    x0, y0 = p[:, 0], p[:, 1]
    nxt = following(p)
    x1, y1 = nxt[:, 0], nxt[:, 1]
    cross = x0 * y1 - x1 * y0
    a = 0.5 * cross.sum()
    if abs(a) < 1e-300:
        return AreaMoments(0.0, float(origin[0]), float(origin[1]), 0.0, 0.0, 0.0)
    mx = (cross * (x0 + x1)).sum() / 6.0
    my = (cross * (y0 + y1)).sum() / 6.0
    ixx = (cross * (x0 * x0 + x0 * x1 + x1 * x1)).sum() / 12.0
    iyy = (cross * (y0 * y0 + y0 * y1 + y1 * y1)).sum() / 12.0
    ixy = (cross * (x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0)).sum() / 24.0
    cx, cy = mx / a, my / a
    sign = 1.0 if a > 0 else -1.0
    return AreaMoments(
        area=float(abs(a)),
        cx=float(cx + origin[0]),
        cy=float(cy + origin[1]),
        mu20=float(sign * (ixx - a * cx * cx)),
        mu11=float(sign * (ixy - a * cx * cy)),
        mu02=float(sign * (iyy - a * cy * cy)),
    )


def extents(points: np.ndarray, angle: float) -> tuple[float, float]:
    """Extent of `points` along the direction `angle` (rad) and along its perpendicular."""
    c, s = math.cos(angle), math.sin(angle)
    u = points[:, 0] * c + points[:, 1] * s
    v = -points[:, 0] * s + points[:, 1] * c
    return float(u.max() - u.min()), float(v.max() - v.min())


def rotate(points: np.ndarray, angle: float, about: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """`points` turned by `angle` (rad, from +x toward +y) about `about`."""
    c, s = math.cos(angle), math.sin(angle)
    d = points - np.asarray(about, dtype=float)
    return np.column_stack((c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1])) + np.asarray(about)


def transform(points: np.ndarray, angle: float, offset: tuple[float, float]) -> np.ndarray:
    """The rigid motion ``R(angle) @ p + offset`` applied to every point."""
    return rotate(points, angle) + np.asarray(offset, dtype=float)


def contains(poly: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Boolean per point: inside the filled polygon (even-odd rule; the boundary is undefined)."""
    px = points[:, 0][:, None]
    py = points[:, 1][:, None]
    x0, y0 = poly[:, 0][None, :], poly[:, 1][None, :]
    nxt = following(poly)
    x1, y1 = nxt[:, 0][None, :], nxt[:, 1][None, :]
    straddles = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    hits = straddles & (px < x_cross)
    return np.asarray(hits.sum(axis=1) % 2 == 1)


def boundary_distance(poly: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest edge of the closed polygon."""
    a = poly[None, :, :]
    b = following(poly)[None, :, :]
    p = points[:, None, :]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=2), 1e-300)
    t = np.clip(((p - a) * ab).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a + t[:, :, None] * ab
    return np.asarray(np.sqrt(((p - nearest) ** 2).sum(axis=2)).min(axis=1))


def nearest_on_boundary(poly: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point: the nearest point on the polygon's boundary and the index of that edge."""
    a = poly[None, :, :]
    b = following(poly)[None, :, :]
    p = points[:, None, :]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=2), 1e-300)
    t = np.clip(((p - a) * ab).sum(axis=2) / length2, 0.0, 1.0)
    nearest = a + t[:, :, None] * ab
    d2 = ((p - nearest) ** 2).sum(axis=2)
    edge = d2.argmin(axis=1)
    rows = np.arange(len(points))
    return nearest[rows, edge], edge


def crossing_edges(poly: np.ndarray) -> tuple[int, int] | None:
    """The first pair of non-adjacent edges that touch or cross, or None for a simple polygon."""
    n = len(poly)
    for i in range(n):
        a0, a1 = poly[i], poly[(i + 1) % n]
        for j in range(i + 1, n):
            if j == i or (j + 1) % n == i or (i + 1) % n == j:
                continue
            if _segments_meet(a0, a1, poly[j], poly[(j + 1) % n]):
                return i, j
    return None


def _segments_meet(p1: np.ndarray, p2: np.ndarray, q1: np.ndarray, q2: np.ndarray) -> bool:
    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and d1 * d2 != 0 and d3 * d4 != 0:
        return True

    def on(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float) -> bool:
        return d == 0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and \
            min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or on(p1, p2, q2, d4)


def circle_polygon(center: tuple[float, float], diameter: float, corners: int = 720) -> np.ndarray:
    """A regular polygon with the same area as the circle (counter-clockwise with y up).

    The corner radius is raised so the polygon's area equals pi r^2: with 720 corners the outline
    then stays within 5e-6 of the diameter of the circle, far below any pixel.
    """
    r = 0.5 * diameter
    step = 2.0 * math.pi / corners
    r_corner = r * math.sqrt(step / math.sin(step))
    t = np.arange(corners) * step
    return np.column_stack((center[0] + r_corner * np.cos(t), center[1] + r_corner * np.sin(t)))


def wrap_angle(angle: float, period: float = 2.0 * math.pi) -> float:
    """`angle` reduced to [-period/2, period/2)."""
    return (angle + 0.5 * period) % period - 0.5 * period
