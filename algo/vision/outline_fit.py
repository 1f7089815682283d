"""A part's outline rebuilt with sharp corners: one least-squares line per drawn edge, then corners.

Blur rounds every corner of a part's image (a convex corner's half-level contour cuts inside it, a
concave one's — the inside corner of an L — fills it), so extents and moments taken from the raw
contour are off wherever a corner decides them. Knowing from the registered drawing which edge
each sub-pixel point belongs to, each edge gets a line fitted through its points away from the
corners, and neighbouring lines are intersected: the corners come back to where the material
edges meet. Two passes: the first assigns points by the drawing (a defective part's edges may sit
a millimetre off), the second by the corners just found, with a margin of three blur widths.
A round part gets a blur-corrected circle instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from algo import polygon
from algo.vision.features import blur_corrected_circle
from algo.vision.fits import Circle, Line, fit_line, intersect
from algo.vision.shape_match import Pose
from catalog.parts import PartSpec

_MIN_POINTS_PER_EDGE = 6


@dataclass(frozen=True, eq=False)
class FittedOutline:
    """The outline as measured, top-view mm."""

    corners_mm: np.ndarray          # (N, 2) polygon (a round part: a fine regular polygon)
    circle: Circle | None           # set for a round part
    rms_mm: float                   # of the edge points about their lines / circle


def fit_outline(spec: PartSpec, pose: Pose, edges_mm: np.ndarray, sigma_mm: float,
                mm_per_px: float) -> FittedOutline | None:
    """Rebuild the outline of `spec` from its edge points; None when an edge has too few points."""
    if spec.circle_diameter_mm is not None:
        circle = blur_corrected_circle(edges_mm, sigma_mm)
        if circle is None:
            return None
        corners = polygon.circle_polygon((circle.cx, circle.cy), 2.0 * circle.r)
        return FittedOutline(corners, circle, circle.rms)
    corners = pose.apply(spec.outline)
    gate = 0.5 * spec.shape_tolerance_mm + 0.5
    fitted: list[Line] | None = None
    for margin in (1.0 + 3.0 * sigma_mm + 2.0 * mm_per_px, 3.0 * sigma_mm + 2.0 * mm_per_px):
        fitted = _fit_edges(corners, edges_mm, gate, margin, floor=0.5 * mm_per_px)
        if fitted is None:
            return None
        new_corners = _corners(fitted)
        if new_corners is None:
            return None
        corners = new_corners
        gate = 0.5 * spec.shape_tolerance_mm
    assert fitted is not None
    rms = float(np.sqrt(np.mean([ln.rms ** 2 for ln in fitted])))
    return FittedOutline(corners, None, rms)


def _fit_edges(corners: np.ndarray, pts: np.ndarray, gate: float, margin: float,
               floor: float) -> list[Line] | None:
    nearest, edge = polygon.nearest_on_boundary(corners, pts)
    dist = np.hypot(*(pts - nearest).T)
    a = corners[edge]
    b = polygon.following(corners)[edge]
    length = np.hypot(*(b - a).T)
    along = ((pts - a) * (b - a)).sum(axis=1) / np.maximum(length, 1e-12)
    usable = (dist < gate) & (along > margin) & (along < length - margin)
    lines: list[Line] = []
    for i in range(len(corners)):
        mine = pts[usable & (edge == i)]
        if len(mine) < _MIN_POINTS_PER_EDGE:
            return None
        line = fit_line(mine, floor=floor)
        if line is None:
            return None
        lines.append(line)
    return lines


def _corners(lines: list[Line]) -> np.ndarray | None:
    corners = []
    for i in range(len(lines)):
        meet = intersect(lines[i - 1], lines[i])
        if meet is None:
            return None
        corners.append(meet)
    return np.array(corners)
