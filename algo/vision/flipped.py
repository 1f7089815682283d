"""A part lying upside down: its top view is the drawing mirrored.

For a part with a mirror symmetry (a plain bracket, the equal-armed L) the mirror image is the part
itself turned, so lying upside down is not visible and not a defect of the view. An asymmetric
(chiral) part's mirror image is no rotation of it: the vision must then say `flipped`, not
`unknown_shape` (issue 19), since the part is the catalog's, only the wrong way up.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np

from algo import polygon
from catalog.parts import HoleSpec, PartSpec


def mirrored(spec: PartSpec) -> PartSpec:
    """`spec` seen from below: x -> -x in its part frame (the corners' order reversed, so the
    outline keeps its turning sense)."""
    outline = None if spec.outline_mm is None else tuple((-x, y) for x, y in reversed(spec.outline_mm))
    holes = tuple(HoleSpec(-h.x_mm, h.y_mm, h.diameter_mm) for h in spec.holes)
    return replace(spec, outline_mm=outline, holes=holes)


@lru_cache(maxsize=64)
def _chiral(outline: tuple[tuple[float, float], ...] | None, round_outline: bool,
            holes: tuple[tuple[float, float, float], ...]) -> bool:
    pts = np.array(outline, dtype=float).reshape(-1, 2) if outline is not None else np.zeros((0, 2))
    hole_xy = np.array([h[:2] for h in holes], dtype=float).reshape(-1, 2)
    hole_d = np.array([h[2] for h in holes], dtype=float)
    if round_outline:
        centre = np.zeros(2)
    else:
        m = polygon.moments(pts)
        centre = np.array([m.cx, m.cy])
    size = max(float(np.ptp(np.concatenate([pts, hole_xy]), axis=0).max()) if len(pts) + len(hole_xy) else 1.0, 1.0)
    eps = 1e-4 * size
    # A mirror axis runs through the centroid and through a corner, an edge's middle or a hole.
    marks = [*pts, *(0.5 * (pts + polygon.following(pts)) if len(pts) else []), *hole_xy]
    angles = {0.0}
    for p in marks:
        v = np.asarray(p) - centre
        if np.hypot(*v) > eps:
            angles.add(round(math.atan2(v[1], v[0]) % math.pi, 9))
    for a in angles:
        c, s = math.cos(2 * a), math.sin(2 * a)
        reflect = np.array([[c, s], [s, -c]])           # reflection across the line at angle a
        if len(pts):
            r = (pts - centre) @ reflect.T + centre
            d = np.sqrt(((r[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2))
            if not (d.min(axis=1) < eps).all():
                continue
        if len(hole_xy):
            r = (hole_xy - centre) @ reflect.T + centre
            d = np.sqrt(((r[:, None, :] - hole_xy[None, :, :]) ** 2).sum(axis=2))
            j = d.argmin(axis=1)
            if not ((d.min(axis=1) < eps) & (np.abs(hole_d[j] - hole_d) < eps)).all():
                continue
        return False
    return True


def is_chiral(spec: PartSpec) -> bool:
    """True when no mirror line maps the drawing (outline and holes) onto itself."""
    return _chiral(spec.outline_mm, spec.circle_diameter_mm is not None,
                   tuple((h.x_mm, h.y_mm, h.diameter_mm) for h in spec.holes))
