"""The part catalog: what each part of a station should look like, and what a real part does look like.

A catalog is a TOML file with one table per part::

    [parts.bracket]
    outline_mm = [[0, 0], [60, 0], [60, 40], [0, 40]]   # closed polygon in the part frame
    holes = [{ x_mm = 15, y_mm = 20, diameter_mm = 10 }, { x_mm = 45, y_mm = 20, diameter_mm = 10 }]
    tolerance_mm = 0.5          # overall width/height, +-
    hole_tolerance_mm = 0.3     # hole diameters, +-

or ``circle_diameter_mm = 80`` instead of ``outline_mm`` for a disc (centred on the part frame's
origin). The part frame is the part's top face seen from above, x and y right-handed with z up (a
CAD top view); the polygon's last corner joins its first. Optional: ``shape_tolerance_mm`` (how far
the outline may stray from the drawing before the part counts as an unknown shape, default 2 mm).

The paper's station (seed 004, section 4) used +-0.5 mm on overall dimensions and +-0.3 mm on the
holes; the example catalog ``trees/qc_parts.toml`` keeps those.

`PartGeometry` is one physical part: a spec with its actual dimensions after defects (stretched,
holes resized, missing or extra, or a shape the catalog does not know). The camera simulator renders
it and the benchmark reads the truth from it, with the same definitions the vision code measures:
width and height are the extents along the outline's principal axes (major first), the centroid is
the area centroid of the outline (holes not subtracted).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from algo import polygon
from devices.params import ConfigError, ConfigErrors, Params, TomlSource

DEFAULT_SHAPE_TOLERANCE_MM = 2.0
_HOLE_CORNERS = 360
_CIRCLE_CORNERS = 720


@dataclass(frozen=True, slots=True)
class HoleSpec:
    """A round hole: centre in the part frame and diameter, mm."""

    x_mm: float
    y_mm: float
    diameter_mm: float


@dataclass(frozen=True, eq=False)
class PartSpec:
    """One catalog entry: the drawing of a part and its tolerances."""

    name: str
    outline_mm: tuple[tuple[float, float], ...] | None
    circle_diameter_mm: float | None
    holes: tuple[HoleSpec, ...]
    tolerance_mm: float
    hole_tolerance_mm: float
    shape_tolerance_mm: float = DEFAULT_SHAPE_TOLERANCE_MM

    @cached_property
    def nominal(self) -> PartGeometry:
        """The part exactly as drawn."""
        outline = (polygon.circle_polygon((0.0, 0.0), self.circle_diameter_mm, _CIRCLE_CORNERS)
                   if self.circle_diameter_mm is not None else polygon.as_polygon(self.outline_mm))
        return PartGeometry(name=self.name, outline_mm=outline, holes=self.holes, spec=self,
                            circle_diameter_mm=self.circle_diameter_mm)

    @cached_property
    def outline(self) -> np.ndarray:
        """The outline as an ``(N, 2)`` polygon in mm (a disc as a fine regular polygon)."""
        return self.nominal.outline_mm

    @cached_property
    def outline_moments(self) -> polygon.AreaMoments:
        return polygon.moments(self.outline)

    @cached_property
    def hole_xy(self) -> np.ndarray:
        """(N, 2) hole centres, part frame."""
        return np.array([[h.x_mm, h.y_mm] for h in self.holes], dtype=float).reshape(-1, 2)

    @cached_property
    def hole_diameters(self) -> np.ndarray:
        return np.array([h.diameter_mm for h in self.holes], dtype=float)

    @property
    def area_mm2(self) -> float:
        """Area inside the outline (holes not subtracted)."""
        return self.outline_moments.area

    @cached_property
    def isotropic(self) -> bool:
        """True when the outline has no major axis (a disc, a square): orientation comes from features."""
        return self.circle_diameter_mm is not None or self.outline_moments.is_isotropic()

    @cached_property
    def reference_angle(self) -> float:
        """Direction (rad, part frame) whose image the vision reports as the part's angle.

        The outline's major axis, in (-pi/2, pi/2], or the part frame's x axis when the outline has
        none.
        """
        return 0.0 if self.isotropic else self.outline_moments.major_axis()

    @cached_property
    def width_mm(self) -> float:
        return self.nominal.extents()[0]

    @cached_property
    def height_mm(self) -> float:
        return self.nominal.extents()[1]

    @cached_property
    def symmetry_order(self) -> int:
        """How many rotations map the part onto itself (1: none); 0 for a plain disc (all of them).

        A located angle is only defined modulo ``360 / symmetry_order`` degrees.
        """
        return _symmetry_order(self)


@dataclass(frozen=True, eq=False)
class PartGeometry:
    """One physical part in its own frame, mm: the outline, the holes it really has, its origin."""

    name: str | None                       # the catalog part it was made as; None: not a catalog part
    outline_mm: np.ndarray                 # (N, 2) closed polygon
    holes: tuple[HoleSpec, ...] = ()
    spec: PartSpec | None = None
    circle_diameter_mm: float | None = None  # set while the outline is an exact disc about (0, 0)
    defects: tuple[str, ...] = field(default=())

    # -- construction of defective parts ---------------------------------------------------------
    @classmethod
    def unknown(cls, outline_mm: object, holes: Sequence[HoleSpec] = ()) -> PartGeometry:
        """A part of a shape no catalog entry describes."""
        return cls(name=None, outline_mm=polygon.as_polygon(outline_mm), holes=tuple(holes),
                   defects=("unknown_shape",))

    def resized(self, width_mm: float, height_mm: float) -> PartGeometry:
        """The part stretched along its principal axes (about its centroid) to the given extents.

        Hole centres move with the material; hole diameters stay.
        """
        w, h = self.extents()
        if self.circle_diameter_mm is not None and math.isclose(width_mm, height_mm, rel_tol=1e-12):
            k = width_mm / w
            holes = tuple(replace(hl, x_mm=hl.x_mm * k, y_mm=hl.y_mm * k) for hl in self.holes)
            return replace(self, outline_mm=polygon.circle_polygon((0.0, 0.0), width_mm, _CIRCLE_CORNERS),
                           circle_diameter_mm=width_mm, holes=holes,
                           defects=(*self.defects, "resized"))
        m = self.outline_moments()
        axis = self.axis_angle()
        c, s = math.cos(axis), math.sin(axis)
        rot = np.array([[c, -s], [s, c]])
        stretch = rot @ np.diag([width_mm / w, height_mm / h]) @ rot.T
        centre = np.array([m.cx, m.cy])

        def move(points: np.ndarray) -> np.ndarray:
            return np.asarray((points - centre) @ stretch.T + centre)

        hole_xy = move(np.array([[hl.x_mm, hl.y_mm] for hl in self.holes]).reshape(-1, 2))
        holes = tuple(replace(hl, x_mm=float(x), y_mm=float(y)) for hl, (x, y) in zip(self.holes, hole_xy))
        return replace(self, outline_mm=move(self.outline_mm), holes=holes, circle_diameter_mm=None,
                       defects=(*self.defects, "resized"))

    def with_hole_diameter(self, index: int, diameter_mm: float) -> PartGeometry:
        holes = list(self.holes)
        holes[index] = replace(holes[index], diameter_mm=diameter_mm)
        return replace(self, holes=tuple(holes), defects=(*self.defects, "hole_diameter"))

    def without_hole(self, index: int) -> PartGeometry:
        holes = tuple(hl for i, hl in enumerate(self.holes) if i != index)
        return replace(self, holes=holes, defects=(*self.defects, "hole_missing"))

    def with_extra_hole(self, hole: HoleSpec) -> PartGeometry:
        return replace(self, holes=(*self.holes, hole), defects=(*self.defects, "hole_extra"))

    # -- truth, with the definitions the vision code measures ------------------------------------
    def outline_moments(self) -> polygon.AreaMoments:
        return polygon.moments(self.outline_mm)

    def centroid(self) -> tuple[float, float]:
        """Area centroid of the outline, part frame."""
        if self.circle_diameter_mm is not None:
            return (0.0, 0.0)
        m = self.outline_moments()
        return (m.cx, m.cy)

    def axis_angle(self) -> float:
        """The part's reference direction (rad, part frame) as the vision reports it.

        The outline's major axis, turned by half a turn if needed to point within 90 degrees of the
        catalog's reference direction; for a shape without a major axis, the catalog's reference.
        """
        ref = self.spec.reference_angle if self.spec is not None else 0.0
        isotropic = self.spec.isotropic if self.spec is not None else self.outline_moments().is_isotropic()
        if isotropic or self.circle_diameter_mm is not None:
            return ref
        axis = self.outline_moments().major_axis()
        return axis if math.cos(axis - ref) >= 0 else axis + math.pi

    def extents(self) -> tuple[float, float]:
        """(width, height): extents along the major and the minor axis, width >= height."""
        if self.circle_diameter_mm is not None:
            return (self.circle_diameter_mm, self.circle_diameter_mm)
        w, h = polygon.extents(self.outline_mm, self.axis_angle())
        return (w, h) if w >= h else (h, w)

    def symmetry_order(self) -> int:
        """Rotational symmetry of the catalog part this was made as (see `PartSpec.symmetry_order`)."""
        return self.spec.symmetry_order if self.spec is not None else 1

    def hole_polygons(self) -> list[np.ndarray]:
        return [polygon.circle_polygon((hl.x_mm, hl.y_mm), hl.diameter_mm, _HOLE_CORNERS) for hl in self.holes]


class Catalog(Mapping[str, PartSpec]):
    """The parts a station knows, by name, in the order the file lists them."""

    def __init__(self, parts: Sequence[PartSpec], path: str | Path = "<catalog>") -> None:
        self._parts = {p.name: p for p in parts}
        self.path = str(path)

    def __getitem__(self, name: str) -> PartSpec:
        return self._parts[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._parts)

    def __len__(self) -> int:
        return len(self._parts)

    def specs(self) -> list[PartSpec]:
        return list(self._parts.values())

    @classmethod
    def load(cls, path: str | Path) -> Catalog:
        return read_catalog(TomlSource(path))

    @classmethod
    def from_text(cls, text: str, path: str | Path = "<string>") -> Catalog:
        return read_catalog(TomlSource.from_text(text, path))


def read_catalog(source: TomlSource) -> Catalog:
    """Build a `Catalog`; every bad part is reported (``PATH:LINE: error: parts.NAME.KEY: ...``)."""
    top = source.params()
    parts = top.table("parts")
    errors: list[ConfigError] = []
    specs: list[PartSpec] = []
    for name in list(parts.keys()):
        try:
            specs.append(_read_part(name, parts.table(name), source))
        except ConfigError as exc:
            errors.append(exc)
    top.finish()
    if not specs and not errors:
        raise parts.error(None, "the catalog lists no parts (add a [parts.NAME] table)")
    if len(errors) == 1:
        raise errors[0]
    if errors:
        raise ConfigErrors(errors)
    return Catalog(specs, source.path)


def _read_part(name: str, p: Params, source: TomlSource) -> PartSpec:
    has_outline, has_circle = "outline_mm" in p, "circle_diameter_mm" in p
    if has_outline and has_circle:
        raise p.error("circle_diameter_mm", "give either outline_mm or circle_diameter_mm, not both")
    if not has_outline and not has_circle:
        raise p.error(None, "missing outline_mm (a closed polygon) or circle_diameter_mm")
    outline: tuple[tuple[float, float], ...] | None = None
    diameter: float | None = None
    if has_outline:
        outline = _read_outline(p)
    else:
        diameter = p.get_float("circle_diameter_mm", positive=True)
    holes = _read_holes(p, source)
    tolerance = p.get_float("tolerance_mm", positive=True)
    hole_tolerance = p.get_float("hole_tolerance_mm", positive=True) if holes or "hole_tolerance_mm" in p \
        else 0.0
    shape_tolerance = p.get_float("shape_tolerance_mm", DEFAULT_SHAPE_TOLERANCE_MM, positive=True)
    p.finish()
    spec = PartSpec(name=name, outline_mm=outline, circle_diameter_mm=diameter, holes=holes,
                    tolerance_mm=tolerance, hole_tolerance_mm=hole_tolerance,
                    shape_tolerance_mm=shape_tolerance)
    _check_holes_inside(spec, p, source)
    return spec


def _read_outline(p: Params) -> tuple[tuple[float, float], ...]:
    raw = p.raw("outline_mm")
    if not isinstance(raw, list) or not all(
            isinstance(pt, list) and len(pt) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in pt)
            for pt in raw):
        raise p.error("outline_mm", "expected a list of [x, y] corners in mm, e.g. [[0, 0], [60, 0], [60, 40]]")
    corners = [(float(x), float(y)) for x, y in raw]
    if len(corners) > 1 and corners[0] == corners[-1]:
        corners.pop()            # written closed: the first corner repeated at the end
    distinct = [c for i, c in enumerate(corners) if c != corners[i - 1]] if len(corners) > 1 else corners
    poly = polygon.as_polygon(distinct) if distinct else np.zeros((0, 2))
    open_polygon = p.error("outline_mm", f"an open polygon: {len(distinct)} distinct corner(s) enclosing no "
                                         "area (need at least 3 corners around an area; the last joins the first)")
    if len(distinct) < 3:
        raise open_polygon
    spread = np.linalg.svd(poly - poly.mean(axis=0), compute_uv=False)
    if spread[1] <= 1e-9 * max(spread[0], 1.0):
        raise open_polygon                      # every corner on one line
    crossing = polygon.crossing_edges(poly)
    if crossing is not None:
        i, j = crossing
        raise p.error("outline_mm", f"the polygon crosses itself (edge {i} from corner {i} meets edge {j})")
    return tuple(distinct)


def _read_holes(p: Params, source: TomlSource) -> tuple[HoleSpec, ...]:
    raw = p.raw("holes", [])
    if not isinstance(raw, list):
        raise p.error("holes", "expected a list of { x_mm, y_mm, diameter_mm } tables")
    holes: list[HoleSpec] = []
    for i, item in enumerate(raw):
        key = f"holes[{i}]"
        line = _item_line(source, [*p.prefix, "holes"], i)
        if not isinstance(item, dict):
            raise ConfigError(f"{p.key_name(key)}: expected a table {{ x_mm, y_mm, diameter_mm }}",
                              path=source.path, line=line)
        hp = Params(item, prefix=(*p.prefix, key), path=source.path)
        try:
            hole = HoleSpec(hp.get_float("x_mm"), hp.get_float("y_mm"),
                            hp.get_float("diameter_mm", positive=True))
            hp.finish()
        except ConfigError as exc:
            raise ConfigError(exc.message, path=source.path, line=line) from None
        holes.append(hole)
    return tuple(holes)


def _check_holes_inside(spec: PartSpec, p: Params, source: TomlSource) -> None:
    outline = spec.outline
    for i, hole in enumerate(spec.holes):
        key = f"holes[{i}]"
        line = _item_line(source, [*p.prefix, "holes"], i)
        centre = np.array([[hole.x_mm, hole.y_mm]])
        r = 0.5 * hole.diameter_mm
        where = f"hole at ({hole.x_mm:g}, {hole.y_mm:g}) mm, diameter {hole.diameter_mm:g} mm,"
        if spec.circle_diameter_mm is not None:
            inside = math.hypot(hole.x_mm, hole.y_mm) < 0.5 * spec.circle_diameter_mm
            margin = 0.5 * spec.circle_diameter_mm - math.hypot(hole.x_mm, hole.y_mm)
        else:
            inside = bool(polygon.contains(outline, centre)[0])
            margin = float(polygon.boundary_distance(outline, centre)[0])
        if not inside:
            raise ConfigError(f"{p.key_name(key)}: {where} is outside the outline", path=source.path, line=line)
        if margin < r:
            raise ConfigError(f"{p.key_name(key)}: {where} is not inside the outline (it reaches "
                              f"{r - margin:.3g} mm past the edge)", path=source.path, line=line)
        for j, other in enumerate(spec.holes[:i]):
            gap = math.hypot(hole.x_mm - other.x_mm, hole.y_mm - other.y_mm) - r - 0.5 * other.diameter_mm
            if gap < 0:
                raise ConfigError(f"{p.key_name(key)}: {where} overlaps holes[{j}]", path=source.path, line=line)


def _item_line(source: TomlSource, keys: Sequence[str], index: int) -> int | None:
    """Line of the `index`-th inline table of the array at `keys` (TomlSource indexes keys only)."""
    start = source.line_of(keys)
    if start is None:
        return None
    seen = -1
    for number, line in enumerate(source.text.splitlines()[start - 1:], start=start):
        text = line.split("#", 1)[0]
        for _ in range(text.count("{")):
            seen += 1
            if seen == index:
                return number
    return start


def _symmetry_order(spec: PartSpec) -> int:
    size = max(spec.width_mm, 1e-9)
    eps = 1e-6 * size
    m = spec.outline_moments
    centre = (0.0, 0.0) if spec.circle_diameter_mm is not None else (m.cx, m.cy)
    hole_xy = np.array([[h.x_mm, h.y_mm] for h in spec.holes]).reshape(-1, 2)
    hole_d = np.array([h.diameter_mm for h in spec.holes])
    if spec.circle_diameter_mm is not None and not spec.holes:
        return 0
    for k in range(12, 1, -1):
        turn = 2.0 * math.pi / k
        if spec.circle_diameter_mm is None:
            corners = spec.outline
            turned = polygon.rotate(corners, turn, centre)
            d = np.sqrt(((turned[:, None, :] - corners[None, :, :]) ** 2).sum(axis=2))
            if not (d.min(axis=1) < eps).all():
                continue
        if len(hole_xy):
            turned_h = polygon.rotate(hole_xy, turn, centre)
            d = np.sqrt(((turned_h[:, None, :] - hole_xy[None, :, :]) ** 2).sum(axis=2))
            match = d.argmin(axis=1)
            if not ((d.min(axis=1) < eps) & (np.abs(hole_d[match] - hole_d) < eps)).all():
                continue
        return k
    return 1


def describe(spec: PartSpec) -> dict[str, Any]:
    """The derived nominal figures of a part, for reports and commissioning output."""
    return {"part": spec.name, "width_mm": spec.width_mm, "height_mm": spec.height_mm,
            "area_mm2": spec.area_mm2, "holes": len(spec.holes), "symmetry_order": spec.symmetry_order}
