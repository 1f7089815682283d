"""The simulated line of seed 004, section 6: the UR5 station between a SCARA and a mobile robot.

One model all three stations share (`cell.station.line`), stepped once per line tick:

- the OMRON i4-550L neighbour unloads parts into its unloading section (the ``slot``), inside the
  collision zone the UR5 picks from; here a simulated SCARA (`devices.scara.sim_robot`) takes parts
  arriving at its ``source`` and puts them down there;
- the UR5 (`devices.ur.sim`) picks them from the slot, keeps accepted parts in its local storage when
  the AMR is away, and puts them on the AMR's deck when the AMR waits at the ``dock``;
- the Omron LD-90 (`devices.amr.sim`) drives parts back to the start of the line (``line_start``),
  where they leave the model as delivered.

Every part has one place at any time (source, a gripper, slot, storage, the AMR's deck, delivered,
or dropped: lost), so a part lost or duplicated in a hand-off shows in `summary()`. The world also
judges, every tick, the two arms by their whole bodies (`devices.collision.arms`: a capsule per link
from each arm's kinematics, its tool, the part it holds): a tick counts in ``zone_violations`` (the
number that must stay 0) when both arms have any volume inside the zone (a box or a convex
polyhedron), or when the smallest distance between the two bodies falls under ``clearance_mm``; the
smallest distance over the run is ``min_clearance_mm``. The handshake's own view is not trusted for
it, and the volumes are the world's own (``[sim.volumes.STATION]``), not the stations'.

The stations' digital I/O runs over `worlds.common.wiring`: the UR5 controller's ``digital_in*`` /
``digital_out*`` (the robot device carries them, as the real controller does), the SCARA cell's I/O
module (``io_module``: ``in0..7`` / ``out0..7``) and the AMR's WiFi I/O module (``wifi_io``: ``in0..3``
/ ``out0..3``). The line file runs the wires between them; the world wires its own sensors
(``[sim.sensors]``: a part in the slot, at the source, in storage, on the AMR's deck; storage full) to
the inputs named there. Geometry is in the line's frame, mm; each arm's base sits at ``*_base`` (translation only).

``arms = "gantry"`` swaps both arms for Cartesian gantries (`devices.cartesian.sim`) on the same
geometry: no kinematics, so a property test can run thousands of schedules.

**The QC station in the line.** With a ``[sim.qc]`` table, the station it names (``station = "ur5"``)
is the real quality station of seed 004: its devices (the UR5's vacuum cup on the tool I/O, the
flange camera, the Mako over the backlight) run on the QC cell's physics (`worlds.qc.world`,
with the rest of ``[sim.qc]`` as its ``[sim]`` table and the station's own ``[parts]`` and
``[storage]``), and the parts are the QC cell's: made with their defects at the SCARA's source,
laid somewhere in the picking zone when the SCARA lets one go over its unloading section (the
``slot`` is the middle of that zone), picked by the seal of the cup, measured, put in the reject bin,
on the pallet (the local storage) or on the AMR's deck (``deck_size`` around the AMR when it stands at
the dock). The QC cell's places are mirrored here (``reject_bin`` added), so every part still has
one place in the line; the sensors ``pallet_full`` and ``pallet_empty`` read its pallet. The UR5's
base is the QC cell's robot frame (line frame minus ``ur5_base``).

**One cell of a line of cells.** ``cell line`` runs the QC station with its SCARA as one cell and the
AMR as another (`cell.line.cells` cuts ``[sim]`` down to each cell's stations), each in its own
process with its own copy of this world, and the parts cross between them through the broker
(`cell.line.handoff`). Without the AMR, the dock is the cell's **exit**: a transfer table at the dock
where the UR5 puts accepted parts down; the world says "ready" on the inputs ``[sim.exit] ready``
names (the AMR's ready on the UR5's ``digital_in2``) while the table is empty and the exit is open
(`exit_open`: the buffer to the next cell has room), and the part leaves the table ``clear_s`` after
it was put there (handed over). Without arms, the dock is the AMR cell's **entry**: a part handed
over reaches it (`receive_part`, in the order sent, after the transport delay) and is put on the
AMR's deck while the AMR stands at the dock; no parts are made at the SCARA's source.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from algo.geometry import Pose
from devices.amr.sim import SimAMR
from devices.base import DeviceFault, OpStatus
from devices.cartesian.sim import SimCartesianRobot
from devices.collision.arms import ArmBody, ArmVolumes, body_for, read_arm_volumes
from devices.collision.shapes import Capsule, ZoneVolume, min_distance, read_zone_volume
from devices.factory import BuildContext, World, WorldContext
from devices.interfaces import DigitalIO, Direction
from devices.kinds import DeviceKind, simulate
from devices.params import Params, TomlSource
from devices.robot_proxy import RobotProxy
from devices.scara.sim_robot import SimulatedScara
from devices.ur.sim import SimUR5
from devices.vacuum.sim import SimVacuumGripper
from worlds.common.hooks import hook_names, inner_hook
from worlds.common.wiring import WiredIO, Wiring
from worlds.qc.places import GRIPPER as QC_GRIPPER
from worlds.qc.places import STORAGE_PREFIX, SimPart
from worlds.qc.world import Deck, LineSeam, NextPart, QCCellWorld

UR_DIGITAL: dict[str, Direction] = {**{f"digital_in{i}": "in" for i in range(8)},
                                    **{f"digital_out{i}": "out" for i in range(8)}}
IO_MODULE: dict[str, Direction] = {**{f"in{i}": "in" for i in range(8)}, **{f"out{i}": "out" for i in range(8)}}
WIFI_IO: dict[str, Direction] = {**{f"in{i}": "in" for i in range(4)}, **{f"out{i}": "out" for i in range(4)}}
SENSORS = ("slot_full", "source_part", "storage_any", "storage_full", "deck_full", "pallet_full", "pallet_empty",
           "exit_ready")
QC_SENSORS = ("pallet_full", "pallet_empty")     # only with a QC station ([sim.qc])
# Places where a part's journey through the line ends.
FINAL = ("delivered", "dropped", "reject_bin")


@dataclass
class LinePart:
    id: str
    where: str                 # source, gripper:STATION, slot, storage, amr, delivered, dropped, reject_bin
    pose: Pose                 # line frame, where it was last put
    body: SimPart | None = None        # with a QC station: the physical part (geometry, truth)
    order: NextPart | None = None      # ... and how it was ordered (where it lands in the picking zone)


@dataclass
class Arm:
    """A robot of the line with where its base sits (its tool in the line frame = base + tool pose)."""

    station: str
    robot: Any
    base: tuple[float, float, float]
    body: ArmBody = field(default_factory=lambda: body_for(None))
    gripper: SimVacuumGripper | None = None
    inside_ticks: int = 0

    def tool(self) -> Pose:
        p = self.robot.tcp_pose()
        return Pose(p.x + self.base[0], p.y + self.base[1], p.z + self.base[2], p.rx, p.ry, p.rz)

    def volumes(self, holding: bool) -> list[Capsule]:
        """The arm's capsules (links, tool, the part when `holding`) in the line frame."""
        caps = self.body.capsules(self.robot.joint_positions(), self.robot.tcp_pose(), holding=holding)
        return [c.moved(self.base) for c in caps]


