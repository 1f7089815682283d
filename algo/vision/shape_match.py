"""Which catalog part a blob is, and how it lies: Hu-moment ordering, then a rigid registration.

Seed 004, section 2, step 4 compares each contour with the defined patterns by Hu moments
(`cv2.matchShapes`). Hu moments ignore size, they are nearly blind to the difference between a part
and its version with a corner cut, and rounded corners and blur move them, so here they only order
the candidates: a candidate must have about the right area, and then the drawing is registered onto
the measured outline (a rigid motion:
rotation candidates from the principal axis and from the hole pattern, refined by iterative closest
points with the holes as anchors). The part is the candidate whose drawing then lies closest to the
outline, and only if no stretch of the outline strays further than the part's `shape_tolerance_mm`
from it; otherwise the shape is unknown. The registration also fixes the part's orientation over
the full turn wherever the outline or the holes break the symmetry.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from algo import polygon
from algo.vision import flipped
from algo.vision.features import HoleFeature, PartFeatures
from catalog.parts import Catalog, PartSpec

# matchShapes (CONTOURS_MATCH_I1) distance at which the reported score reaches 0.
HU_LIMIT = 0.15
# A candidate's outline area may differ from the drawing by this fraction (stretched parts pass).
AREA_LIMIT = 0.15
_OUTLINE_SAMPLES = 200


@dataclass(frozen=True, slots=True)
class Pose:
    """Where a part frame lies in the top view: top = R(angle) @ part + (x, y), mm and rad."""

    angle: float
    x: float
    y: float

    def rotation(self) -> np.ndarray:
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.array([[c, -s], [s, c]])

    def apply(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.asarray(p @ self.rotation().T + (self.x, self.y))

    def inverse_apply(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2) - (self.x, self.y)
        return np.asarray(p @ self.rotation())


@dataclass(frozen=True, eq=False)
class ShapeMatch:
    """The outcome of matching one blob against the catalog."""

    spec: PartSpec | None       # None: no catalog part fits (unknown shape)
    pose: Pose | None           # part frame -> top view, for `spec`
    hu_distance: float          # matchShapes distance to `spec` (or to the nearest part)
    deviation_mm: float         # largest local distance of the outline from the registered drawing
    score: float                # 0..1, 1 = the contour's Hu moments equal the drawing's
    flipped: bool = False       # `spec` fits only mirrored: the part lies upside down (see flipped.py)
    close: tuple[tuple[str, float], ...] = ()   # (part, deviation mm) of every drawing registered, best first


def hu_distance(outline_mm: np.ndarray, spec: PartSpec) -> float:
    """`cv2.matchShapes` distance (I1) between a measured outline and the drawn one."""
    a = np.ascontiguousarray(outline_mm, dtype=np.float32).reshape(-1, 1, 2)
    b = np.ascontiguousarray(spec.outline, dtype=np.float32).reshape(-1, 1, 2)
    return float(cv2.matchShapes(a, b, cv2.CONTOURS_MATCH_I1, 0.0))


def match(features: PartFeatures, catalog: Catalog | Sequence[PartSpec]) -> ShapeMatch:
    """The catalog part `features` shows, or an unknown shape.

    Hu moments only order the candidates (a rounded or blurred outline moves them, and they cannot
    tell a part from its mirror image); what decides is the outline's distance from each drawing
    after registration, against that part's `shape_tolerance_mm`. Every part of about the right area
    is tried until one fits closely; when none fits, the mirrored drawings of the asymmetric parts
    are tried, and a fit there is the part lying upside down (`flipped`).
    """
    specs = catalog.specs() if isinstance(catalog, Catalog) else list(catalog)
    area = features.outline_moments.area
    shortlist: list[tuple[float, PartSpec]] = []
    nearest_hu = math.inf
    for spec in specs:
        d_hu = hu_distance(features.edges_mm, spec)
        nearest_hu = min(nearest_hu, d_hu)
        if abs(area / spec.area_mm2 - 1.0) <= AREA_LIMIT:
            shortlist.append((d_hu, spec))
    shortlist.sort(key=lambda item: item[0])
    tried: list[tuple[str, float]] = []
    best = _best_fit(shortlist, features, tried, mirror=False)
    if best is None:
        mirrored_list = [(d, flipped.mirrored(spec)) for d, spec in shortlist if flipped.is_chiral(spec)]
        best = _best_fit(mirrored_list, features, tried, mirror=True)
    close = tuple(sorted(tried, key=lambda item: item[1])[:4])
    if best is not None:
        return replace(best, close=close)
    return ShapeMatch(None, None, nearest_hu, math.inf, 0.0, close=close)


def _best_fit(candidates: Sequence[tuple[float, PartSpec]], features: PartFeatures,
              tried: list[tuple[str, float]], *, mirror: bool) -> ShapeMatch | None:
    best: ShapeMatch | None = None
    for d_hu, spec in candidates:
        pose, deviation = register(spec, features)
        tried.append((spec.name + (" (mirrored)" if mirror else ""), round(deviation, 4)))
        if deviation > spec.shape_tolerance_mm:
            continue
        if best is None or deviation < best.deviation_mm:
            best = ShapeMatch(spec, pose, d_hu, deviation, max(0.0, 1.0 - d_hu / HU_LIMIT), mirror)
        if deviation < 0.25 * spec.shape_tolerance_mm:
            break                 # the drawing fits closely: no other part can fit better by much
    return best


def rematch(found: ShapeMatch, features: PartFeatures) -> ShapeMatch:
    """`found` refined on new `features` of the same blob (e.g. with sub-pixel holes), from its pose."""
    if found.spec is None or found.pose is None:
        return found
    m = features.outline_moments
    holes = np.array([[h.x_mm, h.y_mm] for h in features.holes]).reshape(-1, 2)
    diameters = np.array([h.diameter_mm for h in features.holes])
    pts = _subsample(features.edges_mm, _OUTLINE_SAMPLES)
    pose = _refine(found.spec, pts, holes, diameters, found.pose, (m.cx, m.cy))
    deviation = _deviation(found.spec, features.edges_mm, pose)
    return replace(found, pose=pose, deviation_mm=deviation)


def register(spec: PartSpec, features: PartFeatures) -> tuple[Pose, float]:
    """Best rigid placement of `spec`'s drawing on the measured outline; returns (pose, deviation)."""
    pts = _subsample(features.edges_mm, _OUTLINE_SAMPLES)
    m = features.outline_moments
    nominal = spec.outline_moments
    holes = np.array([[h.x_mm, h.y_mm] for h in features.holes]).reshape(-1, 2)
    diameters = np.array([h.diameter_mm for h in features.holes])
    coarse = _subsample(pts, 60)
    starts: list[tuple[float, Pose]] = []
    for angle in _candidate_angles(spec, features):
        offset = np.array([m.cx, m.cy]) - polygon.rotate(np.array([[nominal.cx, nominal.cy]]), angle)[0]
        pose = Pose(angle, float(offset[0]), float(offset[1]))
        starts.append((_cost(spec, coarse, holes, diameters, pose), pose))
    # The principal axis and the centroid already place the drawing within a fraction of a degree;
    # only the most promising starts are worth the iterations.
    starts.sort(key=lambda item: item[0])
    # The runner-up start is refined too unless it is clearly worse (a symmetric outline whose
    # holes are what tells the two ends apart stays close until refined).
    keep = [start for cost, start in starts[:2] if cost <= 2.0 * starts[0][0] + 0.2]
    best: tuple[float, Pose] | None = None
    for start in keep:
        pose = _refine(spec, pts, holes, diameters, start, (m.cx, m.cy))
        cost = _cost(spec, pts, holes, diameters, pose)
        if best is None or cost < best[0]:
            best = (cost, pose)
    assert best is not None
    pose = best[1]
    return pose, _deviation(spec, features.edges_mm, pose)


