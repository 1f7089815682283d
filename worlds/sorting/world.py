"""The simulated sorting line (paper 002): master arm, stereo cameras, three conveyors, three slave arms.

Objects from the catalog arrive one after another on the master's table, each at a free spot with a
random turn and jitter (`worlds.sorting.objects`); two simulated cameras render the table
(`worlds.imaging.stereo`, the paper's 640 x 480 pair 60 mm apart); the master arm
(`SimParallelArm`) and its vacuum cup pick them; a conveyor carries what is put on it to its
proximity sensor (`worlds.sorting.belts`); the slave arm at its end is a simulated Arduino
controller behind the real Modbus RTU line (`worlds.sorting.bus`: pymodbus servers on a pty
null modem, the real master adapter on the other end); it moves to the joint angles it is sent and
drops what it carries into the bin under its cup.

The slaves' register map (paper 002 section V: angles, type) has no vacuum point: the paper's
Arduino drives its valve itself. The simulated controller does what such a sketch does: when a move
ends with the cup on an object, the cup seals; when a move ends while it holds one, it lets go.

The world knows where every object is at every moment (``table``, ``master_cup``, ``conveyor_K`` at
``s_mm``, ``slave_K``, ``bin_K_CODE``, ``lost``) and reports it in `summary()`: the truth per shape
and size, what was sorted where, ``lost`` and ``misplaced``. `finished()` is true when every object
of the run has reached a bin (or is lost), or when nothing has changed place for ``stall_s`` (a held
line). Time comes only from `step(now)`; randomness only from generators seeded by the world's seed.

Fault hooks, for tests and for ``[sim] faults``: `sim_silence_unit` (a slave controller stops
answering), `sim_corrupt_frames` (the next responses of a unit and function fail their CRC),
`sim_stick_conveyor` (a belt's motor jams).

Station TOML ``[sim]`` (every key optional except ``world``)::

    world = "sorting_line"
    parts = 0                      # objects in the run (cell run --parts N); 0: no end
    arrival_s = [2.0, 5.0]         # gap between arrivals (uniform), once a spot on the table is free
    slots_mm = [[215, -45], [295, -45], [215, 45], [295, 45]]   # where objects land on the table
    slot_jitter_mm = 6.0
    thickness_mm = [5.0, 15.0]
    catch_xy_mm = 8.0              # a cup seals on an object top this close to its centroid ...
    catch_z_mm = 4.0               # ... and this close in height
    max_drop_mm = 25.0             # an object let go higher than this above a belt or the table is lost
    stall_s = 30.0
    line_baud = 0                  # 0: the ptys at full speed; else throttled to this UART line time
    poll_interval_s = 0.01         # the master's status/proximity poll period in --sim (wall time)
    bus_timeout_s = 0.5            # the master's response timeout in --sim (wall time; the station's is for RS485)
    bus_fault_poll_s = 5.0         # how often the master polls a unit in fault, in --sim (wall time)
    settle_limit_s = 2.0           # bound of each lockstep wait (wall time)
    slave_joint_speed_deg_s = 90.0
    faults = [{ at_s = 30.0, silent_unit = 2, for_s = 20.0 },   # unit 2 silent from 30 s to 50 s
              { at_s = 0.0, corrupt = [3, 16, 3] },              # unit 3's next 3 FC16 responses
              { at_s = 5.0, stuck_conveyor = 1 }]
    [sim.cameras]                  # the true rig (the station's [vision.stereo] is its calibration)
    centre_mm = [225.0, 0.0]       # the left camera, above the table
    height_mm = 250.0
    focal_px = 600.0
    baseline_mm = 60.0
    noise_sd = 2.0
    left = "left_camera"           # the station roles of the two cameras
    right = "right_camera"

Device kinds it simulates under ``--sim`` (its stand-ins, `devices.kinds`): ``parallel_arm`` (the
master), ``vacuum_cup`` or ``io_vacuum`` (on the master; ``robot = "master"``), ``table_sensor`` (``object_present``
while an object is on the table), ``opencv`` / ``stereo_camera`` (the roles named in
``[sim.cameras]``), ``modbus_slave_arms`` (the real master on the simulated line; the table's
``port`` is replaced by the null modem's).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from algo.geometry import Pose
from devices.base import Clock, Device, DeviceFault, OpStatus
from devices.factory import BuildContext, World, WorldContext
from devices.interfaces import DigitalIO, Direction
from devices.kinds import DeviceKind, simulate
from devices.modbus.master import settings_from_params, units_from_params
from devices.modbus.sim_slaves import SimSlaveLine
from devices.params import ConfigError
from devices.sorting.arm_sim import SimParallelArm
from devices.sorting.kinematics import ParallelArmKinematics
from devices.sorting.layout import LineLayout
from devices.vacuum.sim import SimVacuumGripper
from worlds.imaging.stereo import Optics, Scene, SimStereoCamera, paper_rig
from worlds.sorting.belts import Belt
from worlds.sorting.bus import FrameFaults, LockstepSlaveBus, WorldTime
from worlds.sorting.config import SortingSimConfig
from worlds.sorting.objects import LineObject, ObjectSource, load_kinds

OBJECT_PRESENT = "object_present"


class SimTableSensor:
    """A presence sensor over the master's table (`DigitalIO` with one input, ``object_present``)."""

    def __init__(self, name: str, present: Any) -> None:
        self.name = name
        self._present = present

    def connect(self, timeout_s: float) -> None:
        pass

    def close(self) -> None:
        pass

    def fault(self) -> DeviceFault | None:
        return None

    def signals(self) -> Mapping[str, Direction]:
        return {OBJECT_PRESENT: "in"}

    def read(self, signal: str) -> bool:
        if signal != OBJECT_PRESENT:
            raise KeyError(f"{self.name}: unknown signal {signal!r} (known: {OBJECT_PRESENT})")
        return bool(self._present())

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        return OpStatus.failed(DeviceFault(self.name, f"{signal!r}: the table sensor has no outputs",
                                           code="not_an_output"), f"write {signal}")


