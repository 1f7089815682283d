"""Where things are on the sorting line: the master's table, the conveyors, the slave arms and their bins.

One reading of the station's ``[job]`` table, shared by the skills (the joint angles the master sends a
slave come from these poses) and by the simulated world (which moves objects along these belts), so
the simulation and the tree cannot disagree about the layout. Paper 002, section III: one master arm
puts each object on one of three conveyors by shape; "the conveyors move the objects to the position
of the slave robot arm"; a proximity sensor at the conveyor's end sees it; the slave places it by size.

All positions are mm in the master arm's base frame (z up) unless they belong to a slave: the slaves'
poses are in each slave's own base frame, the same for every slave, because each stands the same way
at the end of its belt::

    [job]
    catalog = "sorting_objects.toml"   # the object catalog (algo.vision.shape_class)
    table_z_mm = 0.0                   # the master's table top
    table_area_mm = [160, 350, -110, 110]   # x min, x max, y min, y max of the table top
    bin_radius_mm = 60.0               # a slave's bin: an object landing this close to its centre is in it
    [job.arm]                          # the arms' design (devices.sorting.kinematics.ArmGeometry)
    [job.slave_poses]                  # in a slave's base frame, "x;y;z" (mm)
    pick = "220;0;40"                  # the belt top at the proximity sensor (TellSlave adds the object height)
    ready = "220;0;80"                 # above it, where the master sends the slave to wait
    bin_S = "0;200;60"                 # one bin per size code: bin_<code> (the release point above it)
    bin_L = "0;-200;60"
    [job.conveyors.1]                  # one table per conveyor, numbered as the catalog's `conveyor`
    slave = "conveyor_1"               # the slave's unit name on the bus (devices.slave_bus.units)
    start_mm = [154.3, 183.9]          # where the master puts objects down
    end_mm = [475.7, 566.9]            # the proximity sensor
    belt_z_mm = 40.0                   # belt top
    width_mm = 80.0
    speed_mm_s = 100.0
    slave_base = "617.1;735.4;0;0;0;-2.2689"   # the slave's base frame: x;y;z;0;0;yaw

The loader checks that each belt's end, seen from its slave, is the slave's ``pick`` pose (within
2 mm): a slave that stands somewhere else would reach for an object that is not there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from algo.geometry import Pose
from devices.params import ConfigError, Params
from devices.sorting.kinematics import ArmGeometry

_POSE_TOLERANCE_MM = 2.0


def _pose(params: Params, key: str, default: Any = None) -> Pose:
    value = params.raw(key, default)
    try:
        if isinstance(value, str):
            return Pose.parse(value)
        if isinstance(value, list):
            return Pose.from_seq([float(v) for v in value])
    except (TypeError, ValueError) as exc:
        raise params.error(key, str(exc)) from None
    raise params.error(key, f"expected a pose \"x;y;z\" or \"x;y;z;rx;ry;rz\" (mm, rad), got {value!r}")


@dataclass(frozen=True)
class ConveyorLayout:
    """One belt from the master's drop point to its proximity sensor, and the slave arm at its end."""

    number: int
    slave: str
    start: tuple[float, float]
    end: tuple[float, float]
    belt_z_mm: float
    width_mm: float
    speed_mm_s: float
    slave_base: Pose

    @property
    def length_mm(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def direction(self) -> tuple[float, float]:
        dx, dy = self.end[0] - self.start[0], self.end[1] - self.start[1]
        n = math.hypot(dx, dy)
        return (dx / n, dy / n)

    def point(self, s_mm: float, lateral_mm: float = 0.0) -> tuple[float, float]:
        """The point `s_mm` along the belt from its start, `lateral_mm` to its left."""
        ux, uy = self.direction
        return (self.start[0] + ux * s_mm - uy * lateral_mm, self.start[1] + uy * s_mm + ux * lateral_mm)

    def along(self, x: float, y: float) -> tuple[float, float]:
        """(s, lateral) of a point in the master frame: distance along the belt and to its left."""
        ux, uy = self.direction
        dx, dy = x - self.start[0], y - self.start[1]
        return (dx * ux + dy * uy, -dx * uy + dy * ux)

    def to_slave(self, p: tuple[float, float, float]) -> tuple[float, float, float]:
        """A master-frame point in this slave's base frame."""
        b = self.slave_base
        c, s = math.cos(b.rz), math.sin(b.rz)
        dx, dy, dz = p[0] - b.x, p[1] - b.y, p[2] - b.z
        return (c * dx + s * dy, -s * dx + c * dy, dz)

    def from_slave(self, p: tuple[float, float, float]) -> tuple[float, float, float]:
        """A point of this slave's base frame in the master frame."""
        b = self.slave_base
        c, s = math.cos(b.rz), math.sin(b.rz)
        return (b.x + c * p[0] - s * p[1], b.y + s * p[0] + c * p[1], b.z + p[2])


@dataclass(frozen=True)
class LineLayout:
    """The whole line (see the module docstring for the ``[job]`` table it comes from)."""

    arm: ArmGeometry
    catalog_path: Path
    table_z_mm: float
    table_area: tuple[float, float, float, float]
    bin_radius_mm: float
    slave_poses: dict[str, Pose]
    conveyors: dict[int, ConveyorLayout] = field(default_factory=dict)

    def conveyor_of_slave(self, slave: str) -> ConveyorLayout:
        for conveyor in self.conveyors.values():
            if conveyor.slave == slave:
                return conveyor
        raise KeyError(f"no conveyor has slave {slave!r} (slaves: "
                       f"{', '.join(c.slave for c in self.conveyors.values())})")

    def slave_pose(self, name: str) -> Pose:
        if name not in self.slave_poses:
            raise KeyError(f"no slave pose {name!r} in [job.slave_poses] (poses: "
                           f"{', '.join(sorted(self.slave_poses)) or 'none'})")
        return self.slave_poses[name]

    def bins(self) -> dict[str, Pose]:
        """Size code -> the slave-frame release point of its bin (``bin_<code>`` poses)."""
        return {name[4:]: pose for name, pose in self.slave_poses.items() if name.startswith("bin_")}

    def on_table(self, x: float, y: float) -> bool:
        x0, x1, y0, y1 = self.table_area
        return x0 <= x <= x1 and y0 <= y <= y1

    @classmethod
    def from_job(cls, job: Params, station_dir: Path) -> LineLayout:
        """Read the station's ``[job]`` table; errors name the file, line and key."""
        catalog = job.get_path("catalog", base=station_dir)
        if not Path(catalog).is_file():
            raise job.error("catalog", f"catalog file not found: {catalog}")
        table_z = job.get_float("table_z_mm", 0.0)
        area = job.get_floats("table_area_mm", length=4)
        if not (area[0] < area[1] and area[2] < area[3]):
            raise job.error("table_area_mm", f"expected [x min, x max, y min, y max] with min < max, got {area}")
        bin_radius = job.get_float("bin_radius_mm", 60.0, positive=True)
        arm = ArmGeometry.from_params(job.table("arm", {}))
        poses_table = job.table("slave_poses")
        poses = {name: _pose(poses_table, name) for name in list(poses_table.keys())}
        for needed in ("pick", "ready"):
            if needed not in poses:
                raise poses_table.error(needed, "missing (required)")
        if not any(name.startswith("bin_") for name in poses):
            raise poses_table.error(None, "expected at least one bin pose, named bin_<size code> (bin_S = \"...\")")
        conveyors_table = job.table("conveyors")
        conveyors: dict[int, ConveyorLayout] = {}
        for key in list(conveyors_table.keys()):
            if not key.isdigit() or int(key) < 1:
                raise conveyors_table.error(key, "conveyors are numbered 1, 2, 3, ... ([job.conveyors.1])")
            conveyors[int(key)] = _conveyor(int(key), conveyors_table.table(key), poses["pick"])
        if not conveyors:
            raise conveyors_table.error(None, "expected at least one conveyor ([job.conveyors.1])")
        slaves = [c.slave for c in conveyors.values()]
        if len(set(slaves)) != len(slaves):
            raise conveyors_table.error(None, f"two conveyors have the same slave: {slaves}")
        job.mark_read("arm", "slave_poses", "conveyors")
        job.finish()
        return cls(arm, Path(catalog), table_z, (area[0], area[1], area[2], area[3]), bin_radius, poses,
                   dict(sorted(conveyors.items())))

    @classmethod
    def from_station_file(cls, top: Params, station_dir: Path) -> LineLayout:
        """The layout from a whole station file (its ``[job]`` table)."""
        if "job" not in top:
            raise ConfigError("job: the sorting line needs a [job] table (see docs/sorting-line.md)",
                              path=top.source.path if top.source is not None else None)
        return cls.from_job(top.table("job"), station_dir)


def _conveyor(number: int, p: Params, pick: Pose) -> ConveyorLayout:
    start = p.get_floats("start_mm", length=2)
    end = p.get_floats("end_mm", length=2)
    if math.dist(start, end) < 1.0:
        raise p.error("end_mm", "the belt's end must differ from its start")
    base = _pose(p, "slave_base")
    if abs(base.rx) > 1e-9 or abs(base.ry) > 1e-9:
        raise p.error("slave_base", "a slave stands upright: rx and ry must be 0 (x;y;z;0;0;yaw)")
    conveyor = ConveyorLayout(
        number=number,
        slave=p.get_str("slave"),
        start=(start[0], start[1]),
        end=(end[0], end[1]),
        belt_z_mm=p.get_float("belt_z_mm"),
        width_mm=p.get_float("width_mm", 80.0, positive=True),
        speed_mm_s=p.get_float("speed_mm_s", 100.0, positive=True),
        slave_base=base,
    )
    p.finish()
    seen = conveyor.to_slave((end[0], end[1], conveyor.belt_z_mm))
    if float(np.linalg.norm(np.subtract(seen, (pick.x, pick.y, pick.z)))) > _POSE_TOLERANCE_MM:
        raise p.error("slave_base", f"the belt's end (its proximity sensor) is at {seen[0]:.1f};{seen[1]:.1f};"
                                    f"{seen[2]:.1f} in this slave's frame, not at its pick pose {pick}: move "
                                    "the slave or the belt")
    return conveyor


def load_layout(station_params: Any, station_dir: Path) -> LineLayout:
    """The layout of a station (`cell.station.config.StationConfig` or its top-level `Params`)."""
    top = station_params.params if hasattr(station_params, "params") else station_params
    return LineLayout.from_station_file(top, station_dir)
