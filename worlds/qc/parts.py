"""The parts the QC cell's feeder makes: catalog parts, good or with one defect, and their ground truth.

Seed 004, section 4: a part is rejected when its shape is not in the catalog (or it is damaged),
when a hole is missing, or when a dimension is outside its tolerance (+-0.5 mm overall, +-0.3 mm on
holes in the paper's catalog). The feeder makes exactly those cases, each with a known truth:

- good: the drawing with the small spread of real manufacturing, within every tolerance;
- ``dimension``: width or height (a disc: its diameter) outside its tolerance;
- ``hole_missing``, ``hole_extra``, ``hole_diameter``: one hole gone, one hole too many, one hole
  of the wrong size;
- ``unknown_shape``: a broken part (a corner or an edge cut off) or a foreign shape.

Every deviation stays `guard_mm` away from its tolerance limit (good parts inside by that much,
defects outside by that much), so the truth is never a coin toss for a measuring system good to a
few hundredths of a millimetre (seed 004 Table 5: 0.031 mm average accuracy with backlight). The
truth is judged from the geometry with the same definitions the vision measures (`catalog.parts`).

Every defective part can still be picked: defects keep clear of the station's grip point.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from algo import polygon
from catalog.grip import nearest_grip, seal_clearance
from catalog.parts import Catalog, HoleSpec, PartGeometry, PartSpec

DEFECTS = ("dimension", "hole_missing", "hole_extra", "hole_diameter", "unknown_shape")

# The vision's reason codes (algo.vision.measure), repeated here: devices/ does not import skills.
UNKNOWN_SHAPE = "unknown_shape"
WIDTH_OUT = "width_out_of_tolerance"
HEIGHT_OUT = "height_out_of_tolerance"
HOLE_MISSING = "hole_missing"
HOLE_EXTRA = "hole_extra"
HOLE_DIAMETER_OUT = "hole_diameter_out_of_tolerance"

# Foreign parts that have no place in the catalog (outlines in mm, part frame).
_HEXAGON = [(32.0 * math.cos(a), 32.0 * math.sin(a)) for a in np.arange(6) * math.pi / 3]
_TRIANGLE = [(0.0, 0.0), (70.0, 0.0), (35.0, 60.62)]
_TEE = [(0.0, 0.0), (60.0, 0.0), (60.0, 20.0), (40.0, 20.0), (40.0, 55.0), (20.0, 55.0), (20.0, 20.0), (0.0, 20.0)]
FOREIGN_SHAPES: tuple[tuple[tuple[float, float], ...], ...] = (tuple(_HEXAGON), tuple(_TRIANGLE), tuple(_TEE))


@dataclass(frozen=True)
class GripRule:
    """How the station grips parts (from its [parts] table), so defects can keep clear of the cup."""

    cup_diameter_mm: float = 10.0
    margin_mm: float = 1.5
    points: Mapping[str, tuple[float, float]] | None = None   # part name -> grip point, part frame

    def point(self, spec: PartSpec) -> tuple[float, float] | None:
        if self.points and spec.name in self.points:
            return self.points[spec.name]
        from catalog.grip import default_grip

        return default_grip(spec, self.cup_diameter_mm, self.margin_mm)

    @property
    def need_mm(self) -> float:
        """Clearance the cup needs around its centre to seal."""
        return 0.5 * self.cup_diameter_mm


@dataclass(frozen=True, eq=False)
class MadePart:
    """One physical part as made: its geometry, what was done to it, and what a perfect judge says."""

    geometry: PartGeometry
    made_as: str | None              # the catalog part it was made as (a foreign shape: None)
    defect: str | None               # one of DEFECTS, or None for a good part
    truth_reasons: tuple[str, ...]   # reason codes a perfect measurement gives (empty: good)

    @property
    def good(self) -> bool:
        return not self.truth_reasons

    @property
    def true_type(self) -> str | None:
        """The catalog name a perfect judge gives it (None for an unknown shape)."""
        return None if UNKNOWN_SHAPE in self.truth_reasons else self.made_as


def judge_truth(part: PartGeometry, spec: PartSpec | None) -> tuple[str, ...]:
    """The reasons a perfect measurement would give, from the geometry (same rules as the vision)."""
    if spec is None or part.name is None or "unknown_shape" in part.defects:
        return (UNKNOWN_SHAPE,)
    reasons: list[str] = []
    width, height = part.extents()
    if abs(width - spec.width_mm) > spec.tolerance_mm:
        reasons.append(WIDTH_OUT)
    if abs(height - spec.height_mm) > spec.tolerance_mm:
        reasons.append(HEIGHT_OUT)
    # Holes pair with the drawing by position (the vision pairs within half a diameter + 2 mm).
    drawn = list(spec.holes)
    actual = list(part.holes)
    used: set[int] = set()
    pairs: list[tuple[HoleSpec, HoleSpec]] = []
    for want in drawn:
        best = None
        for i, have in enumerate(actual):
            d = math.hypot(want.x_mm - have.x_mm, want.y_mm - have.y_mm)
            if i not in used and d <= 0.5 * want.diameter_mm + 2.0 and (best is None or d < best[0]):
                best = (d, i)
        if best is not None:
            used.add(best[1])
            pairs.append((want, actual[best[1]]))
    if len(pairs) < len(drawn):
        reasons.append(HOLE_MISSING)
    if len(used) < len(actual):
        reasons.append(HOLE_EXTRA)
    if any(abs(have.diameter_mm - want.diameter_mm) > spec.hole_tolerance_mm for want, have in pairs):
        reasons.append(HOLE_DIAMETER_OUT)
    return tuple(reasons)


class PartMaker:
    """Makes parts from a catalog with a seeded generator: `make(rng, name, defect)`."""

    def __init__(self, catalog: Catalog, grip: GripRule, *, guard_mm: float = 0.2) -> None:
        self.catalog = catalog
        self.grip = grip
        self.guard_mm = guard_mm

    def make(self, rng: np.random.Generator, name: str, defect: str | None) -> MadePart:
        """A part `name` with `defect` (None: good). A defect the part cannot have (a missing hole on
        a part without holes) falls back to another kind, so the part is still defective."""
        spec = self.catalog[name]
        tried: list[str] = []
        kind = defect
        while kind is not None:
            part = self._defective(rng, spec, kind)
            if part is not None:
                return MadePart(part, None if part.name is None else name, kind, judge_truth(part, spec))
            tried.append(kind)
            left = [k for k in DEFECTS if k not in tried]
            kind = left[int(rng.integers(len(left)))] if left else None
        part = self._good(rng, spec)
        return MadePart(part, name, None, judge_truth(part, spec))

    # -- good parts ---------------------------------------------------------------------------
    def _spread(self, rng: np.random.Generator, tolerance: float) -> float:
        room = max(0.0, tolerance - self.guard_mm)
        return float(rng.uniform(-room, room))

    def _good(self, rng: np.random.Generator, spec: PartSpec) -> PartGeometry:
        part = spec.nominal
        w, h = spec.width_mm, spec.height_mm
        if spec.circle_diameter_mm is not None:
            d = w + self._spread(rng, spec.tolerance_mm)
            part = part.resized(d, d)
        else:
            part = part.resized(w + self._spread(rng, spec.tolerance_mm), h + self._spread(rng, spec.tolerance_mm))
        for i, hole in enumerate(spec.holes):
            part = part.with_hole_diameter(i, hole.diameter_mm + self._spread(rng, spec.hole_tolerance_mm))
        # What was done is within tolerance: not a defect.
        return PartGeometry(part.name, part.outline_mm, part.holes, spec, part.circle_diameter_mm, ())

    # -- defects ------------------------------------------------------------------------------
    def _beyond(self, rng: np.random.Generator, tolerance: float, extra_mm: float) -> float:
        """A signed deviation at least `guard_mm` beyond `tolerance`."""
        size = tolerance + self.guard_mm + float(rng.uniform(0.0, extra_mm))
        return size if rng.random() < 0.5 else -size

    def _defective(self, rng: np.random.Generator, spec: PartSpec, kind: str) -> PartGeometry | None:
        good = self._good(rng, spec)
        if kind == "dimension":
            w, h = good.extents()
            # Beyond the tolerance from the drawing's size, not from the good part's: the good part's own
            # spread (up to tolerance - guard) must not bring the defect back inside the tolerance.
            delta = self._beyond(rng, spec.tolerance_mm, 1.5)
            if spec.circle_diameter_mm is not None:
                d = spec.width_mm + delta
                part = good.resized(d, d)
            elif rng.random() < 0.5:
                part = good.resized(spec.width_mm + delta, h)
            else:
                part = good.resized(w, spec.height_mm + delta)
            return self._grippable(spec, part)
        if kind == "hole_missing":
            if not good.holes:
                return None
            return self._grippable(spec, good.without_hole(int(rng.integers(len(good.holes)))))
        if kind == "hole_extra":
            return self._extra_hole(rng, spec, good)
        if kind == "hole_diameter":
            if not good.holes:
                return None
            for _ in range(20):
                i = int(rng.integers(len(good.holes)))
                hole = spec.holes[i]
                d = hole.diameter_mm + self._beyond(rng, spec.hole_tolerance_mm, 1.0)
                part = good.with_hole_diameter(i, d)
                if d > 1.0 and self._holes_fit(part) and self._grippable(spec, part) is not None:
                    return part
            return None
        if kind == "unknown_shape":
            return self._unknown(rng, spec, good)
        raise ValueError(f"unknown defect kind {kind!r} (kinds: {', '.join(DEFECTS)})")

    def _grippable(self, spec: PartSpec, part: PartGeometry) -> PartGeometry | None:
        """`part` if the station's cup still seals at its grip point, else None."""
        point = self.grip.point(spec)
        if point is None or seal_clearance(part, point) < self.grip.need_mm + 0.5:
            return None
        return part

    @staticmethod
    def _holes_fit(part: PartGeometry) -> bool:
        """Every hole inside the outline with 1 mm of material round it, none overlapping another."""
        outline = part.outline_mm
        for i, hole in enumerate(part.holes):
            centre = np.array([[hole.x_mm, hole.y_mm]])
            if part.circle_diameter_mm is not None:
                margin = 0.5 * part.circle_diameter_mm - math.hypot(hole.x_mm, hole.y_mm)
            else:
                if not bool(polygon.contains(outline, centre)[0]):
                    return False
                margin = float(polygon.boundary_distance(outline, centre)[0])
            if margin - 0.5 * hole.diameter_mm < 1.0:
                return False
            for other in part.holes[:i]:
                gap = math.hypot(hole.x_mm - other.x_mm, hole.y_mm - other.y_mm)
                if gap - 0.5 * (hole.diameter_mm + other.diameter_mm) < 1.0:
                    return False
        return True

    def _extra_hole(self, rng: np.random.Generator, spec: PartSpec, good: PartGeometry) -> PartGeometry | None:
        lo, hi = good.outline_mm.min(axis=0), good.outline_mm.max(axis=0)
        grip = self.grip.point(spec)
        for _ in range(300):
            d = float(rng.uniform(4.0, 8.0))
            x, y = (float(v) for v in rng.uniform(lo, hi))
            # Far enough from every drawn hole that the vision cannot take it for one of them.
            if any(math.hypot(x - h.x_mm, y - h.y_mm) < 0.5 * h.diameter_mm + 0.5 * d + 4.0 for h in spec.holes):
                continue
            if grip is not None and math.hypot(x - grip[0], y - grip[1]) < self.grip.need_mm + 0.5 * d + 2.0:
                continue
            part = good.with_extra_hole(HoleSpec(x, y, d))
            if self._holes_fit(part) and self._grippable(spec, part) is not None:
                return part
        return None

    def _unknown(self, rng: np.random.Generator, spec: PartSpec, good: PartGeometry) -> PartGeometry | None:
        if rng.random() < 0.5:
            broken = self._broken(rng, spec, good)
            if broken is not None:
                return broken
        outline = np.array(FOREIGN_SHAPES[int(rng.integers(len(FOREIGN_SHAPES)))], dtype=float)
        part = PartGeometry.unknown(outline)
        return part if self._unknown_grippable(part) else None

    def _broken(self, rng: np.random.Generator, spec: PartSpec, good: PartGeometry) -> PartGeometry | None:
        """The part with a corner (a disc: a chord) broken off, 6 to 10 mm deep: far beyond the 2 mm a
        catalog outline may stray (``shape_tolerance_mm``)."""
        outline = good.outline_mm
        cx, cy = good.centroid()
        for _ in range(20):
            depth = max(float(rng.uniform(6.0, 10.0)), 3.0 * spec.shape_tolerance_mm)
            if spec.circle_diameter_mm is not None:
                a = float(rng.uniform(-math.pi, math.pi))
                normal = np.array([math.cos(a), math.sin(a)])
            else:
                corner = outline[int(rng.integers(len(outline)))]
                normal = corner - (cx, cy)
                normal = normal / float(np.hypot(*normal))
            limit = float(np.max(outline @ normal)) - depth
            if any(hole.x_mm * normal[0] + hole.y_mm * normal[1] + 0.5 * hole.diameter_mm > limit - 1.0
                   for hole in good.holes):
                continue
            # A line that crosses a simple outline exactly twice leaves a simple outline on each side.
            side = outline @ normal > limit
            if int(np.count_nonzero(side != np.roll(side, 1))) != 2:
                continue
            cut = _clip(outline, normal, limit)
            if len(cut) < 3:
                continue
            part = PartGeometry(None, cut, good.holes, None, None, ("unknown_shape",))
            if self._unknown_grippable(part):
                return part
        return None

    def _unknown_grippable(self, part: PartGeometry) -> bool:
        """An unknown shape is gripped where the cup fits nearest its centroid (the station finds that
        point in the image); it must have one."""
        return nearest_grip(part, part.centroid(), self.grip.cup_diameter_mm, self.grip.margin_mm + 0.5) is not None


def _clip(poly: np.ndarray, normal: np.ndarray, limit: float) -> np.ndarray:
    """The polygon cut by the line ``normal . p = limit``, keeping the side ``normal . p <= limit``."""
    out: list[np.ndarray] = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        da, db = float(a @ normal) - limit, float(b @ normal) - limit
        if da <= 0.0:
            out.append(a)
        if (da < 0.0 < db) or (db < 0.0 < da):
            out.append(a + (b - a) * (da / (da - db)))
    return np.array(out, dtype=float).reshape(-1, 2)
