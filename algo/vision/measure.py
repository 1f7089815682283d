"""Measuring a part over the backlight, and the accept/reject verdict from the catalog's tolerances.

Seed 004, section 2, second vision sequence: the outer contour and the holes inside it (contour
hierarchy), their sizes, converted to mm; section 4, step 4: a part is rejected when its shape is
not in the catalog, when a hole is missing, or when a dimension is outside its tolerance. Here a
part is accepted only when its shape is known, it lies the right way up (an asymmetric part seen
mirrored is `flipped`), no hole is missing or extra, and every dimension is within tolerance; every
reason that applies is listed, and `close` says which drawings the outline was compared with.

Width and height are the extents along the part's major and minor principal axes (width >= height).
Hole positions are reported in the part frame of the catalog (for an unknown shape: in its own
principal-axes frame, origin at its centroid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from algo.vision.part_view import PartView, min_blob_area_px, reported_angle, view_part
from algo.vision.plane import ImagePlane
from algo.vision.segment import segment
from catalog.parts import Catalog, PartSpec

NO_PART = "no_part"
UNKNOWN_SHAPE = "unknown_shape"
WIDTH_OUT = "width_out_of_tolerance"
HEIGHT_OUT = "height_out_of_tolerance"
HOLE_MISSING = "hole_missing"
HOLE_EXTRA = "hole_extra"
HOLE_DIAMETER_OUT = "hole_diameter_out_of_tolerance"
FLIPPED = "flipped"                   # an asymmetric catalog part lying upside down (its mirror image)
REASONS = (NO_PART, UNKNOWN_SHAPE, FLIPPED, WIDTH_OUT, HEIGHT_OUT, HOLE_MISSING, HOLE_EXTRA, HOLE_DIAMETER_OUT)


@dataclass(frozen=True, slots=True)
class MeasuredHole:
    x_mm: float
    y_mm: float
    diameter_mm: float
    drawn: int | None = None              # index of the catalog hole it was taken as, if any
    center_px: tuple[float, float] = (0.0, 0.0)
    radius_px: float = 0.0


@dataclass(frozen=True, eq=False)
class Measurement:
    """What the measuring camera saw of one part, and the verdict."""

    part: str | None
    verdict: str                          # "accept" | "reject"
    reasons: tuple[str, ...]
    width_mm: float | None = None
    height_mm: float | None = None
    holes: tuple[MeasuredHole, ...] = ()
    center_px: tuple[float, float] | None = None
    angle_deg: float | None = None
    # For drawing and for callers that want more than the JSON:
    outline_px: np.ndarray | None = field(default=None, repr=False)
    box_px: np.ndarray | None = field(default=None, repr=False)   # extents rectangle, 4 corners
    spec: PartSpec | None = field(default=None, repr=False)
    close: tuple[tuple[str, float], ...] = ()   # catalog drawings tried: (part, outline deviation mm)

    @property
    def accepted(self) -> bool:
        return self.verdict == "accept"

    def to_json(self) -> dict[str, Any]:
        return {
            "part": self.part,
            "verdict": self.verdict,
            "reasons": list(self.reasons),
            "width_mm": _round(self.width_mm, 4),
            "height_mm": _round(self.height_mm, 4),
            "holes": [{"x_mm": round(h.x_mm, 4), "y_mm": round(h.y_mm, 4), "diameter_mm": round(h.diameter_mm, 4)}
                      for h in self.holes],
            "center_px": [round(self.center_px[0], 3), round(self.center_px[1], 3)] if self.center_px else None,
            "angle_deg": _round(self.angle_deg, 3),
            "close": [{"part": name, "deviation_mm": round(d, 3)} for name, d in self.close if math.isfinite(d)],
        }


def _round(value: float | None, digits: int) -> float | None:
    return None if value is None else round(value, digits)


def no_part() -> Measurement:
    return Measurement(None, "reject", (NO_PART,))


def measure(image: np.ndarray, catalog: Catalog, plane: ImagePlane) -> Measurement:
    """Measure the part in `image` (one part, whole in view) and judge it against `catalog`."""
    seg = segment(image, min_area_px=min_blob_area_px(catalog, plane))
    if not seg.blobs:
        return no_part()
    blob = max(seg.blobs, key=lambda b: b.area_px)
    if blob.touches_border:
        return no_part()                  # not wholly in view: nothing to measure
    view = view_part(seg.gray, blob, plane, catalog)
    if view is None:
        return no_part()
    return judge(view, plane)


def judge(view: PartView, plane: ImagePlane) -> Measurement:
    """The verdict on a measured part, with every reason that applies."""
    spec = view.match.spec
    centre_px = plane.from_top_view(np.array([view.centroid_mm]))[0]
    angle = reported_angle(view, plane, in_image=True)
    outline_px = plane.from_top_view(view.outline_mm)
    box_px = plane.from_top_view(_box(view))
    if spec is None:
        loose = tuple(sorted((MeasuredHole(float(x), float(y), h.diameter_mm, None, h.center_px, h.radius_px)
                              for (x, y), h in zip(view.hole_xy_mm, view.features.holes)),
                             key=lambda h: (h.x_mm, h.y_mm)))
        return Measurement(None, "reject", (UNKNOWN_SHAPE,), view.width_mm, view.height_mm, loose,
                           (float(centre_px[0]), float(centre_px[1])), angle, outline_px, box_px, None,
                           view.match.close)
    reasons: list[str] = [FLIPPED] if view.match.flipped else []
    if abs(view.width_mm - spec.width_mm) > spec.tolerance_mm:
        reasons.append(WIDTH_OUT)
    if abs(view.height_mm - spec.height_mm) > spec.tolerance_mm:
        reasons.append(HEIGHT_OUT)
    pairs = pair_holes(spec, view.hole_xy_mm)
    measured = view.features.holes
    holes: list[MeasuredHole] = []
    for j, i in sorted(pairs.items()):
        x, y = view.hole_xy_mm[i]
        holes.append(MeasuredHole(float(x), float(y), measured[i].diameter_mm, j, measured[i].center_px,
                                  measured[i].radius_px))
    extra = [i for i in range(len(measured)) if i not in pairs.values()]
    for i in extra:
        x, y = view.hole_xy_mm[i]
        holes.append(MeasuredHole(float(x), float(y), measured[i].diameter_mm, None, measured[i].center_px,
                                  measured[i].radius_px))
    if len(pairs) < len(spec.holes):
        reasons.append(HOLE_MISSING)
    if extra:
        reasons.append(HOLE_EXTRA)
    if any(abs(measured[i].diameter_mm - spec.holes[j].diameter_mm) > spec.hole_tolerance_mm
           for j, i in pairs.items()):
        reasons.append(HOLE_DIAMETER_OUT)
    verdict = "reject" if reasons else "accept"
    return Measurement(spec.name, verdict, tuple(reasons), view.width_mm, view.height_mm, tuple(holes),
                       (float(centre_px[0]), float(centre_px[1])), angle, outline_px, box_px, spec,
                       view.match.close)


def pair_holes(spec: PartSpec, hole_xy_mm: np.ndarray) -> dict[int, int]:
    """Drawn hole index -> measured hole index, nearest first, each within half a diameter + 2 mm."""
    if not spec.holes or len(hole_xy_mm) == 0:
        return {}
    drawn = np.array([[h.x_mm, h.y_mm] for h in spec.holes])
    d = np.hypot(*(drawn[:, None, :] - hole_xy_mm[None, :, :]).transpose(2, 0, 1))
    gate = np.array([0.5 * h.diameter_mm + 2.0 for h in spec.holes])
    pairs: dict[int, int] = {}
    used: set[int] = set()
    for flat in np.argsort(d, axis=None):
        j, i = divmod(int(flat), d.shape[1])
        if d[j, i] > gate[j] or j in pairs or i in used:
            continue
        pairs[j] = i
        used.add(i)
    return pairs


def _box(view: PartView) -> np.ndarray:
    """The extents rectangle along the principal axes, top-view mm."""
    c, s = math.cos(view.axis_angle), math.sin(view.axis_angle)
    u = view.outline_mm @ np.array([c, s])
    v = view.outline_mm @ np.array([-s, c])
    corners = [(u.min(), v.min()), (u.max(), v.min()), (u.max(), v.max()), (u.min(), v.max())]
    return np.array([[a * c - b * s, a * s + b * c] for a, b in corners])