class RobotOnWires(RobotProxy):
    """A robot whose controller I/O is a side of the line's wiring (the UR5's ``digital_*``): a `Robot`
    and a `DigitalIO` in one device, as the real UR controller is. Signals of the robot's own that are
    not on the wiring (the UR5's tool I/O, where the vacuum cup is) stay the robot's.

    Its ``sim_*`` hooks are the robot's and the wiring side's (`worlds.common.hooks`), the robot's first:
    a scenario drops, sticks or bounces a wired input (``sim_drop("digital_in5")``) as on any other
    station's I/O; ``sim_link_lost`` is the robot's RTDE link, ``sim_wiring_lost`` the wired side's.
    """

    def __init__(self, robot: Any, io: WiredIO) -> None:
        self.robot = robot
        self.io = io
        self.name: str = robot.name
        wired = io.signals()
        own = robot.signals() if callable(getattr(robot, "signals", None)) else {}
        self._own: dict[str, Direction] = {name: d for name, d in own.items() if name not in wired}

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

    # DigitalIO
    def signals(self) -> Mapping[str, Direction]:
        return {**self.io.signals(), **self._own}

    def read(self, signal: str) -> bool:
        if signal in self._own:
            return bool(self.robot.read(signal))
        return self.io.read(signal)

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        if signal in self._own:
            status: OpStatus[None] = self.robot.write(signal, value)
            return status
        return self.io.write(signal, value)

    # Steppable
    def step(self, now: float) -> None:
        self.robot.step(now)

    # Test-only hooks: the inner devices'
    def __getattr__(self, name: str) -> Any:
        if name in ("robot", "io"):
            raise AttributeError(name)   # not built yet (copy, pickle): no hooks to look in
        return inner_hook(self, name, (self.robot, self.io))

    def __dir__(self) -> list[str]:
        return sorted({*super().__dir__(), *hook_names((self.robot, self.io))})

    def sim_set_input(self, signal: str, value: bool) -> None:
        """A scenario drives an input: the robot's own as the robot does; a wired one is held at `value`
        (a stuck wire) until `sim_restore`."""
        if signal in self._own:
            self.robot.sim_set_input(signal, value)
        else:
            self.io.sim_stick(signal, value)

    def sim_wiring_lost(self, lost: bool = True) -> None:
        """The wired side's link (the robot's own is `sim_link_lost`)."""
        self.io.sim_link_lost(lost)


