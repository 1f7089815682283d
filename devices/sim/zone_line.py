"""The simulated line of seed 004, section 6: the UR5 station between a SCARA and a mobile robot.

One model all three stations share (`cell.station.line`), stepped once per line tick:

- the OMRON i4-550L neighbour unloads parts into its unloading section (the ``slot``), inside the
  collision zone the UR5 picks from; here a simulated SCARA (`devices.scara.sim_robot`) takes parts
  arriving at its ``source`` and puts them down there;
- the UR5 (`devices.sim.ur5`) picks them from the slot, keeps accepted parts in its local storage when
  the AMR is away, and puts them on the AMR's deck when the AMR waits at the ``dock``;
- the Omron LD-90 (`devices.sim.amr`) drives parts back to the start of the line (``line_start``),
  where they leave the model as delivered.

Every part has one place at any time (source, a gripper, slot, storage, the AMR's deck, delivered,
or dropped: lost), so a part lost or duplicated in a hand-off shows in `summary()`. The world also
counts, from where the tools really are, every tick with two robots inside the collision zone
(``zone_violations``, the number that must stay 0): the handshake's own view is not trusted for it.

The stations' digital I/O runs over `devices.sim.wiring`: the UR5 controller's ``digital_in*`` /
``digital_out*`` (the robot device carries them, as the real controller does), the SCARA cell's I/O
module (``io_module``: ``in0..7`` / ``out0..7``) and the AMR's WiFi I/O module (``wifi_io``: ``in0..3``
/ ``out0..3``). The line file runs the wires between them; the world wires its own sensors
(``[sim.sensors]``: a part in the slot, at the source, in storage, on the AMR's deck; storage full) to
the inputs named there. Geometry is in the line's frame, mm; each arm's base sits at ``*_base`` (translation only).

``arms = "gantry"`` swaps both arms for Cartesian gantries (`devices.sim.cartesian`) on the same
geometry: no kinematics, so a property test can run thousands of schedules.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from devices.base import DeviceFault, OpStatus
from devices.factory import BuildContext, World, WorldContext
from devices.geometry import Pose
from devices.interfaces import Direction, RobotState
from devices.params import Params
from devices.scara.sim_robot import SimulatedScara
from devices.sim.amr import SimAMR
from devices.sim.cartesian import SimCartesianRobot
from devices.sim.ur5 import SimUR5
from devices.sim.vacuum import SimVacuumGripper
from devices.sim.wiring import WiredIO, Wiring

UR_DIGITAL: dict[str, Direction] = {**{f"digital_in{i}": "in" for i in range(8)},
                                    **{f"digital_out{i}": "out" for i in range(8)}}
IO_MODULE: dict[str, Direction] = {**{f"in{i}": "in" for i in range(8)}, **{f"out{i}": "out" for i in range(8)}}
WIFI_IO: dict[str, Direction] = {**{f"in{i}": "in" for i in range(4)}, **{f"out{i}": "out" for i in range(4)}}
SENSORS = ("slot_full", "source_part", "storage_any", "storage_full", "deck_full")


@dataclass(frozen=True)
class Box:
    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]

    def contains(self, p: Pose) -> bool:
        return self.x[0] <= p.x <= self.x[1] and self.y[0] <= p.y <= self.y[1] and self.z[0] <= p.z <= self.z[1]


@dataclass
class LinePart:
    id: str
    where: str                 # source, gripper:STATION, slot, storage, amr, delivered, dropped
    pose: Pose                 # line frame, where it was last put


@dataclass
class Arm:
    """A robot of the line with where its base sits (its tool in the line frame = base + tool pose)."""

    station: str
    robot: Any
    base: tuple[float, float, float]
    gripper: SimVacuumGripper | None = None
    inside_ticks: int = 0

    def tool(self) -> Pose:
        p = self.robot.tcp_pose()
        return Pose(p.x + self.base[0], p.y + self.base[1], p.z + self.base[2], p.rx, p.ry, p.rz)


class RobotOnWires:
    """A robot whose controller I/O is a side of the line's wiring (the UR5's ``digital_*``): a `Robot`
    and a `DigitalIO` in one device, as the real UR controller is."""

    def __init__(self, robot: Any, io: WiredIO) -> None:
        self.robot = robot
        self.io = io
        self.name: str = robot.name

    # Device
    def connect(self, timeout_s: float) -> None:
        self.robot.connect(timeout_s)
        self.io.connect(timeout_s)

    def close(self) -> None:
        self.robot.close()
        self.io.close()

    def fault(self) -> DeviceFault | None:
        fault: DeviceFault | None = self.robot.fault()
        return fault if fault is not None else self.io.fault()

    # Robot
    def joint_count(self) -> int:
        return int(self.robot.joint_count())

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        limits: Sequence[tuple[float, float]] = self.robot.joint_limits()
        return limits

    def reach_error(self, pose: Pose) -> str | None:
        problem: str | None = self.robot.reach_error(pose)
        return problem

    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        status: OpStatus[None] = self.robot.move_joints(joints, speed, accel)
        return status

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        status: OpStatus[None] = self.robot.move_linear(pose, speed, accel)
        return status

    def stop(self) -> None:
        self.robot.stop()

    def tcp_pose(self) -> Pose:
        pose: Pose = self.robot.tcp_pose()
        return pose

    def joint_positions(self) -> tuple[float, ...]:
        return tuple(self.robot.joint_positions())

    def state(self) -> RobotState:
        state: RobotState = self.robot.state()
        return state

    # DigitalIO
    def signals(self) -> Mapping[str, Direction]:
        return self.io.signals()

    def read(self, signal: str) -> bool:
        return self.io.read(signal)

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        return self.io.write(signal, value)

    # Steppable
    def step(self, now: float) -> None:
        self.robot.step(now)


class StationView(World):
    """The line as one station sees it: builds that station's devices on the shared model."""

    def __init__(self, line: ZoneLineWorld, station: str) -> None:
        self.line = line
        self.station = station

    def device(self, ctx: BuildContext) -> Any:
        return self.line.build_device(self.station, ctx)

    def step(self, now: float) -> None:
        pass   # the line steps the shared model once per tick

    def summary(self) -> dict[str, Any]:
        return {}


