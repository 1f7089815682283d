"""The simulated quality-control cell of seed 004 (sections 3-5): what ``cell run qc_station --sim`` runs.

One seeded model on the station clock, shared by every simulated device of the station:

- a feeder that makes parts from the station's catalog (`worlds.qc.parts`: good ones and each
  defect kind at configurable rates), lays each at a random pose in the picking zone and raises
  ``digital_in0`` while one waits (step 1 of the paper's cycle);
- the UR5 (`devices.ur.sim.SimUR5`) with its controller I/O;
- the piCOBOT vacuum cup on the tool I/O: the station's own ``io_vacuum`` adapter
  (`devices.gripper`) drives ``tool_out0``, and the world closes the vacuum switch on ``tool_in0``
  only when a part really seals the cup (`devices.vacuum.sim` physics, `catalog.grip` for the seal);
  a held part keeps its offset and turn relative to the tool until it is let go or drops;
- the flange webcam rendering the picking zone from the robot's current pose, and the Mako over the
  backlight rendering the held part (`worlds.qc.cameras`, the vision benchmark's physics);
- the storage pallet (slots on a grid, a full-pallet and an empty-pallet signal, an operator who
  swaps a full pallet after a while) and the reject bin.

`Places` knows where every part is at every moment; `check()` proves it and `audit(records)`
compares the station's part records with the truth (``cell run`` prints the disagreements).

The world reads the station file's ``[parts]`` (catalog, grip) and ``[storage]`` (where the pallet
and the bin are) so the cell is built where the station believes it is; its own ``[sim]`` table
holds the physics the station cannot know (see ``trees/qc_station.toml``).

Test hooks (``sim_*``): protective stop, drop the held part, no frame for N grabs, storage already
full, feeder stopped, the next part made to order.

**In a line** (seed 004, section 6; `worlds.line.world` builds it with a `LineSeam`) the same cell
physics runs the UR5 station between its neighbours: there is no feeder; the line makes each part
(`make_part`) at the SCARA's source and lays it in the picking zone when the SCARA lets it go over
its unloading section (`lay`); the UR5 is the line's (the line steps it, and its controller I/O is on
the line's wiring); accepted parts can also be put on the mobile robot's deck while it stands at the
dock (`LineSeam.deck`), and leave the cell when it drives off with them (`take_away`). The pallet's
full and empty sensors are then the line's to wire (`pallet_full`, `pallet_empty`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from algo.geometry import Pose
from catalog.grip import seal_clearance
from catalog.parts import Catalog
from devices.base import Device
from devices.factory import BuildContext, World, WorldContext
from devices.kinds import simulate
from devices.params import Params, TomlSource
from devices.ur.sim import UR5_HOME, SimUR5
from devices.vacuum.sim import SimVacuumGripper
from worlds.imaging.camera_model import IMAGE_MODELS, parts_image
from worlds.imaging.render import (
    FLANGE_FOCAL_PX,
    FLANGE_SIZE,
    MAKO_SIZE,
    CameraView,
    Lighting,
    Optics,
    PlacedPart,
    render,
)
from worlds.qc.cameras import CameraTiming, Scene, SimCamera
from worlds.qc.parts import DEFECTS, GripRule, MadePart, PartMaker
from worlds.qc.places import (
    AMR,
    DELIVERED,
    DROPPED,
    FEEDER,
    GRIPPER,
    REJECT_BIN,
    SHIPPED,
    STORAGE_PREFIX,
    Places,
    SimPart,
    count_places,
    storage_place,
)

# The cup seals when the tool is at most this far above the part's top face, and it may press the
# part down by this much (a bellows cup gives way); a pick outside that range finds nothing.
_SEAL_ABOVE_MM = 1.5
_SEAL_BELOW_MM = 4.0
_MAX_TILT_RAD = math.radians(5.0)
# A part let go this far (or less) above a surface lies where it was put; higher, it falls.
_PLACE_HEIGHT_MM = 10.0


@dataclass(frozen=True)
class NextPart:
    """A part made to order by `sim_next_part` (None: as the feeder would choose)."""

    name: str | None = None
    defect: str | None = None
    good: bool = False
    x_mm: float | None = None
    y_mm: float | None = None
    angle_deg: float | None = None


@dataclass(frozen=True)
class Pallet:
    origin: tuple[float, float]
    pitch: tuple[float, float]
    rows: int
    cols: int
    surface_z: float

    def centre(self, slot: int) -> tuple[float, float]:
        row, col = divmod(slot, self.cols)
        return (self.origin[0] + col * self.pitch[0], self.origin[1] + row * self.pitch[1])

    @property
    def slots(self) -> int:
        return self.rows * self.cols

    def nearest(self, x: float, y: float) -> tuple[int, float] | None:
        """The slot under (x, y) and the distance to its centre, or None off the pallet."""
        col = round((x - self.origin[0]) / self.pitch[0])
        row = round((y - self.origin[1]) / self.pitch[1])
        if not (0 <= row < self.rows and 0 <= col < self.cols):
            return None
        slot = row * self.cols + col
        cx, cy = self.centre(slot)
        return slot, math.hypot(x - cx, y - cy)


@dataclass(frozen=True)
class Deck:
    """A surface parts can be put on for a neighbour to take: its centre, top face and size (mm)."""

    x: float
    y: float
    top_z: float
    size: tuple[float, float]

    def under(self, x: float, y: float) -> bool:
        return abs(x - self.x) <= 0.5 * self.size[0] and abs(y - self.y) <= 0.5 * self.size[1]


@dataclass
class LineSeam:
    """What a line gives the QC cell it runs (see the module docstring): the station's own file (its
    [parts], [storage] and [poses]), the line's UR5, and where the mobile robot's deck is now, in the
    UR5's base frame (None while the AMR is away)."""

    station: TomlSource
    robot: SimUR5
    deck: Callable[[], Deck | None]