def _candidate_angles(spec: PartSpec, features: PartFeatures) -> list[float]:
    m = features.outline_moments
    if not spec.isotropic:
        base = m.major_axis() - spec.reference_angle
        return [base, base + math.pi]
    angles: list[float] = []
    nominal = spec.outline_moments
    c_meas = np.array([m.cx, m.cy])
    c_nom = np.array([nominal.cx, nominal.cy])
    # A round or square outline: pair each measured hole with each drawn one of the same size.
    for hole in features.holes:
        v = np.array([hole.x_mm, hole.y_mm]) - c_meas
        if np.hypot(*v) < 1.0:
            continue
        for drawn in spec.holes:
            w = np.array([drawn.x_mm, drawn.y_mm]) - c_nom
            if np.hypot(*w) < 1.0 or abs(drawn.diameter_mm - hole.diameter_mm) > 0.3 * drawn.diameter_mm + 1.0:
                continue
            angles.append(math.atan2(v[1], v[0]) - math.atan2(w[1], w[0]))
    if not angles and spec.circle_diameter_mm is None:
        # No holes to go by: pair the farthest outline point with each corner of the drawing.
        far = features.edges_mm[np.argmax(np.hypot(*(features.edges_mm - c_meas).T))] - c_meas
        for corner in spec.outline - c_nom:
            angles.append(math.atan2(far[1], far[0]) - math.atan2(corner[1], corner[0]))
    return angles[:48] or [0.0]