class StationView(World):
    """The line as one station sees it: builds that station's devices on the shared model, offering the
    line's stand-ins (`devices.kinds`) for this station."""

    title = "the zone line"

    def __init__(self, line: ZoneLineWorld, station: str) -> None:
        self.line = line
        self.station = station

    def device(self, ctx: BuildContext) -> Any:
        return self.line.build_device(self.station, ctx)

    def __getattr__(self, name: str) -> Any:
        # The line's stand-ins (`simulate_ur5(station, ctx)`, ...), for this station.
        if name.startswith("simulate_") and name != "simulate_" and "line" in self.__dict__:
            return partial(getattr(self.line, name), self.station)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def step(self, now: float) -> None:
        pass   # the line steps the shared model once per tick

    def summary(self) -> dict[str, Any]:
        return {}


@dataclass
class _Geometry:
    zone: ZoneVolume
    slot: Pose
    source: Pose
    storage: Pose
    storage_capacity: int
    dock: Pose                 # the AMR's pose at the dock (its deck is deck_mm above it)
    deck_mm: float
    deck_size: tuple[float, float]   # the deck's top, x by y (mm): where a part put down lands on it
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
            zone=read_zone_volume(p.table("zone")), slot=_pose(p, "slot"), source=_pose(p, "source"),
            storage=_pose(p, "storage"), storage_capacity=p.get_int("storage_capacity", 4, min=0),
            dock=_pose(p, "dock"), deck_mm=p.get_float("deck_mm", 60.0, min=0.0),
            deck_size=_size(p, "deck_size", [300.0, 300.0]), line_start=_pose(p, "line_start"),
            catch_mm=p.get_float("catch_mm", 5.0, positive=True),
            bases={"ur5": _xyz(p, "ur5_base", [0.0, 0.0, 0.0]), "scara": _xyz(p, "scara_base", [850.0, -300.0, 0.0])})
        self.clearance_mm = p.get_float("clearance_mm", 0.0, min=0.0)
        vol = p.table("volumes", {})
        self._volumes: dict[str, ArmVolumes] = {name: read_arm_volumes(vol.table(name)) for name in list(vol.keys())}
        # The QC station of the line (see the module docstring): its cell is built with its first device.
        qc = p.table("qc", None)
        self.qc_station: str | None = qc.get_str("station", "ur5") if qc.data else None
        self._qc_params = Params({k: v for k, v in qc.data.items() if k != "station"}, source=p.source,
                                 prefix=qc.prefix)
        self._qc_seed = ctx.seed
        self.qc: QCCellWorld | None = None
        self.qc_station_name: str | None = None
        exit_table = p.table("exit", {})
        self._exit_targets = exit_table.raw("ready", [])
        if not isinstance(self._exit_targets, list) or not all(isinstance(t, str) and "." in t
                                                               for t in self._exit_targets):
            raise exit_table.error("ready", "expected a list of \"STATION.INPUT\"")
        self._exit_clear_s = exit_table.get_float("clear_s", 1.0, min=0.0)
        exit_table.finish()
        self._exit_open = False          # told by the cell's daemon (cell.line.handoff)
        self._exit_since: float | None = None
        self.entry_mode = False          # decided in ready(): an AMR and no arms
        self.sensor_table = p.table("sensors", {})
        self.sensor_targets: dict[str, list[tuple[str, str]]] = {}
        for name in list(self.sensor_table.keys()):
            if name not in SENSORS:
                raise self.sensor_table.error(name, f"unknown sensor (sensors: {', '.join(SENSORS)})")
            if name in QC_SENSORS and self.qc_station is None:
                raise self.sensor_table.error(name, "a pallet sensor needs a QC station in the line ([sim.qc])")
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
        self.both_inside_ticks = 0           # of the violations: both arms with a volume in the zone
        self.too_close_ticks = 0             # ... the two bodies nearer than clearance_mm
        self.min_clearance_mm = float("inf")
        self.min_clearance_links: tuple[str, str] | None = None
        self.storage_peak = 0
        self.delivered: list[str] = []
        self._by_id: dict[str, LinePart] = {}
        self.arrivals: dict[str, int] = {}       # place -> parts that arrived there (the hand-off counts)
        self.stored_once: dict[str, bool] = {}   # part id -> it was in the local storage at some point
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
        if self.qc_station is not None and self.qc is None:
            raise self._qc_params.error("station", f"station {self.qc_station!r} of the line built no QC devices "
                                                   "(no such station, or it has no UR5 and vacuum cup)")
        for name, targets in self.sensor_targets.items():
            for station, signal in targets:
                if station not in self.sides:
                    raise self.sensor_table.error(name, f"station {station!r} has no I/O on the simulated line")
                try:
                    self.wiring.connect(self.sensors, name, self.sides[station], signal)
                except ValueError as exc:
                    raise self.sensor_table.error(name, str(exc)) from None
        self.entry_mode = self.amr is not None and not self.arms_by_station
        if self.amr is None and self._exit_targets:
            self.sensor_targets["exit_ready"] = [(t.split(".", 1)[0], t.split(".", 1)[1]) for t in self._exit_targets]
            for t in self._exit_targets:
                station, signal = t.split(".", 1)
                if station not in self.sides:
                    raise ValueError(f"[sim.exit] ready: station {station!r} has no I/O on the simulated line")
                self.wiring.connect(self.sensors, "exit_ready", self.sides[station], signal)
        for sensor in self.sensor_targets:
            self._sensed[sensor] = self._sensor(sensor)
            self.sensors.write(sensor, self._sensed[sensor])

    # -- a cell of a line of cells (cell.line.handoff) -------------------------------------------------
    def exit_open(self, open_: bool) -> None:
        """The buffer to the next cell has room (the daemon says so every tick)."""
        self._exit_open = open_

    def receive_part(self, part_id: str, part_type: str | None = None) -> None:
        """A part handed over by the cell upstream has reached the entry (the dock): it waits there."""
        part = LinePart(part_id, "", self.geo.dock)
        self.parts.append(part)
        self._by_id[part.id] = part
        self._put(part, "entry")

    # -- devices ------------------------------------------------------------------------------------
    def build_device(self, station: str, ctx: BuildContext) -> Any:
        return simulate(self.station_world(station), ctx)

    # Stand-ins (devices.kinds), one station's: `StationView` offers each for its station.
    def simulate_ur5(self, station: str, ctx: BuildContext) -> Any:
        ctx.params.mark_read(*ctx.params.keys())   # the real device's parameters (host, port, ...) do not apply here
        device = self._ur5(station, ctx.role)
        if station == self.qc_station:
            self._qc_cell(station, ctx)
        return device

    def simulate_scara(self, station: str, ctx: BuildContext) -> Any:
        ctx.params.mark_read(*ctx.params.keys())
        return self._scara(station, ctx.role)

    def simulate_amr(self, station: str, ctx: BuildContext) -> Any:
        ctx.params.mark_read(*ctx.params.keys())
        return self._amr(station, ctx.role)

    def simulate_io_module(self, station: str, ctx: BuildContext) -> Any:
        ctx.params.mark_read(*ctx.params.keys())
        return self._side(station, IO_MODULE)

    def simulate_wifi_io(self, station: str, ctx: BuildContext) -> Any:
        ctx.params.mark_read(*ctx.params.keys())
        return self._side(station, WIFI_IO)

    def simulate_vacuum(self, station: str, ctx: BuildContext) -> Any:
        if station == self.qc_station:
            return self._qc_cell(station, ctx).device(ctx)   # the QC cell reads these devices' tables itself
        ctx.params.mark_read(*ctx.params.keys())
        if station not in self.arms_by_station:
            ctx.device(str(ctx.params.data.get("io", "robot")))   # the cup rides on the arm: build it first
        arm = self.arms_by_station.get(station)
        if arm is None:
            raise ValueError(f"station {station}: a vacuum gripper needs an arm (ur5 or scara) first")
        arm.gripper = SimVacuumGripper(self.clock, arm.tool, pick=lambda tool: self._pick(station, tool),
                                       release=lambda part, tool: self._release(part, tool), name=ctx.role)
        return arm.gripper

    def simulate_camera(self, station: str, ctx: BuildContext) -> Any:
        if station == self.qc_station:
            return self._qc_cell(station, ctx).device(ctx)
        raise ValueError(f"the zone line simulates cameras for its QC station only ([sim.qc] station = "
                         f"{self.qc_station or 'none'!r}, not {station!r})")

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
        self.arms_by_station[station] = Arm(station, robot, self.geo.bases["ur5"], self._body(station, robot))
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
        self.arms_by_station[station] = Arm(station, robot, self.geo.bases["scara"], self._body(station, robot))
        return robot

    def _body(self, station: str, robot: Any) -> ArmBody:
        return body_for(robot, self._volumes.get(station))

    def _qc_cell(self, station: str, ctx: BuildContext) -> QCCellWorld:
        """The QC cell of the line's QC station, built with the station's first device that needs it."""
        if self.qc is not None:
            return self.qc
        if station not in self.arms_by_station:
            ctx.device("robot")   # the cell's cup and cameras ride on (or look from) the UR5: build it first
            if self.qc is not None:
                return self.qc
        arm = self.arms_by_station.get(station)
        ur5 = arm.robot if arm is not None else None
        if not isinstance(ur5, SimUR5):
            raise ValueError(f"station {station}: the QC cell needs the simulated UR5 (arms = \"real\", and a "
                             "robot of kind ur_rtde)")
        source = ctx.params.source
        if source is None:
            raise ValueError(f"station {station}: the QC cell needs the station's file ([parts], [storage])")
        self.qc_station_name = _station_name(source)
        seam = LineSeam(station=source, robot=ur5, deck=self._qc_deck)
        self.qc = QCCellWorld(WorldContext(params=self._qc_params, clock=self.clock, seed=self._qc_seed,
                                           station_dir=ctx.station_dir), seam)
        self.qc.places.listeners.append(self._qc_moved)
        return self.qc

    def _qc_deck(self) -> Deck | None:
        """The AMR's deck in the QC cell's (the UR5's base) frame, while the AMR stands at the dock."""
        deck = self._deck()
        if deck is None:
            return None
        bx, by, bz = self.geo.bases["ur5"]
        return Deck(deck.x - bx, deck.y - by, deck.z - bz, self.geo.deck_size)

    def _qc_moved(self, body: SimPart, place: str, now: float) -> None:
        """The QC cell moved a part: the line's place for it follows."""
        part = self._by_id.get(body.id)
        if part is None:
            return   # a foreign object a test put on the pallet (sim_storage_full): not a part of the line
        if place == QC_GRIPPER:
            where = f"gripper:{self.qc_station}"
        elif place.startswith(STORAGE_PREFIX):
            where = "storage"
        elif place == "feeder":
            where = "slot"
        else:
            where = place    # reject_bin, amr, delivered, dropped, shipped
        self._put(part, where)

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
        self.arrivals[where] = self.arrivals.get(where, 0) + 1
        if where == "amr" and self.stored_once.get(part.id):
            self.arrivals["amr_from_storage"] = self.arrivals.get("amr_from_storage", 0) + 1
        if where == "storage":
            self.stored_once[part.id] = True
            self.storage_peak = max(self.storage_peak, len(self._places[where]))

    def _deck(self) -> Pose | None:
        """Where a part goes on the AMR's deck now; None unless the AMR stands at the dock (or, in a cell
        without the AMR, the exit's table is empty and open)."""
        amr = self.amr
        if amr is None and self._exit_targets:
            exit_free = self._exit_open and not self._at("amr")
            return Pose(self.geo.dock.x, self.geo.dock.y, self.geo.deck_mm) if exit_free else None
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
        # With a QC station, the parts in the slot and the storage are the QC cell's (its cup's physics).
        places = [("source", geo.source)] if self.qc is not None else [
            ("source", geo.source), ("slot", geo.slot), ("storage", geo.storage)]
        for where, place in places:
            parts = self._at(where)
            if parts and self._near(tool, place):
                part = parts[-1]   # storage is a stack: the last part put there comes out first
                self._put(part, f"gripper:{station}")
                if where == "source":
                    self._last_taken = self.clock.now()
                return part.id
        return None

    def _release(self, part_id: str, tool: Pose) -> None:
        part = self._by_id[part_id]
        part.pose = tool
        geo = self.geo
        deck = self._deck()
        if self.qc is not None and part.body is not None:
            # The SCARA lets the part go over its unloading section: it lands in the QC cell's picking zone.
            if self._near(tool, geo.slot) and not self._at("slot") and not self.qc.places.feeder:
                self._put(part, "slot")
                self.qc.lay(part.body, self.clock.now(), part.order)
            else:
                self._put(part, "dropped")
            return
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
        if name == "exit_ready":
            return self._deck() is not None
        if name in QC_SENSORS:
            assert self.qc is not None
            return self.qc.pallet_full if name == "pallet_full" else self.qc.pallet_empty
        return len(self._at("storage")) >= self.geo.storage_capacity

    # -- stepping -----------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        for arm in self.arms_by_station.values():
            arm.robot.step(now)
            if arm.gripper is not None:
                arm.gripper.step(now)
        if self.qc is not None:
            self.qc.step(now)    # the UR5's cup (seal, release), its cameras, the pallet
        if self.amr is not None:
            self.amr.step(now)
            self._deliver(now)
            if self.entry_mode and self._at("entry") and not self._at("amr") and self._deck() is not None:
                self._put(self._at("entry")[0], "amr")   # the oldest waiting part onto the deck
        elif self._exit_targets:
            self._clear_exit(now)
        more = (self.max_parts == 0 or len(self.parts) < self.max_parts) and not self.entry_mode
        if more and not self._at("source") and now - self._last_taken >= self.part_every_s - 1e-9:
            self._new_part()
        for sensor in self.sensor_targets:
            value = self._sensor(sensor)
            if self._sensed.get(sensor) is not value:
                self._sensed[sensor] = value
                self.sensors.write(sensor, value)
        self.wiring.step(now)
        self._judge_bodies()

    def _judge_bodies(self) -> None:
        """The proof, from the arms' whole bodies: both in the zone, or nearer each other than the
        clearance, is a violation (one per tick)."""
        bodies: list[tuple[str, list[Capsule]]] = []
        inside = 0
        for arm in self.arms_by_station.values():
            caps = arm.volumes(holding=bool(self._at(f"gripper:{arm.station}")))
            bodies.append((arm.station, caps))
            if self.geo.zone.intrudes(caps) is not None:
                arm.inside_ticks += 1
                inside += 1
        close = False
        for i, (name_a, caps_a) in enumerate(bodies):
            for name_b, caps_b in bodies[i + 1:]:
                d, ca, cb = min_distance(caps_a, caps_b)
                if d < self.min_clearance_mm and ca is not None and cb is not None:
                    self.min_clearance_mm = d
                    self.min_clearance_links = (f"{name_a}.{ca.name}", f"{name_b}.{cb.name}")
                close = close or d < self.clearance_mm
        if inside >= 2:
            self.both_inside_ticks += 1
        if close:
            self.too_close_ticks += 1
        if inside >= 2 or close:
            self.zone_violations += 1

    def _new_part(self) -> None:
        """The next part reaches the SCARA's source: a QC part (made with its defects) with a QC station."""
        if self.qc is not None:
            order = self.qc.next_order()
            body = self.qc.make_part(order)
            part = LinePart(body.id, "", self.geo.source, body, order)
        else:
            part = LinePart(f"P{len(self.parts) + 1:04d}", "", self.geo.source)
        self.parts.append(part)
        self._by_id[part.id] = part
        self._put(part, "source")

    def _deliver(self, now: float) -> None:
        amr = self.amr
        assert amr is not None
        if amr.moving or amr.tcp_pose().distance_to(self.geo.line_start) > self.geo.catch_mm:
            return
        if self.qc is not None:
            self.delivered.extend(self.qc.take_away(now))   # the line's places follow the QC cell's
            return
        for part in list(self._at("amr")):
            self._put(part, "delivered")
            self.delivered.append(part.id)

    def _clear_exit(self, now: float) -> None:
        """A part on the exit's table leaves the cell `clear_s` after it was put there (it was handed
        over to the next cell when it was put down): delivered, as far as this cell's world goes."""
        if not self._at("amr"):
            self._exit_since = None
            return
        if self._exit_since is None:
            self._exit_since = now
        if now - self._exit_since < self._exit_clear_s - 1e-9:
            return
        self._exit_since = None
        if self.qc is not None:
            self.delivered.extend(self.qc.take_away(now))   # the line's places follow the QC cell's
            return
        for part in list(self._at("amr")):
            self._put(part, "delivered")
            self.delivered.append(part.id)

    def finished(self) -> bool:
        """Every part of the run has come to an end: delivered to the start of the line, rejected into
        the QC station's bin, or lost."""
        if self.max_parts == 0 or len(self.parts) < self.max_parts:
            return False
        return sum(len(self._at(where)) for where in FINAL) == len(self.parts)

    def summary(self) -> dict[str, Any]:
        counts: dict[str, int] = {}
        for where, parts in self._places.items():
            if parts:
                counts[where.split(":")[0]] = counts.get(where.split(":")[0], 0) + len(parts)
        unique = set(self.delivered)
        out: dict[str, Any] = {
            "parts_in": len(self.parts), "parts_delivered": len(unique), "parts_lost": counts.get("dropped", 0),
            "parts_duplicated": len(self.delivered) - len(unique),
            "where": counts, "storage_peak": self.storage_peak, "zone_violations": self.zone_violations,
            # From the bodies (links, tools, parts): the smallest distance between the two arms over the run.
            "min_clearance_mm": (round(self.min_clearance_mm, 1) if self.min_clearance_mm != float("inf")
                                 else None),
            "min_clearance_links": list(self.min_clearance_links) if self.min_clearance_links else None,
            "zone_violation_kinds": {"both_inside": self.both_inside_ticks, "too_close": self.too_close_ticks},
            "zone_inside_ticks": {arm.station: arm.inside_ticks for arm in self.arms_by_station.values()},
            # The hand-offs: SCARA -> unloading section, UR5 -> AMR deck (of those, from the local storage).
            "handoffs": {"unloaded": self.arrivals.get("slot", 0), "to_amr": self.arrivals.get("amr", 0),
                         "to_amr_from_storage": self.arrivals.get("amr_from_storage", 0),
                         "delivered": len(self.delivered)}}
        if self.qc is not None:
            out["parts_rejected"] = counts.get("reject_bin", 0)
            out["truly_good"] = self.qc.summary()["truly_good"]
        return out

    # -- the QC station's records against the truth ---------------------------------------------------
    def score_records(self, records: Sequence[Any]) -> dict[str, Any]:
        """With a QC station: its part records graded by the QC cell (``lost``, ``disagreements``); the
        records of the other stations are left out. Nothing to grade without one."""
        if self.qc is None:
            return {}
        name = self.qc_station_name
        mine = [r for r in records if name is None or _record_station(r) in (None, name)]
        return self.qc.score_records(mine)

    def check(self) -> list[str]:
        """Why the bookkeeping is inconsistent (empty: every part is in one place, the QC cell's and the
        line's places agree)."""
        problems: list[str] = []
        seen = [p for parts in self._places.values() for p in parts]
        if len(seen) != len(self.parts) or len({id(p) for p in seen}) != len(seen):
            problems.append(f"{len(self.parts)} parts, {len(seen)} places taken")
        if self.qc is not None:
            problems.extend(self.qc.check())
            for part in self.parts:
                body = part.body
                others_gripper = part.where.startswith("gripper:") and part.where != f"gripper:{self.qc_station}"
                if body is None or part.where in ("source", "dropped") or others_gripper:
                    continue   # not (or no longer) in the QC cell
                expected = {"gripper": QC_GRIPPER, "slot": "feeder"}.get(part.where.split(":")[0], part.where)
                actual = "storage" if body.place.startswith(STORAGE_PREFIX) else body.place
                if actual != expected:
                    problems.append(f"part {part.id}: the line says {part.where}, the QC cell {body.place}")
        return problems