@dataclass
class _Geometry:
    zone: Box
    slot: Pose
    source: Pose
    storage: Pose
    storage_capacity: int
    dock: Pose                 # the AMR's pose at the dock (its deck is deck_mm above it)
    deck_mm: float
    line_start: Pose
    catch_mm: float
    bases: dict[str, tuple[float, float, float]] = field(default_factory=dict)


class ZoneLineWorld(World):
    """The line's shared model (registered as world ``zone_line``); see the module docstring."""

    def __init__(self, ctx: WorldContext) -> None:
        p = ctx.params
        self.clock = ctx.clock
        self.seed = ctx.seed
        self.rng = np.random.default_rng([ctx.seed, 0])
        self.wiring = Wiring(ctx.clock, np.random.default_rng([ctx.seed, 1]))
        self.max_parts = p.get_int("parts", 0, min=0)
        self.part_every_s = p.get_float("part_every_s", 3.0, positive=True)
        self.arms = p.get_str("arms", "real", choices=("real", "gantry"))
        self.ur5_home = p.get_floats("ur5_home", [0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0], length=6)
        self.scara_home = p.get_floats("scara_home", None, length=3)
        self.geo = _Geometry(
            zone=_box(p.table("zone")), slot=_pose(p, "slot"), source=_pose(p, "source"),
            storage=_pose(p, "storage"), storage_capacity=p.get_int("storage_capacity", 4, min=0),
            dock=_pose(p, "dock"), deck_mm=p.get_float("deck_mm", 60.0, min=0.0),
            line_start=_pose(p, "line_start"), catch_mm=p.get_float("catch_mm", 5.0, positive=True),
            bases={"ur5": _xyz(p, "ur5_base", [0.0, 0.0, 0.0]), "scara": _xyz(p, "scara_base", [850.0, -300.0, 0.0])})
        self.sensor_table = p.table("sensors", {})
        self.sensor_targets: dict[str, list[tuple[str, str]]] = {}
        for name in list(self.sensor_table.keys()):
            if name not in SENSORS:
                raise self.sensor_table.error(name, f"unknown sensor (sensors: {', '.join(SENSORS)})")
            targets = self.sensor_table.raw(name)
            if not isinstance(targets, list) or not all(isinstance(t, str) and "." in t for t in targets):
                raise self.sensor_table.error(name, "expected a list of \"STATION.INPUT\"")
            self.sensor_targets[name] = [(t.split(".", 1)[0], t.split(".", 1)[1]) for t in targets]
        p.finish()
        self.parts: list[LinePart] = []
        self._places: dict[str, list[LinePart]] = {}   # where -> the parts there, oldest first
        self._sensed: dict[str, bool] = {}
        self.arms_by_station: dict[str, Arm] = {}
        self.amr: SimAMR | None = None
        self.sides: dict[str, WiredIO] = {}
        self.sensors = self.wiring.side("sensors", dict.fromkeys(SENSORS, "out"))
        self.zone_violations = 0
        self.storage_peak = 0
        self.delivered: list[str] = []
        self._last_taken = ctx.clock.now() - self.part_every_s
        self._views: dict[str, StationView] = {}

    # -- the line's side ----------------------------------------------------------------------------
    def station_world(self, station: str) -> World:
        view = self._views.get(station)
        if view is None:
            view = self._views[station] = StationView(self, station)
        return view

    def connect(self, source: str, output: str, dest: str, input: str, *, delay_s: float, jitter_s: float) -> None:
        for station in (source, dest):
            if station not in self.sides:
                raise ValueError(f"station {station} has no I/O on the simulated line (its devices build none)")
        self.wiring.connect(self.sides[source], output, self.sides[dest], input, delay_s=delay_s, jitter_s=jitter_s)

    def ready(self) -> None:
        """Wire the world's sensors to the inputs `[sim.sensors]` names (once every station is built)."""
        for name, targets in self.sensor_targets.items():
            for station, signal in targets:
                if station not in self.sides:
                    raise self.sensor_table.error(name, f"station {station!r} has no I/O on the simulated line")
                try:
                    self.wiring.connect(self.sensors, name, self.sides[station], signal)
                except ValueError as exc:
                    raise self.sensor_table.error(name, str(exc)) from None
        for sensor in self.sensor_targets:
            self._sensed[sensor] = self._sensor(sensor)
            self.sensors.write(sensor, self._sensed[sensor])

    # -- devices ------------------------------------------------------------------------------------
    def build_device(self, station: str, ctx: BuildContext) -> Any:
        kind = (ctx.params.get_str("model", None) if ctx.kind == "sim" else None) or ctx.kind
        for key in list(ctx.params.keys()):
            ctx.params.mark_read(key)   # the real device's parameters (host, port, ...) do not apply here
        if kind in ("ur_rtde", "ur5"):
            return self._ur5(station, ctx.role)
        if kind in ("scara_sim", "clearcore", "scara"):
            return self._scara(station, ctx.role)
        if kind == "amr":
            return self._amr(station, ctx.role)
        if kind in ("io_module", "wifi_io"):
            return self._side(station, IO_MODULE if kind == "io_module" else WIFI_IO)
        if kind in ("io_vacuum", "vacuum"):
            if station not in self.arms_by_station:
                ctx.device(str(ctx.params.data.get("io", "robot")))   # the cup rides on the arm: build it first
            arm = self.arms_by_station.get(station)
            if arm is None:
                raise ValueError(f"station {station}: a vacuum gripper needs an arm (ur5 or scara) first")
            arm.gripper = SimVacuumGripper(self.clock, arm.tool, pick=lambda tool: self._pick(station, tool),
                                           release=lambda part, tool: self._release(part, tool), name=ctx.role)
            return arm.gripper
        raise ValueError(f"the zone line has no '{kind}' device (it has ur5, scara_sim, amr, io_module, wifi_io, "
                         "io_vacuum)")

    def _side(self, station: str, signals: Mapping[str, Direction]) -> WiredIO:
        if station in self.sides:
            raise ValueError(f"station {station} already has its I/O on the line")
        side = self.sides[station] = self.wiring.side(station, signals)
        return side

    def _ur5(self, station: str, role: str) -> Any:
        if station in self.arms_by_station:
            raise ValueError(f"station {station} already has an arm")
        ur5 = SimUR5(self.clock, name=role, home=self.ur5_home)
        robot: Any = ur5
        if self.arms == "gantry":
            robot = SimCartesianRobot(self.clock, name=role, limits=((-2000.0, 2000.0), (-2000.0, 2000.0),
                                                                      (-500.0, 1500.0)), start=ur5.tcp_pose())
        device = RobotOnWires(robot, self._side(station, UR_DIGITAL))
        self.arms_by_station[station] = Arm(station, robot, self.geo.bases["ur5"])
        return device

    def _scara(self, station: str, role: str) -> Any:
        if station in self.arms_by_station:
            raise ValueError(f"station {station} already has an arm")
        scara = SimulatedScara(self.clock, name=role, start_joints=self.scara_home, rng=np.random.default_rng(
            [self.seed, 2]))
        robot: Any = scara
        if self.arms == "gantry":
            robot = SimCartesianRobot(self.clock, name=role, limits=((-2000.0, 2000.0), (-2000.0, 2000.0),
                                                                      (-500.0, 1500.0)), start=scara.tcp_pose())
        self.arms_by_station[station] = Arm(station, robot, self.geo.bases["scara"])
        return robot

    def _amr(self, station: str, role: str) -> SimAMR:
        if self.amr is not None:
            raise ValueError("the zone line has one AMR")
        self.amr = SimAMR(self.clock, name=role, start=Pose(self.geo.dock.x, self.geo.dock.y, 0.0))
        return self.amr

    # -- parts --------------------------------------------------------------------------------------
    def _at(self, where: str) -> list[LinePart]:
        return self._places.get(where, [])

    def _put(self, part: LinePart, where: str) -> None:
        """Move `part` to `where`: the one place it is from now on."""
        if part.where:
            self._places[part.where].remove(part)
        part.where = where
        self._places.setdefault(where, []).append(part)
        if where == "storage":
            self.storage_peak = max(self.storage_peak, len(self._places[where]))

    def _deck(self) -> Pose | None:
        """Where a part goes on the AMR's deck now; None unless the AMR stands at the dock."""
        amr = self.amr
        if amr is None or amr.moving:
            return None
        p = amr.tcp_pose()
        if p.distance_to(Pose(self.geo.dock.x, self.geo.dock.y, 0.0)) > self.geo.catch_mm:
            return None
        return Pose(p.x, p.y, self.geo.deck_mm)

    def _near(self, tool: Pose, place: Pose) -> bool:
        return tool.distance_to(place) <= self.geo.catch_mm

    def _pick(self, station: str, tool: Pose) -> str | None:
        geo = self.geo
        for where, place in (("source", geo.source), ("slot", geo.slot), ("storage", geo.storage)):
            parts = self._at(where)
            if parts and self._near(tool, place):
                part = parts[-1]   # storage is a stack: the last part put there comes out first
                self._put(part, f"gripper:{station}")
                if where == "source":
                    self._last_taken = self.clock.now()
                return part.id
        return None

    def _release(self, part_id: str, tool: Pose) -> None:
        part = next(p for p in self.parts if p.id == part_id)
        part.pose = tool
        geo = self.geo
        deck = self._deck()
        if self._near(tool, geo.slot) and not self._at("slot"):
            self._put(part, "slot")
        elif self._near(tool, geo.storage) and len(self._at("storage")) < geo.storage_capacity:
            self._put(part, "storage")
        elif deck is not None and self._near(tool, deck) and not self._at("amr"):
            self._put(part, "amr")
        else:
            self._put(part, "dropped")   # nowhere to land (a full slot, an AMR that is not there): lost

    def _sensor(self, name: str) -> bool:
        if name == "slot_full":
            return bool(self._at("slot"))
        if name == "source_part":
            return bool(self._at("source"))
        if name == "storage_any":
            return bool(self._at("storage"))
        if name == "deck_full":
            return bool(self._at("amr"))
        return len(self._at("storage")) >= self.geo.storage_capacity

    # -- stepping -----------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        for arm in self.arms_by_station.values():
            arm.robot.step(now)
            if arm.gripper is not None:
                arm.gripper.step(now)
        if self.amr is not None:
            self.amr.step(now)
            self._deliver()
        more = self.max_parts == 0 or len(self.parts) < self.max_parts
        if more and not self._at("source") and now - self._last_taken >= self.part_every_s - 1e-9:
            part = LinePart(f"P{len(self.parts) + 1:04d}", "", self.geo.source)
            self.parts.append(part)
            self._put(part, "source")
        for sensor in self.sensor_targets:
            value = self._sensor(sensor)
            if self._sensed.get(sensor) is not value:
                self._sensed[sensor] = value
                self.sensors.write(sensor, value)
        self.wiring.step(now)
        inside = 0
        for arm in self.arms_by_station.values():
            if self.geo.zone.contains(arm.tool()):
                arm.inside_ticks += 1
                inside += 1
        if inside >= 2:
            self.zone_violations += 1

    def _deliver(self) -> None:
        amr = self.amr
        assert amr is not None
        if amr.moving or amr.tcp_pose().distance_to(self.geo.line_start) > self.geo.catch_mm:
            return
        for part in list(self._at("amr")):
            self._put(part, "delivered")
            self.delivered.append(part.id)

    def finished(self) -> bool:
        """Every part of the run has come to an end: delivered to the start of the line, or lost."""
        if self.max_parts == 0 or len(self.parts) < self.max_parts:
            return False
        return len(self._at("delivered")) + len(self._at("dropped")) == len(self.parts)

    def summary(self) -> dict[str, Any]:
        counts: dict[str, int] = {}
        for where, parts in self._places.items():
            if parts:
                counts[where.split(":")[0]] = counts.get(where.split(":")[0], 0) + len(parts)
        unique = set(self.delivered)
        return {"parts_in": len(self.parts), "parts_delivered": len(unique), "parts_lost": counts.get("dropped", 0),
                "parts_duplicated": len(self.delivered) - len(unique),
                "where": counts, "storage_peak": self.storage_peak, "zone_violations": self.zone_violations,
                "zone_inside_ticks": {arm.station: arm.inside_ticks for arm in self.arms_by_station.values()}}


def _pose(p: Params, key: str) -> Pose:
    return Pose.from_seq(p.get_floats(key, length=3))


def _xyz(p: Params, key: str, default: list[float]) -> tuple[float, float, float]:
    x, y, z = p.get_floats(key, default, length=3)
    return (x, y, z)


def _box(t: Params) -> Box:
    def axis(key: str) -> tuple[float, float]:
        lo, hi = t.get_floats(key, length=2)
        if not lo < hi:
            raise t.error(key, f"expected [min, max] with min < max, got [{lo:g}, {hi:g}]")
        return (lo, hi)

    box = Box(axis("x"), axis("y"), axis("z"))
    t.finish()
    return box


def build(ctx: WorldContext) -> ZoneLineWorld:
    return ZoneLineWorld(ctx)


__all__ = ["RobotOnWires", "StationView", "ZoneLineWorld", "build"]