def _refine(spec: PartSpec, pts: np.ndarray, holes: np.ndarray, diameters: np.ndarray, pose: Pose,
            centroid: tuple[float, float], iterations: int = 4) -> Pose:
    """Iterative closest points, rigid; holes paired with the nearest drawn hole weigh heavily."""
    drawn_holes = spec.hole_xy
    round_outline = spec.circle_diameter_mm is not None
    for _ in range(iterations):
        src: list[np.ndarray] = []
        dst: list[np.ndarray] = []
        weights: list[np.ndarray] = []
        if round_outline:
            # A circle's nearest points say nothing about rotation: anchor its centre instead.
            src.append(np.array([[spec.outline_moments.cx, spec.outline_moments.cy]]))
            dst.append(np.array([centroid]))
            weights.append(np.array([float(len(pts))]))
        else:
            nearest, _ = polygon.nearest_on_boundary(pose.apply(spec.outline), pts)
            src.append(pose.inverse_apply(nearest))
            dst.append(pts)
            weights.append(np.ones(len(pts)))
        if len(holes) and len(drawn_holes):
            d = _hole_distances(spec, holes, diameters, pose)
            j = d.argmin(axis=1)
            near = d[np.arange(len(drawn_holes)), j] < 5.0
            if near.any():
                src.append(drawn_holes[near])
                dst.append(holes[j[near]])
                weights.append(np.full(int(near.sum()), 0.1 * len(pts) + 1.0))
        new = _kabsch(np.concatenate(src), np.concatenate(dst), np.concatenate(weights))
        moved = abs(new.angle - pose.angle) * 100.0 + abs(new.x - pose.x) + abs(new.y - pose.y)
        pose = new
        if moved < 1e-4:
            break
    return pose


def _kabsch(src: np.ndarray, dst: np.ndarray, w: np.ndarray) -> Pose:
    """Weighted least-squares rotation and translation taking `src` onto `dst` (2D)."""
    ws = w / w.sum()
    cs, cd = ws @ src, ws @ dst
    a, b = src - cs, dst - cd
    wa = a * ws[:, None]
    sxx = float((wa * b).sum())
    sxy = float((wa[:, 0] * b[:, 1] - wa[:, 1] * b[:, 0]).sum())
    angle = math.atan2(sxy, sxx) if len(src) > 1 else 0.0
    c, s = math.cos(angle), math.sin(angle)
    return Pose(angle, float(cd[0] - (c * cs[0] - s * cs[1])), float(cd[1] - (s * cs[0] + c * cs[1])))


def outline_distance(spec: PartSpec, pose: Pose, points: np.ndarray) -> np.ndarray:
    """Distance of each top-view point from the registered drawing's outline."""
    if spec.circle_diameter_mm is not None:
        centre = pose.apply(np.zeros((1, 2)))[0]
        return np.asarray(np.abs(np.hypot(*(points - centre).T) - 0.5 * spec.circle_diameter_mm))
    return polygon.boundary_distance(pose.apply(spec.outline), points)


def _cost(spec: PartSpec, pts: np.ndarray, holes: np.ndarray, diameters: np.ndarray, pose: Pose) -> float:
    outline = float(outline_distance(spec, pose, pts).mean())
    if not spec.holes:
        return outline
    if len(holes) == 0:
        return outline + 10.0
    d = _hole_distances(spec, holes, diameters, pose).min(axis=1)
    return outline + float(np.minimum(d, 10.0).mean())


def _hole_distances(spec: PartSpec, holes: np.ndarray, diameters: np.ndarray, pose: Pose) -> np.ndarray:
    """Drawn x measured: distance of the centres plus the difference of the diameters (mm)."""
    placed = pose.apply(spec.hole_xy)
    diff = placed[:, None, :] - holes[None, :, :]
    centre = np.sqrt((diff * diff).sum(axis=2))
    return np.asarray(centre + np.abs(spec.hole_diameters[:, None] - diameters[None, :]))


def _deviation(spec: PartSpec, edges_mm: np.ndarray, pose: Pose) -> float:
    """Largest distance of the outline from the drawing held over a short stretch (5 edge points).

    The smallest distance within each run of 5 consecutive points, maximised over the outline:
    one stray point does not count, a chipped corner does.
    """
    d = outline_distance(spec, pose, edges_mm)
    run = 5
    if len(d) < run:
        return float(d.max(initial=0.0))
    wrapped = np.concatenate([d, d[: run - 1]])
    low = wrapped[: len(d)].copy()
    for k in range(1, run):
        np.minimum(low, wrapped[k: k + len(d)], out=low)
    return float(low.max())


def _subsample(points: np.ndarray, n: int) -> np.ndarray:
    if len(points) <= n:
        return points
    return points[np.linspace(0, len(points) - 1, n).astype(int)]


def holes_in_part_frame(holes: Sequence[HoleFeature], pose: Pose) -> np.ndarray:
    """Measured hole centres in the part frame of the registered drawing."""
    return pose.inverse_apply(np.array([[h.x_mm, h.y_mm] for h in holes]).reshape(-1, 2))
