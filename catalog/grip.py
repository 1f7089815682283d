"""Where a suction cup can hold a part: on flat material, clear of every edge and hole.

A vacuum cup seals only when its whole lip rests on the part (piCOBOT ejector, seed 004 section 3):
over a hole or hanging over an edge it leaks and the vacuum switch never closes. The station grips a
catalog part at a point chosen once from its drawing (the QC world's feeder keeps its defects, an
extra hole say, clear of the same point, so a defective part can still be carried to the reject bin):
its area centroid when the cup fits there, else the point nearest the centroid where it does, so a
held part hangs almost centred under the tool (the measuring camera then sees it near its optical
axis, where seed 004 section 5 found the accuracy best).

All lengths in mm, in the part frame of `catalog.parts`.
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from algo import polygon
from catalog.parts import PartGeometry, PartSpec

# Raster step of the search: far finer than the cup (a few mm) and than a robot's repeatability.
_STEP_MM = 0.1


def seal_clearance(part: PartGeometry, point: tuple[float, float]) -> float:
    """Distance (mm) from `point` to the nearest edge of the part's material; negative off the part.

    Off the outline or inside a hole the distance is reported negative, so ``clearance >= cup radius``
    is the whole test of a seal.
    """
    p = np.array([point], dtype=float)
    outline = part.outline_mm
    edge = float(polygon.boundary_distance(outline, p)[0])
    if part.circle_diameter_mm is not None:
        edge = 0.5 * part.circle_diameter_mm - math.hypot(point[0], point[1])
    elif not bool(polygon.contains(outline, p)[0]):
        return -edge
    clearance = edge
    for hole in part.holes:
        clearance = min(clearance, math.hypot(point[0] - hole.x_mm, point[1] - hole.y_mm) - 0.5 * hole.diameter_mm)
    return clearance


def material_distance(part: PartGeometry, step_mm: float = _STEP_MM) -> tuple[np.ndarray, np.ndarray]:
    """Distance to the nearest edge or hole over a raster of the part, and the raster's origin (mm).

    ``dist[r, c]`` belongs to the point ``origin + (c, r) * step_mm``.
    """
    outline = part.outline_mm
    lo = outline.min(axis=0) - 1.0
    hi = outline.max(axis=0) + 1.0
    cols, rows = (np.ceil((hi - lo) / step_mm).astype(int) + 1).tolist()
    mask = np.zeros((rows, cols), np.uint8)
    shift = 4

    def fixed(points: np.ndarray) -> np.ndarray:
        return np.round((points - lo) / step_mm * (1 << shift)).astype(np.int32)

    cv2.fillPoly(mask, [fixed(outline)], 1, cv2.LINE_8, shift)
    for hole in part.hole_polygons():
        cv2.fillPoly(mask, [fixed(hole)], 0, cv2.LINE_8, shift)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * np.float32(step_mm)
    return dist, lo


def nearest_grip(part: PartGeometry, target: tuple[float, float], cup_diameter_mm: float,
                 margin_mm: float) -> tuple[float, float] | None:
    """The point nearest `target` where a cup of `cup_diameter_mm` rests on material with `margin_mm`
    to spare, or None when the part has no such point."""
    need = 0.5 * cup_diameter_mm + margin_mm
    if seal_clearance(part, target) >= need:
        return (float(target[0]), float(target[1]))
    dist, origin = material_distance(part)
    # The raster's distances are good to about a step: take candidates with a step to spare and
    # confirm each with the exact clearance, nearest first.
    rows, cols = np.nonzero(dist >= need - _STEP_MM)
    xy = origin + np.column_stack((cols, rows)) * _STEP_MM
    order = np.argsort(np.hypot(xy[:, 0] - target[0], xy[:, 1] - target[1]), kind="stable")
    for i in order[:2000]:
        point = (float(xy[i, 0]), float(xy[i, 1]))
        if seal_clearance(part, point) >= need:
            return point
    return None


@lru_cache(maxsize=64)
def default_grip(spec: PartSpec, cup_diameter_mm: float, margin_mm: float) -> tuple[float, float] | None:
    """Where the station grips a catalog part when its file names no grip point (see the module doc)."""
    nominal = spec.nominal
    return nearest_grip(nominal, nominal.centroid(), cup_diameter_mm, margin_mm)
