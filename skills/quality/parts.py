"""The station's ``[parts]`` table: its part catalog and where the vacuum cup holds each part.

::

    [parts]
    catalog = "qc_parts.toml"       # the part catalog (catalog.parts), relative to the station file
    pick_z = 3.0                    # tool z when the cup touches a part lying in the picking zone (mm)
    cup_diameter_mm = 10.0          # the suction cup's lip
    grip_margin_mm = 1.5            # material the cup needs beyond its lip to seal reliably
    [parts.grip_mm]                 # optional grip points in the part frame (mm), by catalog name
    plate = [20.5, 15.1]

A catalog part without a grip point is gripped at its centroid, or at the point nearest it where the
cup fits (`catalog.grip.default_grip`); a part the catalog does not know at the same rule applied to
what the camera sees of it. Declared as `PARTS` by the skills that read it (`cell.station.tables`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from catalog.grip import default_grip, seal_clearance
from catalog.parts import Catalog, PartSpec
from cell.station.tables import StationTables, Table, station_table
from devices.params import Params


@dataclass
class StationParts:
    catalog: Catalog
    pick_z: float | None
    cup_diameter_mm: float
    margin_mm: float
    grips: dict[str, tuple[float, float]]

    @property
    def need_mm(self) -> float:
        """Distance from the cup's centre to the nearest edge or hole for a reliable seal."""
        return 0.5 * self.cup_diameter_mm + self.margin_mm

    def grip(self, spec: PartSpec) -> tuple[float, float]:
        """Where the cup holds `spec` (part frame, mm)."""
        if spec.name in self.grips:
            return self.grips[spec.name]
        point = default_grip(spec, self.cup_diameter_mm, self.margin_mm)
        return point if point is not None else spec.nominal.centroid()

    @classmethod
    def from_table(cls, table: Params) -> StationParts:
        path = table.get_path("catalog")
        if not path.is_file():
            raise table.error("catalog", f"cannot read the catalog {path}: no such file")
        catalog = Catalog.load(path)
        pick_z = table.get_float("pick_z", None)
        cup = table.get_float("cup_diameter_mm", 10.0, positive=True)
        margin = table.get_float("grip_margin_mm", 1.5, min=0.0)
        grips: dict[str, tuple[float, float]] = {}
        grip_table = table.table("grip_mm", {})
        for name in list(grip_table.keys()):
            if name not in catalog:
                raise grip_table.error(name, f"no part '{name}' in the catalog ({', '.join(catalog)})")
            x, y = grip_table.get_floats(name, length=2)
            clearance = seal_clearance(catalog[name].nominal, (x, y))
            if clearance < 0.5 * cup:
                where = "off the part" if clearance < 0 else f"{clearance:.1f} mm from an edge or hole"
                raise grip_table.error(name, f"the {cup:g} mm cup does not seal at ({x:g}, {y:g}) on {name}: {where}")
            grips[name] = (x, y)
        table.finish()
        return cls(catalog, pick_z, cup, margin, grips)


def _read_parts(table: Params, _: StationTables) -> StationParts:
    return StationParts.from_table(table)


PARTS: Table[StationParts] = Table("parts", _read_parts, "part catalog and quality limits (catalog = \"...\")",
                                   required=True)


def station_parts(node: Any) -> StationParts:
    """The station's [parts], parsed when the station was built (a `NodeError` names the file and key)."""
    return station_table(node, PARTS)


def wrap(angle: float) -> float:
    """An angle in (-pi, pi]."""
    a = math.remainder(angle, 2.0 * math.pi)
    return math.pi if a == -math.pi else a
