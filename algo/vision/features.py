"""What one part in an image looks like in mm: its refined outline, its holes, its area moments.

Everything here is in the catalog's top view (plane mm, y flipped on a mirrored plane; see
`plane.py`), so it can be compared with the catalog directly. Holes are least-squares circles through
their sub-pixel edge points, corrected for the blur: the half-level contour of a disc of radius R
seen through a Gaussian PSF of standard deviation s lies s^2 / (2R) inside the true edge (the
Gaussian mass cut off by the curvature of the boundary), for a hole and for a round part alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from algo import polygon
from algo.vision.fits import Circle, fit_circle
from algo.vision.plane import ImagePlane
from algo.vision.segment import Blob
from algo.vision.subpixel import EdgePoints, refine_all

# Edge points refined per contour: enough for line and circle fits far below 0.01 px of noise.
_OUTLINE_POINTS = 900
_HOLE_POINTS = 400


@dataclass(frozen=True, slots=True)
class HoleFeature:
    """A measured hole: centre in top-view mm, diameter, and where it is in the image."""

    x_mm: float
    y_mm: float
    diameter_mm: float
    center_px: tuple[float, float]
    radius_px: float


@dataclass(frozen=True, eq=False)
class PartFeatures:
    """One blob measured in the top view."""

    blob: Blob
    plane: ImagePlane
    edges_px: EdgePoints            # refined points of the outer contour that fitted cleanly
    edges_mm: np.ndarray            # the same points in top-view mm, contour order
    sigma_mm: float                 # blur of the edges, along their normals
    outline_moments: polygon.AreaMoments   # of the polygon through `edges_mm`
    holes: tuple[HoleFeature, ...]
    precise_holes: bool = True      # False: holes from their pixel contours only (see `measure_blob`)

    @property
    def mm_per_px(self) -> float:
        return self.plane.mm_per_px((float(self.blob.outer[0, 0]), float(self.blob.outer[0, 1])))


def blur_corrected_circle(points_mm: np.ndarray, sigma_mm: float) -> Circle | None:
    """Circle through half-level edge points, with the radius moved out by sigma^2 / (2 r)."""
    circle = fit_circle(points_mm)
    if circle is None:
        return None
    r = circle.r + sigma_mm * sigma_mm / (2.0 * circle.r)
    return Circle(circle.cx, circle.cy, r, circle.rms, circle.used)


def measure_blob(gray: np.ndarray, blob: Blob, plane: ImagePlane, *, precise_holes: bool = True,
                 outline_points: int | None = None) -> PartFeatures | None:
    """Refine `blob`'s edges and fit its holes; None when too little of its edge could be refined.

    Without `precise_holes` a hole is only its contour's centroid and equal-area diameter: enough to
    recognise and orient a part (locating), not to measure it, unless the outline is round or square:
    then the holes alone orient the part and are refined anyway.
    """
    if not precise_holes and blob.holes:
        contour_moments = cv2.moments(blob.outer.reshape(-1, 1, 2))
        shape = polygon.AreaMoments(contour_moments["m00"], 0.0, 0.0, contour_moments["mu20"],
                                    contour_moments["mu11"], contour_moments["mu02"])
        precise_holes = shape.inertia_ratio() > 0.8
    contours = [blob.outer, *blob.holes] if precise_holes else [blob.outer]
    refined = refine_all(gray, contours, [outline_points or _OUTLINE_POINTS] + [_HOLE_POINTS] * (len(contours) - 1))
    edges = refined[0]
    good = edges.good_points()
    if len(good.xy) < max(12, len(edges.xy) // 4):
        return None
    scale = plane.mm_per_px((float(good.xy[0, 0]), float(good.xy[0, 1])))
    edges_mm = plane.to_top_view(good.xy)
    sigma_mm = float(np.median(good.sigma_px)) * scale
    moments = polygon.moments(edges_mm)
    holes = []
    for hole_edges in refined[1:]:
        hole = _measure_hole(hole_edges, plane, scale)
        if hole is not None:
            holes.append(hole)
    if not precise_holes:
        holes = [_rough_hole(contour, plane, scale) for contour in blob.holes]
    return PartFeatures(blob, plane, good, edges_mm, sigma_mm, moments, tuple(holes), precise_holes)


def with_precise_holes(gray: np.ndarray, features: PartFeatures) -> PartFeatures:
    """`features` with its holes measured on sub-pixel edges (after a rough first look)."""
    blob, plane = features.blob, features.plane
    refined = refine_all(gray, list(blob.holes), [_HOLE_POINTS] * len(blob.holes))
    holes = [h for h in (_measure_hole(e, plane, features.mm_per_px) for e in refined) if h is not None]
    return replace(features, holes=tuple(holes), precise_holes=True)


def _rough_hole(contour: np.ndarray, plane: ImagePlane, scale: float) -> HoleFeature:
    m = cv2.moments(contour.reshape(-1, 1, 2).astype(np.float32))
    area = max(m["m00"], 1e-9)
    centre_px = (m["m10"] / area, m["m01"] / area)
    centre = plane.to_top_view(np.array([centre_px]))[0]
    # The contour runs through the material's pixels around the hole, so this is a pixel or so too
    # large: plenty to pair holes with the drawing, not a measurement.
    r_px = math.sqrt(area / math.pi)
    return HoleFeature(float(centre[0]), float(centre[1]), 2.0 * r_px * scale, centre_px, r_px)


def _measure_hole(edges: EdgePoints, plane: ImagePlane, scale: float) -> HoleFeature | None:
    good = edges.good_points()
    if len(good.xy) < 8:
        # A hole a few pixels across: its contour pixels are all there is.
        good = edges
    pts_mm = plane.to_top_view(good.xy)
    sigma_mm = float(np.median(good.sigma_px)) * scale if len(good.xy) else 0.0
    circle = blur_corrected_circle(pts_mm, sigma_mm)
    if circle is None:
        return None
    centre_px = plane.from_top_view(np.array([[circle.cx, circle.cy]]))[0]
    return HoleFeature(circle.cx, circle.cy, 2.0 * circle.r, (float(centre_px[0]), float(centre_px[1])),
                       circle.r / scale)