def tool_yaw(pose: Pose) -> float:
    """Direction of the tool's x axis in the base x-y plane (rad)."""
    r = pose.rotation_matrix()
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


def tool_tilt(pose: Pose) -> float:
    """Angle between the tool's z axis and straight down (rad)."""
    r = pose.rotation_matrix()
    return math.acos(max(-1.0, min(1.0, -float(r[2, 2]))))


def station_table(params: Params, name: str, source: TomlSource | None = None) -> Params:
    """A table of the station file (`source`, default the one the [sim] table came from; read-only, the
    station's skills own it)."""
    source = source or params.source
    if source is None:
        return Params({}, prefix=(name,))
    data = source.params().data.get(name, {})
    return Params(data if isinstance(data, dict) else {}, source=source, prefix=(name,))


class QCCellWorld(World):
    """The QC cell. Built by `build` from a station's ``[sim]`` table."""

    title = "the QC cell"

    def __init__(self, ctx: WorldContext, line: LineSeam | None = None) -> None:
        p = ctx.params
        self.line = line
        station_file = line.station if line is not None else None
        self.clock = ctx.clock
        self.seed = ctx.seed
        seeds = np.random.SeedSequence([ctx.seed, 4])  # 4: the QC world's stream, apart from other worlds
        self._rng_parts, self._rng_flange, self._rng_fixed = (np.random.default_rng(s) for s in seeds.spawn(3))
        self.target_parts = p.get_int("parts", 0, min=0)
        self.part_every_s = p.get_float("part_every_s", 2.0, min=0.0)
        self.defect_rate = p.get_float("defect_rate", 0.25, min=0.0, max=1.0)
        # Which image model the cameras render with: "own" (worlds/imaging/render.py) or "independent"
        # (worlds/imaging/camera_model), so a scenario can run on both (issue 19).
        self.image_model = p.get_str("image_model", "own", choices=IMAGE_MODELS)
        self.guard_mm = p.get_float("guard_mm", 0.2, min=0.0)
        self.start_joints = p.get_floats("start_joints", list(UR5_HOME), length=6)
        self.table_z = p.get_float("table_z", 0.0)
        self.thickness = p.get_float("part_thickness_mm", 3.0, positive=True)
        self.cup_diameter = p.get_float("cup_diameter_mm", 10.0, positive=True)

        parts_table = station_table(p, "parts", station_file)
        where = p if "catalog" in p else parts_table
        catalog_path = where.get_path("catalog", None, base=ctx.station_dir)
        if catalog_path is None:
            raise p.error(None, "no part catalog: set [parts] catalog (or [sim] catalog) to a catalog file")
        if not Path(catalog_path).is_file():
            raise where.error("catalog", f"cannot read the catalog {catalog_path}: no such file")
        self.catalog = Catalog.load(Path(catalog_path))
        grips = parts_table.table("grip_mm", {})
        points: dict[str, tuple[float, float]] = {}
        for name in list(grips.keys()):
            gx, gy = grips.get_floats(name, length=2)
            points[name] = (gx, gy)
        self.grip = GripRule(cup_diameter_mm=parts_table.get_float("cup_diameter_mm", self.cup_diameter, positive=True),
                             margin_mm=parts_table.get_float("grip_margin_mm", 1.5, min=0.0), points=points)
        self.maker = PartMaker(self.catalog, self.grip, guard_mm=self.guard_mm)

        self.defect_weights = self._weights(p.table("defects", {}), DEFECTS)
        self.mix = self._weights(p.table("mix", {}), tuple(self.catalog))
        zone = p.table("picking_zone", {})
        self.zone_center = tuple(zone.get_floats("center", [430.0, -330.0], length=2))
        self.zone_size = tuple(zone.get_floats("size", [50.0, 140.0], length=2, positive=True))
        zone.finish()

        storage = station_table(p, "storage", station_file)
        # The station places a part in slot 0 with the tool at `origin`: the part's top face is there.
        origin = _pose(storage, "origin", "400;150;3;3.14159;0;0")
        pitch = storage.get_floats("pitch", [95.0, 95.0], length=2)
        self.pallet = Pallet((origin.x, origin.y), (pitch[0], pitch[1]), storage.get_int("rows", 3, min=1),
                             storage.get_int("cols", 4, min=1), origin.z - self.thickness)
        self.full_signal: str | None = storage.get_str("full_signal", None)
        self.empty_signal: str | None = storage.get_str("empty_signal", None)
        bin_at = _pose(storage.table("reject_bin", {}), "pose", "650;-100;150;3.14159;0;0")
        sim_bin = p.table("reject_bin", {})
        self.bin_center = (bin_at.x, bin_at.y)
        self.bin_size = tuple(sim_bin.get_floats("size", [200.0, 200.0], length=2))
        sim_bin.finish()
        pallet = p.table("pallet", {})
        self.operator_swap_s = pallet.get_float("operator_swap_s", 0.0, min=0.0)
        pallet.finish()
        self.camera_tables = p.table("cameras", {})
        self._camera_params = {role: self.camera_tables.table(role) for role in list(self.camera_tables.keys())}
        p.finish()

        self.places = Places(self.pallet.slots)
        self.robot: SimUR5 | None = line.robot if line is not None else None
        self.gripper: Device | None = None
        self.cup: SimVacuumGripper | None = None
        self._vacuum_out = "tool_out0"
        self._vacuum_sensor = "tool_in0"
        self._active_high = True
        self.cameras: dict[str, SimCamera] = {}
        self._next_id = 0
        self._taken_at = ctx.clock.now() - self.part_every_s
        self._feeder_on = True
        self._orders: list[NextPart] = []
        self._full_since: float | None = None
        self.pallets_swapped = 0
        self._blocked = False            # sim_storage_full: the operator does not come
        self._now = ctx.clock.now()
        self._seen_version = -1
        self._full = False
        self._empty = True

    @staticmethod
    def _weights(table: Params, names: Sequence[str]) -> dict[str, float]:
        weights = {name: table.get_float(name, 1.0, min=0.0) for name in names}
        table.finish()
        if sum(weights.values()) <= 0:
            raise table.error(None, "every weight is 0: at least one must be positive")
        return weights

    # -- devices --------------------------------------------------------------------------------
    def device(self, ctx: BuildContext) -> Device:
        return simulate(self, ctx)

    # -- stand-ins (devices.kinds) --------------------------------------------------------------
    def simulate_ur5(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())   # host, timeouts: the real adapter's, not the simulator's
        if self.robot is None:
            self.robot = SimUR5(self.clock, name=ctx.role, home=self.start_joints)
        return self.robot

    def simulate_vacuum(self, ctx: BuildContext) -> Device:
        return self._build_gripper(ctx)

    def simulate_camera(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())
        return self._build_camera(ctx.role)

    def _build_gripper(self, ctx: BuildContext) -> Device:
        from devices.gripper import build

        # The station's own adapter on the simulated robot's tool I/O: the code that runs on the cell.
        gripper = build(ctx)
        self._vacuum_out, self._vacuum_sensor, self._active_high = gripper.output, gripper.sensor, gripper.active_high
        # On a line the UR5's I/O device is the line's (its controller I/O on the wiring, the tool I/O
        # its own): the cup rides on the UR5 inside it.
        robot = getattr(gripper.io, "robot", gripper.io)
        if not isinstance(robot, SimUR5) or (self.line is not None and robot is not self.line.robot):
            raise ValueError(f"the vacuum cup rides on the simulated UR5, not on {type(robot).__name__}")
        self.robot = robot
        self.cup = SimVacuumGripper(self.clock, robot.tcp_pose, pick=self._seal, release=self._release,
                                    name=f"{ctx.role} cup")
        self.gripper = gripper
        return gripper

    def _build_camera(self, role: str) -> SimCamera:
        if role in self.cameras:
            return self.cameras[role]
        if role not in self._camera_params:
            raise ValueError(f"camera '{role}' has no [sim.cameras.{role}] table (mount = \"flange\" or \"fixed\")")
        t = self._camera_params[role]
        mount = t.get_str("mount", choices=("flange", "fixed"))
        flange = mount == "flange"
        timing = CameraTiming(exposure_s=t.get_float("exposure_s", 0.033 if flange else 0.01, min=0.0),
                              transfer_s=t.get_float("transfer_s", 0.03, min=0.0),
                              timeout_s=t.get_float("timeout_s", 1.0, positive=True))
        blur = t.get_float("blur_px", 1.2 if flange else 0.9, min=0.0)
        w, h = t.get_floats("size", list(FLANGE_SIZE if flange else MAKO_SIZE), length=2)
        size = (int(w), int(h))
        scene: Scene
        if flange:
            offset = t.get_floats("offset_mm", [0.0, 70.0, -60.0], length=3)
            focal = t.get_float("focal_px", FLANGE_FOCAL_PX, positive=True)
            scene = lambda: self._flange_scene(offset, focal, size)  # noqa: E731
            lighting = Lighting.room()
            optics = Optics(blur_sigma_px=blur, read_noise_dn=2.0, shot_noise_gain=0.05)   # a webcam: noisier
        else:
            center = t.get_floats("center", [230.0, -470.0], length=2)
            yaw = math.radians(t.get_float("yaw_deg", 0.0))
            plane_z = t.get_float("plane_z", 60.0)
            mm_per_px = t.get_float("mm_per_px", 0.1, positive=True)
            lens = t.get_float("lens_height_mm", 427.0, positive=True)
            scene = lambda: self._fixed_scene(center, yaw, plane_z, mm_per_px, lens, size)  # noqa: E731
            lighting = Lighting.backlight()
            optics = Optics(blur_sigma_px=blur)
        t.finish()
        camera = SimCamera(role, self.clock, scene, lighting=lighting, optics=optics, size=size,
                           rng=self._rng_flange if flange else self._rng_fixed, timing=timing,
                           renderer=parts_image.render if self.image_model == "independent" else render)
        self.cameras[role] = camera
        return camera

    # -- what the cameras see -------------------------------------------------------------------
    def _flange_scene(self, offset: Sequence[float], focal: float, size: tuple[int, int]
                      ) -> tuple[CameraView, list[PlacedPart]]:
        assert self.robot is not None
        tool = self.robot.tcp_pose()
        r = tool.rotation_matrix()
        cam = tool.position() + r @ np.asarray(offset, dtype=float)
        height = float(cam[2]) - (self.table_z + self.thickness)
        view = CameraView.flange(float(cam[0]), float(cam[1]), tool_yaw(tool), max(height, 1.0), focal, size)
        # The table's parts (the feeder's, dropped ones): held parts are out of focus under the lens.
        lying = [p.lying for p in self.places.feeder + self.places.dropped if p.lying is not None]
        return view, lying

    def _fixed_scene(self, center: Sequence[float], yaw: float, plane_z: float, mm_per_px: float, lens: float,
                     size: tuple[int, int]) -> tuple[CameraView, list[PlacedPart]]:
        parts: list[PlacedPart] = []
        scale = mm_per_px
        for part in self.places.gripper:
            placed = self.held_placement(part)
            if placed is not None:
                parts.append(placed)
                # Pinhole: a part nearer the lens than the calibrated plane looks bigger.
                scale = mm_per_px * max(lens - (part.top_z - plane_z), 1.0) / lens
        return CameraView.fixed((float(center[0]), float(center[1])), scale, yaw, size), parts

    def held_placement(self, part: SimPart) -> PlacedPart | None:
        """Where a held part is now, from the tool pose and its grip."""
        if part.held is None or self.robot is None:
            return None
        tool = self.robot.tcp_pose()
        yaw = tool_yaw(tool)
        gx, gy, ga = part.held
        c, s = math.cos(yaw), math.sin(yaw)
        part.top_z = tool.z
        return PlacedPart(part.geometry, tool.x + c * gx - s * gy, tool.y + s * gx + c * gy, yaw + ga)

    # -- the vacuum cup's physics ----------------------------------------------------------------
    def _seal(self, tool: Pose) -> str | None:
        """The part the cup seals on at `tool`, now in the gripper; None when nothing seals."""
        if tool_tilt(tool) > _MAX_TILT_RAD:
            return None
        need = 0.5 * self.cup_diameter
        candidates = self.places.feeder + self.places.dropped + [p for slot in self.places.slots for p in slot]
        for part in candidates:
            placed = part.lying
            if placed is None or not (part.top_z - _SEAL_BELOW_MM <= tool.z <= part.top_z + _SEAL_ABOVE_MM):
                continue
            c, s = math.cos(placed.angle_rad), math.sin(placed.angle_rad)
            dx, dy = tool.x - placed.x_mm, tool.y - placed.y_mm
            local = (c * dx + s * dy, -s * dx + c * dy)      # the tool centre in the part's own frame
            if seal_clearance(placed.part, local) < need:
                continue
            yaw = tool_yaw(tool)
            cy, sy = math.cos(yaw), math.sin(yaw)
            ox, oy = placed.x_mm - tool.x, placed.y_mm - tool.y
            part.held = (cy * ox + sy * oy, -sy * ox + cy * oy, placed.angle_rad - yaw)
            part.lying = None
            part.top_z = tool.z
            was = part.place
            self.places.move(part, GRIPPER, self._now)
            if was == FEEDER:
                self._taken_at = self._now
            return part.id
        return None

    def _release(self, part_id: str, tool: Pose) -> None:
        """The cup let go of `part_id` with the tool at `tool`: the part lands where physics says."""
        part = next(p for p in self.places.gripper if p.id == part_id)
        placed = self.held_placement(part)
        assert placed is not None
        part.held = None
        cx, cy = placed.centroid_mm()
        bottom = tool.z - self.thickness
        place = DROPPED
        surface = self.table_z
        bx, by = self.bin_center
        deck = self.line.deck() if self.line is not None else None
        if abs(cx - bx) <= 0.5 * self.bin_size[0] and abs(cy - by) <= 0.5 * self.bin_size[1]:
            place, surface = REJECT_BIN, bottom
        elif deck is not None and deck.under(cx, cy):
            # The AMR's deck takes one part at a time, put down on it (a second one, or one let go
            # from higher up, falls off onto the floor).
            surface = deck.top_z
            if not self.places.amr and bottom - surface <= _PLACE_HEIGHT_MM:
                place = AMR
        else:
            slot = self.pallet.nearest(cx, cy)
            if slot is not None:
                surface = self.pallet.surface_z
                k, off = slot
                if off <= 0.25 * min(self.pallet.pitch) and bottom - surface <= _PLACE_HEIGHT_MM:
                    place = storage_place(k)
        part.lying = placed
        part.top_z = surface + self.thickness
        self.places.move(part, place, self._now)

    # -- the station clock ----------------------------------------------------------------------
    def step(self, now: float) -> None:
        self._now = now
        robot = self.robot
        if robot is not None:
            if self.line is None:
                robot.step(now)   # a line steps its arms itself
            cup = self.cup
            if cup is not None:
                on = robot.read(self._vacuum_out) == self._active_high
                if on != cup.vacuum_commanded():
                    cup.set_vacuum(on)
                cup.step(now)
                self._drive(self._vacuum_sensor, cup.held_part is not None)
        for camera in self.cameras.values():
            camera.step(now)
        self._storage(now)
        if self.line is None:
            self._feed(now)
            self._drive("digital_in0", bool(self.places.feeder))

    def _drive(self, signal: str, value: bool) -> None:
        """Hold a robot input at what the cell's wiring says (written only when it differs)."""
        robot = self.robot
        if robot is not None and robot.read(signal) is not value:
            robot.sim_set_input(signal, value)

    def _feed(self, now: float) -> None:
        if self.places.feeder or not self._feeder_on:
            return
        if self.target_parts and self.places.made_count >= self.target_parts:
            return
        if now - self._taken_at < self.part_every_s:
            return
        order = self.next_order()
        self.lay(self.make_part(order), now, order)

    def next_order(self) -> NextPart:
        """The next part's order (`sim_next_part`), or "as the feeder would choose"."""
        return self._orders.pop(0) if self._orders else NextPart()

    def make_part(self, order: NextPart | None = None) -> SimPart:
        """The next part, made as the feeder would (or to `order`), not yet anywhere in the cell."""
        order = order or NextPart()
        rng = self._rng_parts
        names = list(self.mix)
        weights = np.array([self.mix[n] for n in names])
        name = order.name or names[int(rng.choice(len(names), p=weights / weights.sum()))]
        if name not in self.catalog:
            raise ValueError(f"sim_next_part: no part '{name}' in the catalog ({', '.join(self.catalog)})")
        defect = order.defect
        if defect is None and not order.good and rng.random() < self.defect_rate:
            kinds = list(self.defect_weights)
            w = np.array([self.defect_weights[k] for k in kinds])
            defect = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
        made_part = self.maker.make(rng, name, defect)
        self._next_id += 1
        return SimPart(f"W{self._next_id:05d}", made_part.geometry, made_part, FEEDER, None,
                       self.table_z + self.thickness)

    def lay(self, part: SimPart, now: float, order: NextPart | None = None) -> None:
        """Put `part` down in the picking zone at a random place and turn (or where `order` says): the
        feeder's, or in a line the SCARA letting it go over its unloading section (a tray, not a
        fixture: the part lands anywhere in the zone, which is why the UR5 locates it)."""
        order = order or NextPart()
        rng = self._rng_parts
        x = order.x_mm if order.x_mm is not None else self.zone_center[0] + float(
            rng.uniform(-0.5, 0.5)) * self.zone_size[0]
        y = order.y_mm if order.y_mm is not None else self.zone_center[1] + float(
            rng.uniform(-0.5, 0.5)) * self.zone_size[1]
        angle = math.radians(order.angle_deg) if order.angle_deg is not None else float(rng.uniform(-math.pi, math.pi))
        part.place = FEEDER
        part.lying = PlacedPart.centred(part.geometry, x, y, angle)
        part.top_z = self.table_z + self.thickness
        self.places.add(part, now)

    def take_away(self, now: float) -> list[str]:
        """The mobile robot drove off with what lies on its deck (a line's hand-off): those parts have
        left the cell. Returns their ids."""
        gone = list(self.places.amr)
        for part in gone:
            part.lying = None
            self.places.move(part, DELIVERED, now)
        return [p.id for p in gone]

    @property
    def pallet_full(self) -> bool:
        """Every storage slot holds a part (the pallet's full sensor)."""
        return all(self.places.slots)

    @property
    def pallet_empty(self) -> bool:
        """No storage slot holds a part (the empty-pallet sensor)."""
        return not any(self.places.slots)

    def _storage(self, now: float) -> None:
        slots = self.places.slots
        if self.places.version != self._seen_version:
            self._seen_version = self.places.version
            self._full, self._empty = all(slots), not any(slots)
        full = self._full
        if full and self.operator_swap_s > 0 and not self._blocked:
            if self._full_since is None:
                self._full_since = now
            elif now - self._full_since >= self.operator_swap_s:
                # The operator takes the full pallet away and puts an empty one in.
                for slot in slots:
                    for part in list(slot):
                        part.lying = None
                        self.places.move(part, SHIPPED, now)
                self.pallets_swapped += 1
                self._full_since = None
                self._seen_version = self.places.version
                self._full, self._empty, full = False, True, False
        elif not full:
            self._full_since = None
        if self.line is not None:
            return   # a line wires the pallet's sensors itself (pallet_full, pallet_empty)
        if self.full_signal:
            self._drive(self.full_signal, full)
        if self.empty_signal:
            self._drive(self.empty_signal, self._empty)

    # -- run control and truth ------------------------------------------------------------------
    def finished(self) -> bool:
        """True when the requested parts were all made and each reached its fate (a slot or the bin)."""
        if not self.target_parts or self.places.made_count < self.target_parts:
            return False
        made = self.places.made()
        return len(made) >= self.target_parts and all(
            p.place == REJECT_BIN or p.place == SHIPPED or p.place.startswith(STORAGE_PREFIX) for p in made)

    def check(self) -> list[str]:
        """Why the world's bookkeeping is inconsistent (empty: every part is in exactly one place)."""
        return self.places.check(self.cup.held_part if self.cup is not None else None)

    def where(self) -> dict[str, str]:
        """Part id -> place, for every part in the cell."""
        return {p.id: p.place for p in self.places.parts}

    def audit(self, records: Sequence[Any]) -> dict[str, Any]:
        """The run's part records (`PartRecord`s or their JSON) against the truth: the lost parts and
        every disagreement, in words."""
        problems, lost = self.places.audit(records)
        return {"lost": lost, "disagreements": problems}

    def score_records(self, records: Sequence[Any]) -> dict[str, Any]:
        """For ``cell run``'s summary: lost parts, the number of disagreements and, when there are any,
        what they are."""
        found = self.audit(records)
        out: dict[str, Any] = {"lost": found["lost"], "disagreements": len(found["disagreements"])}
        if found["disagreements"]:
            out["disagreement_details"] = found["disagreements"]
        return out

    def summary(self) -> dict[str, Any]:
        made = self.places.made()
        counts = count_places(made)
        done = sum(counts.get(place, 0) for place in ("storage", REJECT_BIN, AMR, DELIVERED))
        return {"parts_in": len(made), "parts_done": done,
                "truly_good": sum(1 for p in made if p.made is not None and p.made.good),
                "where": counts, "pallets_swapped": self.pallets_swapped}

    # -- test hooks -----------------------------------------------------------------------------
    def sim_protective_stop(self, reason: str = "protective stop injected") -> None:
        assert self.robot is not None
        self.robot.sim_protective_stop(reason)

    def sim_drop(self) -> str | None:
        """The cup loses its part now; returns its id (None when nothing was held)."""
        return self.cup.sim_drop() if self.cup is not None else None

    def sim_no_frame(self, camera: str, grabs: int = 1) -> None:
        if camera not in self.cameras:
            raise KeyError(f"no simulated camera '{camera}' (cameras: {', '.join(self.cameras)})")
        self.cameras[camera].sim_no_frame(grabs)

    def sim_storage_full(self) -> None:
        """Fill every free slot with a foreign object (a pallet left full), and keep the operator away."""
        for k, slot in enumerate(self.places.slots):
            if not slot:
                self._next_id += 1
                x, y = self.pallet.centre(k)
                nominal = next(iter(self.catalog.values())).nominal
                block = SimPart(f"X{self._next_id:05d}", nominal, None, storage_place(k),
                                PlacedPart.centred(nominal, x, y, 0.0), self.pallet.surface_z + self.thickness)
                self.places.add(block, self._now)
        self._blocked = True

    def sim_operator_back(self) -> None:
        """Undo `sim_storage_full`'s hold on the operator (a full pallet is swapped again)."""
        self._blocked = False

    def sim_feeder_stop(self) -> None:
        self._feeder_on = False

    def sim_feeder_start(self) -> None:
        self._feeder_on = True

    def sim_next_part(self, name: str | None = None, defect: str | None = None, *, good: bool = False,
                      x_mm: float | None = None, y_mm: float | None = None, angle_deg: float | None = None) -> None:
        """Queue the next part the feeder makes: which part, which defect (or `good`), where."""
        if defect is not None and defect not in DEFECTS:
            raise ValueError(f"unknown defect {defect!r} (defects: {', '.join(DEFECTS)})")
        self._orders.append(NextPart(name, defect, good, x_mm, y_mm, angle_deg))

    def sim_part(self, part_id: str) -> SimPart:
        return next(p for p in self.places.parts if p.id == part_id)

    def sim_made(self, part_id: str) -> MadePart | None:
        return self.sim_part(part_id).made


def _pose(table: Params, key: str, default: str) -> Pose:
    """A pose from a station table: text x;y;z;rx;ry;rz, a list, or a name in the station's [poses]."""
    raw = table.raw(key, default)
    try:
        if isinstance(raw, str) and ";" not in raw:
            poses = station_table(table, "poses")
            named = poses.raw(raw, None)
            if named is None:
                raise ValueError(f"no pose '{raw}' in [poses]")
            raw = named
        return Pose.parse(raw) if isinstance(raw, str) else Pose.from_seq([float(v) for v in raw])
    except (ValueError, TypeError) as exc:
        raise table.error(key, str(exc)) from None


def build(ctx: WorldContext) -> QCCellWorld:
    return QCCellWorld(ctx)
