"""ClassifyObject: which catalog object each located object is, and which one the master takes next.

Paper 002, sections IV and VI: the shape by compactness c = p^2 / A and fullness F = A_p / A against
the catalog's windows, the size by the area (mm^2, from the pixel size at the object's depth), both in
`algo.vision.shape_class`. The shape decides the conveyor (the catalog's ``conveyor``), the size the
type character the slave is sent (the size class's ``code``).

A conveyor takes one object at a time (its slave holds one type register, paper section V), so the
tree says which conveyors can take one now (``accept``); the nearest object that fits one of them is
the one to pick. Objects the catalog does not know are reported and left where they are.
"""

from __future__ import annotations

from typing import Any

from algo.geometry import Pose
from algo.vision.shape_class import Catalog, Classification
from cell.tree.ports import ANY, FLOAT, INT, STR, InputPort, OutputPort
from cell.tree.skill import Skill
from cell.tree.status import SUCCESS, Status
from skills.sorting.locate import SeenObject
from skills.sorting.station import LINE_LAYOUT, OBJECT_CATALOG, catalog, line_layout


def parse_accept(text: str) -> set[int] | None:
    """``"1;3"`` -> {1, 3}; ``"*"`` -> None (any conveyor); ``""`` -> the empty set."""
    t = text.strip()
    if t == "*":
        return None
    out: set[int] = set()
    for piece in t.replace(",", ";").split(";"):
        piece = piece.strip()
        if not piece:
            continue
        if not piece.isdigit():
            raise ValueError(f"accept is conveyor numbers separated by ';' (or '*'), got {text!r}")
        out.add(int(piece))
    return out


class ClassifyObject(Skill):
    """Classify the located `objects` (shape, size) and choose the nearest one whose conveyor is in
    `accept`. SUCCESS with its pick pose, shape, size, type character, conveyor and height; FAILURE with
    the reason when none fits (nothing known, or every known one waits for a busy conveyor)."""

    TABLES = (LINE_LAYOUT, OBJECT_CATALOG)
    PORTS = (
        InputPort("objects", ANY, "{objects}", "the objects from LocateObjects3D"),
        InputPort("accept", STR, "*", "conveyors that can take an object now: '1;3', '*' for any, '' for none"),
        OutputPort("pose", Pose, None, "where to pick it: its top-face centroid (mm, robot frame)"),
        OutputPort("shape", STR, None, "the catalog object"),
        OutputPort("size", STR, None, "the size class"),
        OutputPort("type", STR, None, "the size class's type character, sent to the slave (FC06)"),
        OutputPort("conveyor", INT, None, "the conveyor of its shape"),
        OutputPort("height_mm", FLOAT, None, "its height above the table"),
        OutputPort("waiting", INT, None, "known objects left that wait for a busy conveyor"),
    )
    ASYNC = False  # works on the blackboard only: nothing in the cell moves

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.catalog: Catalog | None = None
        self.table_z_mm = 0.0

    def setup(self, **kwargs: Any) -> None:
        self.catalog = catalog(self)
        self.table_z_mm = line_layout(self).table_z_mm

    def update(self) -> Status:
        assert self.catalog is not None
        seen = self.get_input("objects")
        if not isinstance(seen, list | tuple) or not all(isinstance(o, SeenObject) for o in seen):
            return self.fail("objects: expected the list LocateObjects3D writes")
        try:
            accept = parse_accept(self.get_input("accept"))
        except ValueError as exc:
            return self.fail(str(exc))
        known: list[tuple[SeenObject, Classification]] = []
        for obj in seen:
            found = self.catalog.classify(obj.located.left.mask, obj.mm_per_px)
            if found.object is None or found.size is None or found.object.conveyor is None:
                self.log(f"{obj}: not sorted: {found.reason or 'no conveyor for it'}", "warning")
                self.raise_alarm(self.path, "an object on the table is not in the catalog: take it away",
                                 code="unknown_object", alarm_class="info")
                continue
            known.append((obj, found))
        fits = [(o, c) for o, c in known if accept is None or (c.object is not None and c.object.conveyor in accept)]
        if not fits:
            names = ", ".join(f"{c.object.name if c.object else '?'}" for _, c in known) or "none known"
            return self.fail(f"no object for a free conveyor (free: {self.get_input('accept') or 'none'}; "
                             f"on the table: {names})")
        obj, found = fits[0]
        assert found.object is not None and found.size is not None and found.object.conveyor is not None
        pose = Pose(obj.pose.x, obj.pose.y, obj.pose.z)
        self.set_output("pose", pose)
        self.set_output("shape", found.object.name)
        self.set_output("size", found.size.name)
        self.set_output("type", found.size.code)
        self.set_output("conveyor", found.object.conveyor)
        self.set_output("height_mm", obj.pose.z - self.table_z_mm)
        self.set_output("waiting", len(known) - 1)
        self.log(f"{obj}: {found.object.name}, {found.size.name} (c = {found.measures.compactness:.2f}, "
                 f"F = {found.measures.fullness:.3f}, {found.area_mm2:.0f} mm^2) -> conveyor {found.object.conveyor}")
        return SUCCESS