@dataclass
class _SlaveCup:
    """A slave controller's cup, driven by its own sketch (module docstring)."""

    conveyor: int
    unit: int
    held: LineObject | None = None
    settled_commands: int = 0


class SortingLineWorld(World):
    """See the module docstring."""

    title = "the simulated sorting line"

    def __init__(self, config: SortingSimConfig, layout: LineLayout, clock: Clock, seed: int) -> None:
        self.config = config
        self.layout = layout
        self.clock = clock
        self.seed = seed
        self.time = WorldTime(clock.now())
        self.kinds = load_kinds(layout.catalog_path)
        self.source = ObjectSource(self.kinds, seed, gap_s=config.arrival_s, thickness_mm=config.thickness_mm,
                                   jitter_mm=config.slot_jitter_mm)
        self.kinematics = ParallelArmKinematics(layout.arm)
        self.objects: list[LineObject] = []
        self.belts = {k: Belt(c) for k, c in layout.conveyors.items()}
        self.shape_of_conveyor = {kind.conveyor: kind.shape for kind in self.kinds}
        self.master: SimParallelArm | None = None
        self.cup: SimVacuumGripper | None = None
        self.cameras: dict[str, SimStereoCamera] = {}
        self.bus: LockstepSlaveBus | None = None
        self.line: SimSlaveLine | None = None
        self.frame_faults: FrameFaults | None = None
        self.slave_cups: dict[int, _SlaveCup] = {}
        self.type_mismatches = 0
        self._pending_faults = list(config.faults)
        self._next_index = 0
        self._next_at = clock.now() + self.source.arrival(0).gap_s
        self._last_change = clock.now()
        self._stalled = False

    # -- devices ----------------------------------------------------------------------------------
    def device(self, ctx: BuildContext) -> Device:
        return simulate(self, ctx)

    # -- stand-ins (devices.kinds) ----------------------------------------------------------------
    def simulate_slave_arms(self, ctx: BuildContext) -> Device:
        return self._build_bus(ctx)

    def simulate_parallel_arm(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())   # the real device's parameters (index, host, ...) do not apply here
        if self.master is None:
            self.master = SimParallelArm(self.clock, self.kinematics, name=ctx.role)
        return self.master

    def simulate_vacuum(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())
        robot = ctx.params.data.get("robot", "master")
        if self.master is None:
            ctx.device(robot)
        assert self.master is not None
        self.cup = SimVacuumGripper(self.clock, self.master.tcp_pose, pick=self._master_pick,
                                    release=self._master_release, name=ctx.role)
        return self.cup

    def simulate_table_sensor(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())
        return SimTableSensor(ctx.role, lambda: any(o.place == "table" for o in self.objects))

    def simulate_camera(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())
        return self._build_camera(ctx.role)

    def _build_camera(self, role: str) -> SimStereoCamera:
        rig = self.config.cameras
        if role not in (rig.left, rig.right):
            raise ValueError(f"camera '{role}' is neither [sim.cameras] left ('{rig.left}') nor right "
                             f"('{rig.right}')")
        if role not in self.cameras:
            left, right = paper_rig(rig.height_mm, rig.focal_px, rig.baseline_mm, rig.centre_mm,
                                    self.layout.table_z_mm)
            camera = left if role == rig.left else right
            rng = np.random.default_rng([self.seed, 2 if role == rig.left else 3])
            self.cameras[role] = SimStereoCamera(role, camera, self.scene, self.clock, rng,
                                                 Optics(blur_sigma_px=rig.blur_sigma_px, noise_sd=rig.noise_sd))
        return self.cameras[role]

    def _build_bus(self, ctx: BuildContext) -> LockstepSlaveBus:
        if self.bus is not None:
            raise ValueError("the simulated sorting line has one slave bus")
        settings = settings_from_params(ctx.params)
        units = units_from_params(ctx.params)
        ctx.params.finish()
        for conveyor in self.layout.conveyors.values():
            if conveyor.slave not in units:
                raise ValueError(f"conveyor {conveyor.number}'s slave '{conveyor.slave}' is not a unit of "
                                 f"'{ctx.role}' (units: {', '.join(units)})")
        # pymodbus logs every failed transaction at error level, which Python prints when nothing else
        # handles it; the bus's faults (alarms naming the unit and function) say it once (as cmd_modbus does).
        library_log = logging.getLogger("pymodbus")
        if not any(isinstance(h, logging.NullHandler) for h in library_log.handlers):
            library_log.addHandler(logging.NullHandler())
        limits = self.layout.arm.limits_deg
        line = SimSlaveLine(self.time, units=sorted(units.values()), registers=settings.registers,
                            baud=self.config.line_baud or None, joint_speed_deg_s=self.config.slave_joint_speed_deg_s,
                            joint_limits_deg=limits)
        self.frame_faults = FrameFaults(line.faults)
        line.nullmodem.manipulator = self.frame_faults
        # The wire runs in wall time: on a loaded machine the ptys and pymodbus' threads need slack that a
        # real RS485 line does not, and a silent unit must not block the bus for long (module docstring).
        settings = dataclasses.replace(settings, port=line.master_port, poll_interval_s=self.config.poll_interval_s,
                                       timeout_s=self.config.bus_timeout_s, fault_poll_s=self.config.bus_fault_poll_s)
        self.line = line
        self.bus = LockstepSlaveBus(ctx.role, settings, units, ctx.clock, line,
                                    settle_limit_s=self.config.settle_limit_s)
        self.slave_cups = {c.number: _SlaveCup(c.number, units[c.slave]) for c in self.layout.conveyors.values()}
        return self.bus

    # -- the world's time -------------------------------------------------------------------------
    def step(self, now: float) -> None:
        if self.bus is not None:
            self.bus.settle_writes()
        dt = now - self.time.t
        self.time.t = now
        self._apply_faults(now)
        if self.master is not None:
            self.master.step(now)
        if self.cup is not None:
            self.cup.step(now)
        for belt in self.belts.values():
            belt.step(dt)
        self._step_slaves(now)
        self._arrivals(now)
        if self.bus is not None:
            self.bus.settle_reads()

    def _apply_faults(self, now: float) -> None:
        while self._pending_faults and self._pending_faults[0].at_s <= now:
            fault = self._pending_faults.pop(0)
            if fault.kind == "silent_unit":
                self.sim_silence_unit(fault.args[0], fault.for_s)
            elif fault.kind == "corrupt":
                self.sim_corrupt_frames(*fault.args)
            else:
                self.sim_stick_conveyor(fault.args[0])

    def _arrivals(self, now: float) -> None:
        more = self.config.parts == 0 or self._next_index < self.config.parts
        if not more or now < self._next_at:
            return
        arrival = self.source.arrival(self._next_index)
        radius = arrival.kind.radius_mm
        for sx, sy in self.config.slots_mm:
            x, y = sx + arrival.jitter_mm[0], sy + arrival.jitter_mm[1]
            if all(math.hypot(o.x - x, o.y - y) > radius + o.kind.radius_mm + 2.0
                   for o in self.objects if o.place == "table"):
                break
        else:
            return                              # the table is full: the infeed waits
        self._next_index += 1
        obj = LineObject(f"O{self._next_index:04d}", arrival.kind, arrival.thickness_mm, arrival.yaw_rad,
                         x=x, y=y, z=self.layout.table_z_mm, arrived_at=now)
        self.objects.append(obj)
        self._move(obj, "table", now)
        self._next_at = now + self.source.arrival(self._next_index).gap_s

    def _step_slaves(self, now: float) -> None:
        line = self.line
        if line is None:
            return
        for number, cup in self.slave_cups.items():
            belt = self.belts[number]
            arm = line.arms[cup.unit]
            commands = sum(1 for c in arm.commands() if c.kind == "angles")
            if commands > cup.settled_commands and not arm.busy():
                cup.settled_commands = commands
                self._slave_settled(cup, belt, arm, now)
            arm.sim_set_proximity(belt.sensor())

    def _slave_tool(self, number: int, angles_deg: tuple[float, ...]) -> Pose:
        tool = self.kinematics.forward([math.radians(a) for a in angles_deg])
        x, y, z = self.layout.conveyors[number].from_slave((tool.x, tool.y, tool.z))
        return Pose(x, y, z)

    def _slave_settled(self, cup: _SlaveCup, belt: Belt, arm: Any, now: float) -> None:
        """A slave's move ended: its sketch seals the cup on an object under it, or lets go of one."""
        tool = self._slave_tool(cup.conveyor, arm.angles())
        held, cup.held = cup.held, None
        if held is not None:
            if arm.type_code() != held.kind.code:
                self.type_mismatches += 1
            self._let_go(held, tool, now)
            return
        under = self._object_under(tool)
        if under is not None:
            self._grip(under, tool, f"slave_{cup.conveyor}", now)
            cup.held = under

    # -- objects ----------------------------------------------------------------------------------
    def _move(self, obj: LineObject, place: str, now: float) -> None:
        obj.move_to(place, now)
        self._last_change = now

    def _object_under(self, tool: Pose) -> LineObject | None:
        best: LineObject | None = None
        best_d = self.config.catch_xy_mm
        for obj in self.objects:
            if obj.place != "table" and not obj.place.startswith("conveyor_"):
                continue
            d = math.hypot(obj.x - tool.x, obj.y - tool.y)
            if d <= best_d and abs(obj.top_z - tool.z) <= self.config.catch_z_mm:
                best, best_d = obj, d
        return best

    def _grip(self, obj: LineObject, tool: Pose, place: str, now: float) -> None:
        if obj.place.startswith("conveyor_"):
            self.belts[int(obj.place.split("_")[1])].take(obj)
        obj.grip_offset = (obj.x - tool.x, obj.y - tool.y)
        self._move(obj, place, now)

    def _let_go(self, obj: LineObject, tool: Pose, now: float) -> None:
        """The cup lets go: the object falls onto what is under it (the object's bottom is the cup
        height minus its thickness)."""
        x, y = tool.x + obj.grip_offset[0], tool.y + obj.grip_offset[1]
        bottom = tool.z - obj.thickness_mm
        obj.x, obj.y = x, y
        for number, belt in self.belts.items():
            s, lateral = belt.layout.along(x, y)
            # The belt runs round its end roller: a little before its start is still belt.
            half = belt.layout.width_mm / 2.0
            if -half <= s <= belt.layout.length_mm and abs(lateral) <= half:
                if bottom - belt.layout.belt_z_mm > self.config.max_drop_mm:
                    return self._lose(obj, f"let go {bottom - belt.layout.belt_z_mm:.0f} mm above conveyor {number}",
                                      now)
                belt.put(obj, s, now)
                self._last_change = now
                return
            for code, pose in self.layout.bins().items():
                bx, by, _ = belt.layout.from_slave((pose.x, pose.y, pose.z))
                if math.hypot(x - bx, y - by) <= self.layout.bin_radius_mm:
                    obj.z = 0.0
                    return self._move(obj, f"bin_{number}_{code}", now)
        if self.layout.on_table(x, y):
            if bottom - self.layout.table_z_mm > self.config.max_drop_mm:
                return self._lose(obj, f"let go {bottom - self.layout.table_z_mm:.0f} mm above the table", now)
            obj.z = self.layout.table_z_mm
            return self._move(obj, "table", now)
        return self._lose(obj, f"let go at {x:.0f};{y:.0f} mm, over nothing", now)

    def _lose(self, obj: LineObject, reason: str, now: float) -> None:
        obj.reason = reason
        self._move(obj, "lost", now)

    def _master_pick(self, tool: Pose) -> str | None:
        obj = self._object_under(tool)
        if obj is None:
            return None
        self._grip(obj, tool, "master_cup", self.clock.now())
        return obj.id

    def _master_release(self, part_id: str, tool: Pose) -> None:
        obj = next(o for o in self.objects if o.id == part_id)
        self._let_go(obj, tool, self.clock.now())

    def scene(self) -> Scene:
        """What the cameras see: the objects on the table."""
        return Scene(objects=[o.scene_object() for o in self.objects if o.place == "table"],
                     table_z_mm=self.layout.table_z_mm)

    # -- fault hooks ------------------------------------------------------------------------------
    def sim_silence_unit(self, unit: int, duration_s: float = math.inf) -> None:
        """Slave controller `unit` stops answering for `duration_s` of station time (inf: until restored)."""
        self._need_line().sim_silence(unit, duration_s)

    def sim_restore_unit(self, unit: int | None = None) -> None:
        self._need_line().sim_restore(unit)

    def sim_corrupt_frames(self, unit: int, function: int, count: int = 1) -> None:
        """Corrupt the next `count` responses of `unit` to function code `function` (a CRC error)."""
        self._need_line()
        assert self.frame_faults is not None
        self.frame_faults.corrupt_next(unit, function, count)

    def sim_refuse_writes(self, unit: int, count: int = 1, code: int = 4) -> None:
        """Slave `unit` answers its next `count` writes with Modbus exception `code` (4: device failure)."""
        line = self._need_line()
        if unit not in line.arms:
            raise KeyError(f"no slave unit {unit} (units: {', '.join(map(str, line.arms))})")
        line.arms[unit].sim_refuse_commands(count, code)

    def sim_stick_conveyor(self, number: int, stuck: bool = True) -> None:
        """Conveyor `number`'s motor jams (or runs again)."""
        if number not in self.belts:
            raise KeyError(f"no conveyor {number} (conveyors: {', '.join(map(str, self.belts))})")
        self.belts[number].stuck = stuck

    def _need_line(self) -> SimSlaveLine:
        if self.line is None:
            raise RuntimeError("the slave bus has not been built (no modbus_slave_arms device in this station)")
        return self.line

    # -- end of run -------------------------------------------------------------------------------
    def finished(self) -> bool:
        now = self.clock.now()
        parts = self.config.parts
        if parts and self._next_index >= parts and all(o.in_bin() or o.place == "lost" for o in self.objects):
            return True
        if now - self._last_change >= self.config.stall_s:
            self._stalled = True
            return True
        return False

    def summary(self) -> dict[str, Any]:
        truth_shapes: dict[str, int] = {}
        truth_sizes: dict[str, int] = {}
        shapes: dict[str, int] = {}
        sizes: dict[str, int] = {}
        bins: dict[str, int] = {}
        where: dict[str, int] = {}
        code_to_size = {k.code: k.size for k in self.kinds}
        misplaced = 0
        held: list[str] = []
        for obj in self.objects:
            kind = obj.kind
            truth_shapes[kind.shape] = truth_shapes.get(kind.shape, 0) + 1
            truth_sizes[kind.size] = truth_sizes.get(kind.size, 0) + 1
            place = obj.place.split("_")[0] if obj.place.startswith("bin_") else obj.place
            where[place] = where.get(place, 0) + 1
            found = obj.in_bin()
            if found is None:
                if obj.place != "lost":
                    held.append(f"{obj.id}:{obj.place}")
                continue
            conveyor, code = found
            shape = self.shape_of_conveyor.get(conveyor, f"conveyor_{conveyor}")
            size = code_to_size.get(code, code)
            shapes[shape] = shapes.get(shape, 0) + 1
            sizes[size] = sizes.get(size, 0) + 1
            key = f"conveyor_{conveyor}/{size}"
            bins[key] = bins.get(key, 0) + 1
            if conveyor != kind.conveyor or code != kind.code:
                misplaced += 1
        out: dict[str, Any] = {
            "parts_in": len(self.objects),
            "parts_sorted": sum(1 for o in self.objects if o.in_bin() is not None),
            "shapes": dict(sorted(shapes.items())),
            "sizes": dict(sorted(sizes.items())),
            "truth": {"shapes": dict(sorted(truth_shapes.items())), "sizes": dict(sorted(truth_sizes.items()))},
            "bins": dict(sorted(bins.items())),
            "where": dict(sorted(where.items())),
            "lost": sum(1 for o in self.objects if o.place == "lost"),
            "misplaced": misplaced,
            "type_mismatches": self.type_mismatches,
            "not_sorted": held,
            "stalled": self._stalled,
        }
        lost = [f"{o.id}: {o.reason}" for o in self.objects if o.place == "lost"]
        if lost:
            out["lost_parts"] = lost
        if self.bus is not None:
            out["bus"] = {"settle_timeouts": self.bus.settle_timeouts,
                          "corrupted_frames": self.frame_faults.corrupted if self.frame_faults else 0}
        return out


def build(ctx: WorldContext) -> SortingLineWorld:
    """World factory for ``[sim] world = "sorting_line"`` (entry point group ``cell.worlds``).

    The layout (belts, slave bases, bins, the arms' design, the catalog) is the station's ``[job]``
    table, the same one the skills read; ``[sim]`` holds only what is simulated.
    """
    params = ctx.params
    if params.source is None:
        raise ConfigError("sim: the sorting line world reads the station's [job] table and needs the station file")
    layout = LineLayout.from_station_file(params.source.params(), ctx.station_dir)
    return SortingLineWorld(SortingSimConfig.from_params(params), layout, ctx.clock, ctx.seed)


# Simulated only (no real adapter yet): a station names it and runs under --sim.
TABLE_SENSOR_KIND = DeviceKind("table_sensor", simulated_as="simulate_table_sensor", provides=(DigitalIO,))