def _pose(p: Params, key: str) -> Pose:
    return Pose.from_seq(p.get_floats(key, length=3))


def _size(p: Params, key: str, default: list[float]) -> tuple[float, float]:
    w, h = p.get_floats(key, default, length=2)
    if w <= 0 or h <= 0:
        raise p.error(key, f"expected two positive sizes in mm, got [{w:g}, {h:g}]")
    return (w, h)


def _station_name(source: TomlSource) -> str:
    """A station's name as its file gives it ([station] name, else the file's name)."""
    table = source.data.get("station", {})
    name = table.get("name") if isinstance(table, dict) else None
    return name if isinstance(name, str) else Path(source.path).stem


def _record_station(record: Any) -> str | None:
    value = record.get("station") if isinstance(record, dict) else getattr(record, "station", None)
    return value if isinstance(value, str) else None


def _xyz(p: Params, key: str, default: list[float]) -> tuple[float, float, float]:
    x, y, z = p.get_floats(key, default, length=3)
    return (x, y, z)


def build(ctx: WorldContext) -> ZoneLineWorld:
    return ZoneLineWorld(ctx)


__all__ = ["RobotOnWires", "StationView", "ZoneLineWorld", "build"]


# Simulated only (no real adapter yet): a station names it and runs under --sim.
IO_MODULE_KIND = DeviceKind("io_module", simulated_as="simulate_io_module", provides=(DigitalIO,))
WIFI_IO_KIND = DeviceKind("wifi_io", simulated_as="simulate_wifi_io", provides=(DigitalIO,))
