"""The objects of the simulated sorting line and where each one is: the world's ground truth.

Objects are the catalog's (trees/sorting_objects.toml): a shape (compactness and fullness class, the
outline the simulator draws) in one of the size classes, as plates 5..15 mm thick. Each object is
drawn from its own generator, seeded by the world's seed and the object's number, so the sequence of
objects (shape, size, turn, thickness, the gap before it arrives) is the same on every run with the
same seed, whatever happened to the objects before it.

An object is always somewhere the world can name: ``table``, ``master_cup``, ``conveyor_K`` (at
``s_mm`` along the belt), ``slave_K`` (in that slave's cup), ``bin_K_CODE`` (in slave K's bin for
size code CODE), or ``lost`` (it landed where nothing holds it, with the reason).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from devices.params import TomlSource
from worlds.imaging.stereo import SceneObject, centred, outline_from_table


@dataclass(frozen=True, slots=True)
class ObjectKind:
    """A catalog object at one size: what the simulator needs to draw it and to judge the sort."""

    shape: str               # catalog object name
    size: str                # size class name
    code: str                # the size's type character (FC06)
    conveyor: int            # the conveyor of its shape
    outline_mm: np.ndarray   # centred on its area centroid

    @property
    def radius_mm(self) -> float:
        return float(np.max(np.linalg.norm(self.outline_mm, axis=1)))


@dataclass
class LineObject:
    """One object and where it is now (centroid x, y; bottom face z; mm, master frame)."""

    id: str
    kind: ObjectKind
    thickness_mm: float
    yaw_rad: float
    place: str = "waiting"
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    s_mm: float = 0.0                 # along its belt, while on a conveyor
    arrived_at: float | None = None
    reason: str = ""                  # why it is lost
    grip_offset: tuple[float, float] = (0.0, 0.0)   # centroid minus cup, while held
    history: list[tuple[float, str]] = field(default_factory=list)

    @property
    def top_z(self) -> float:
        return self.z + self.thickness_mm

    def move_to(self, place: str, now: float) -> None:
        if place != self.place:
            self.place = place
            self.history.append((now, place))

    def scene_object(self) -> SceneObject:
        return SceneObject(self.id, self.kind.outline_mm, self.x, self.y, self.yaw_rad, self.top_z)

    def in_bin(self) -> tuple[int, str] | None:
        """(conveyor, size code) of the bin it is in, or None."""
        if not self.place.startswith("bin_"):
            return None
        _, conveyor, code = self.place.split("_", 2)
        return int(conveyor), code


@dataclass(frozen=True, slots=True)
class Arrival:
    """The next object the infeed brings: what it is, how it lies, and the gap before it comes."""

    kind: ObjectKind
    thickness_mm: float
    yaw_rad: float
    jitter_mm: tuple[float, float]
    gap_s: float


class ObjectSource:
    """The sequence of objects arriving at the master's table (see the module docstring)."""

    def __init__(self, kinds: list[ObjectKind], seed: int, *, gap_s: tuple[float, float],
                 thickness_mm: tuple[float, float], jitter_mm: float) -> None:
        if not kinds:
            raise ValueError("the catalog has no objects to send")
        self.kinds = kinds
        self.seed = seed
        self.gap_s = gap_s
        self.thickness_mm = thickness_mm
        self.jitter_mm = jitter_mm

    def arrival(self, index: int) -> Arrival:
        rng = np.random.default_rng([self.seed, 1000 + index])
        kind = self.kinds[int(rng.integers(len(self.kinds)))]
        thickness = float(rng.uniform(*self.thickness_mm))
        yaw = float(rng.uniform(0.0, 2.0 * math.pi))
        jx, jy = (float(v) for v in rng.uniform(-self.jitter_mm, self.jitter_mm, size=2))
        gap = float(rng.uniform(*self.gap_s))
        return Arrival(kind, thickness, yaw, (jx, jy), gap)


def load_kinds(path: str | Path) -> list[ObjectKind]:
    """Every (shape, size) of a catalog file (trees/sorting_objects.toml) the simulator can draw.

    Only what the simulator needs is read here (devices do not import skills): each object's name,
    conveyor and ``outline`` table, each size's name, code and ``sim_radius_mm``. The catalog as a
    whole (thresholds, areas) is checked by `algo.vision.shape_class.Catalog` when the station's
    skills load it.
    """
    top = TomlSource(path).params()
    sizes_table = top.table("sizes", {})
    sizes: list[tuple[str, str, float]] = []
    for name in list(sizes_table.keys()):
        size = sizes_table.table(name)
        radius = size.get_float("sim_radius_mm", None, positive=True)
        if radius is None:
            raise size.error("sim_radius_mm", "missing: the simulator needs it to draw objects of this size")
        sizes.append((name, str(size.get_str("code")), radius))
    if not sizes:
        raise sizes_table.error(None, "the simulator needs at least one [sizes.NAME] table")
    objects_table = top.table("objects")
    kinds: list[ObjectKind] = []
    for name in list(objects_table.keys()):
        obj = objects_table.table(name)
        conveyor = obj.get_int("conveyor", None, min=1)
        if conveyor is None:
            continue                       # not sorted by this line
        outline = obj.raw("outline", None)
        if not isinstance(outline, dict):
            raise obj.error("outline", "missing: the simulator needs { kind = \"gear\", ... } to draw it")
        for size_name, code, radius in sizes:
            try:
                shape = centred(outline_from_table(outline, radius))
            except ValueError as exc:
                raise obj.error("outline", str(exc)) from None
            kinds.append(ObjectKind(name, size_name, code, conveyor, shape))
    if not kinds:
        raise objects_table.error(None, "no object has a conveyor: nothing to sort")
    return kinds
