"""One part in an image seen through the catalog: which part, where, how turned, how big.

The common core of measuring and locating: refine the blob's edges (`features`), recognise and
register it (`shape_match`), rebuild its outline with sharp corners (`outline_fit`), and take the
centroid and the orientation from first- and second-order area moments (seed 004, section 2,
step 5), the orientation's half turn settled by the registered drawing.

All coordinates are the catalog's top view (mm); see `plane.py` for how they relate to the image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from algo import polygon
from algo.vision.features import PartFeatures, measure_blob, with_precise_holes
from algo.vision.outline_fit import FittedOutline, fit_outline
from algo.vision.plane import ImagePlane
from algo.vision.segment import Blob
from algo.vision.shape_match import ShapeMatch, holes_in_part_frame, match, rematch
from catalog.parts import Catalog


@dataclass(frozen=True, eq=False)
class PartView:
    """A blob recognised (or not) and measured, in top-view mm."""

    features: PartFeatures
    match: ShapeMatch
    fitted: FittedOutline | None        # None for an unknown shape or when an edge had no points
    outline_mm: np.ndarray              # the outline used: fitted corners or the refined contour
    centroid_mm: tuple[float, float]
    axis_angle: float                   # rad, top view: the reported direction of the part
    period: float                       # the angle is defined modulo this (rad); 0: not at all
    width_mm: float
    height_mm: float
    hole_xy_mm: np.ndarray              # holes in the part frame (an unknown shape: its axes frame)

    @property
    def part(self) -> str | None:
        return self.match.spec.name if self.match.spec is not None else None


def view_part(gray: np.ndarray, blob: Blob, plane: ImagePlane, catalog: Catalog, *,
              measuring: bool = True) -> PartView | None:
    """Measure and recognise one blob; None when its edges could not be refined.

    `measuring` = False (locating) skips what only dimensions need: sub-pixel holes and the
    sharp-cornered outline. Centroid and orientation then come from the sub-pixel contour, whose
    rounded corners move them by far less than a hundredth of a millimetre.
    """
    features = measure_blob(gray, blob, plane, precise_holes=measuring, outline_points=None if measuring else 500)
    if features is None:
        return None
    found = match(features, catalog)
    if not measuring and found.spec is not None and found.spec.isotropic and found.spec.holes \
            and not features.precise_holes:
        # A round or square part is oriented by its holes alone: those need sub-pixel centres.
        features = with_precise_holes(gray, features)
        found = rematch(found, features)
    spec, pose = found.spec, found.pose
    if spec is None or pose is None:
        return _unknown(features, found)
    fitted = fit_outline(spec, pose, features.edges_mm, features.sigma_mm, features.mm_per_px) \
        if measuring or spec.circle_diameter_mm is not None else None
    outline = fitted.corners_mm if fitted is not None else features.edges_mm
    reference = pose.angle + spec.reference_angle
    if fitted is not None and fitted.circle is not None:
        centroid = (fitted.circle.cx, fitted.circle.cy)
        width = height = 2.0 * fitted.circle.r
        axis = reference
    else:
        m = polygon.moments(outline) if fitted is not None else features.outline_moments
        centroid = (m.cx, m.cy)
        if spec.isotropic:
            axis = reference
        else:
            axis = m.major_axis()
            if math.cos(axis - reference) < 0:
                axis += math.pi
        width, height = polygon.extents(outline, axis)
        if height > width:
            width, height = height, width
    order = spec.symmetry_order
    period = 2.0 * math.pi / order if order > 0 else 0.0
    holes = holes_in_part_frame(features.holes, pose)
    return PartView(features, found, fitted, outline, centroid, axis, period, width, height, holes)


def _unknown(features: PartFeatures, found: ShapeMatch) -> PartView:
    outline = features.edges_mm
    m = features.outline_moments
    axis = m.major_axis()
    width, height = polygon.extents(outline, axis)
    if height > width:
        width, height = height, width
    holes = np.array([[h.x_mm, h.y_mm] for h in features.holes]).reshape(-1, 2)
    local = polygon.rotate(holes - (m.cx, m.cy), -axis)
    return PartView(features, found, None, outline, (m.cx, m.cy), axis, math.pi, width, height, local)


def reported_angle(view: PartView, plane: ImagePlane, *, in_image: bool) -> float:
    """The part's angle in degrees in the plane's axes (or the image's), reduced by its symmetry."""
    if view.period == 0.0:
        return 0.0
    if in_image:
        at = plane.plane_from_top_view(np.array([view.centroid_mm]))[0]
        angle = plane.angle_to_image(plane.plane_angle(view.axis_angle), (float(at[0]), float(at[1])))
    else:
        angle = plane.plane_angle(view.axis_angle)
    return math.degrees(polygon.wrap_angle(angle, view.period))


def min_blob_area_px(catalog: Catalog, plane: ImagePlane) -> float:
    """Blobs smaller than a third of the smallest catalog part are dirt, not parts."""
    smallest = min(spec.area_mm2 for spec in catalog.specs())
    return max(50.0, smallest / 3.0 / plane.mm_per_px() ** 2)
