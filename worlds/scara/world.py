"""The simulated cell of the vision-guided SCARA pick and place (seed 001, sections IV-V.B).

A SCARA, a vacuum cup on its tool, and one fixed camera over the work table (`worlds.scara.camera`):

- region A holds cylinders standing at random positions (``cylinder.count`` of them; the operator
  brings a new batch once the last one is gone and the arm has left the region);
- region B holds a plate with one round hole (and, as in the paper's detection test, Fig. 5, a
  square hole that is not a target) at a random position and turn. After each placement the
  operator takes the plate away and puts down the next one as soon as the arm has left region B:
  the paper's k-th experiment with the k-th hole position (section V.B).

The world knows where every cylinder is. A cylinder keeps the offset between its centre and the cup
it had when the vacuum sealed, so where it lands is where the cup let go plus that offset; it
drops into the hole when its centre is within the clearance ``(hole - cylinder) / 2`` of the hole's
centre, else it sits on the rim. The positioning error of placement k is the landed centre minus
the true hole centre, per axis: the paper's ``e(k) = |P_a(k) - P_d(k)|`` (eq. 2) measured where the
part really went, so it holds the detection, the calibration, the robot and the pick offset.

Robot, by ``link``: ``"stepped"`` (default) is `SimulatedScara` on the station clock (deterministic;
``repeatability_mm`` adds the arm's seeded scatter); ``"serial"`` is the real ClearCore adapter
(`devices.scara.adapter`, pyserial) over a pty null modem to the simulated ClearCore
(`devices.scara.sim_controller`), which moves in real time: the world then holds the station clock
to the wall clock so timeouts keep their meaning.

Device kinds it builds with ``--sim``: ``clearcore``/``clearcore_sim``/``scara_sim`` -> the robot;
``io_vacuum``/``vacuum`` -> `SimVacuumGripper` on the robot's tool; ``opencv``/``image_folder``/
``camera`` -> `SimFixedCamera`. Test hooks: `sim_remove_hole`, `sim_empty_region_a`,
`sim_set_plate`, and the devices' own ``sim_*``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import serial

from algo.geometry import Pose
from catalog.parts import HoleSpec, PartGeometry
from devices.base import Clock, Device, DeviceFault, OpStatus
from devices.factory import BuildContext, World, WorldContext
from devices.interfaces import Frame
from devices.kinds import simulate
from devices.nullmodem import NullModem
from devices.params import Params
from devices.scara.adapter import ClearCoreScara, read_link_settings
from devices.scara.sim_controller import CONTROLLER_TO_HOST, LineFaults, SimulatedClearCore
from devices.scara.sim_robot import SimulatedScara
from devices.vacuum.sim import SimVacuumGripper
from worlds.imaging.camera_model import IMAGE_MODELS, table_scene
from worlds.imaging.render import Lighting, PlacedPart
from worlds.scara.camera import CHAMELEON3_SIZE, FixedCamera, FixedCameraModel, Flat, disc

# The paper's result over its 50 placements (seed 001, abstract and section V.B): mean |e| in x and y.
PAPER_MEAN_ERROR_MM = (0.314, 0.155)
# A machine-vision lens of the Chameleon3's class (the calibration benchmark's standard lens).
DEFAULT_LENS = (-0.12, 0.08, 0.0006, -0.0009, 0.0)
_HOLE_MARGIN_MM = 4.0        # material left between a hole and the plate's edge (or the other hole's half)


@dataclass(frozen=True)
class Box:
    """An axis-aligned area of the table, robot frame, mm."""

    x: tuple[float, float]
    y: tuple[float, float]

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (self.x[0] - margin <= x <= self.x[1] + margin) and (self.y[0] - margin <= y <= self.y[1] + margin)

    def corners(self) -> np.ndarray:
        return np.array([[self.x[0], self.y[0]], [self.x[1], self.y[0]], [self.x[1], self.y[1]],
                         [self.x[0], self.y[1]]])


@dataclass(frozen=True)
class CellLayout:
    """Where things are on the table (robot base frame, mm). The table top is at ``table_z_mm``."""

    region_a: Box = Box((175.0, 285.0), (-85.0, 85.0))
    region_b: Box = Box((310.0, 425.0), (-80.0, 80.0))
    table_z_mm: float = 0.0
    cylinder_diameter_mm: float = 20.0
    cylinder_height_mm: float = 30.0
    cylinders_per_batch: int = 4
    plate_size_mm: tuple[float, float] = (80.0, 50.0)
    plate_thickness_mm: float = 8.0
    hole_diameter_mm: float = 22.0
    square_hole_mm: float = 12.0           # 0: no square hole on the plate
    plate_turn_deg: float = 15.0           # the plate lies turned by up to this much either way
    cup_diameter_mm: float = 10.0
    cup_compliance_mm: float = 2.0         # the bellows cup seals this far above or below the top face

    @property
    def plate_top_z(self) -> float:
        return self.table_z_mm + self.plate_thickness_mm

    @property
    def cylinder_top_z(self) -> float:
        return self.table_z_mm + self.cylinder_height_mm

    @property
    def clearance_mm(self) -> float:
        """How far off the hole's centre a cylinder may be and still drop in."""
        return 0.5 * (self.hole_diameter_mm - self.cylinder_diameter_mm)


@dataclass
class SimCylinder:
    id: str
    x: float
    y: float
    where: str                        # "region_a", "gripper", "in_hole", "on_rim", "dropped"
    offset: tuple[float, float] = (0.0, 0.0)   # its centre minus the cup's, while held


@dataclass
class SimPlate:
    """A plate in region B: its centre, turn, and holes (robot frame, on its top face)."""

    x: float
    y: float
    angle_rad: float
    hole: tuple[float, float] | None          # the round hole's centre (None: a plate without one)
    square: tuple[float, float] | None        # the square hole's centre in the plate frame
    hole_local: tuple[float, float] | None = None
    filled_by: str | None = None

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        dx, dy = x - self.x, y - self.y
        return (c * dx + s * dy, -s * dx + c * dy)


@dataclass
class Placement:
    """One placement: where the hole truly was and where the cylinder landed."""

    k: int
    cylinder: str
    hole: tuple[float, float] | None
    landed: tuple[float, float]
    result: str                       # "in_hole", "on_rim", "dropped"

    @property
    def error(self) -> tuple[float, float] | None:
        if self.hole is None:
            return None
        return (self.landed[0] - self.hole[0], self.landed[1] - self.hole[1])

    def to_json(self) -> dict[str, Any]:
        err = self.error
        return {"k": self.k, "cylinder": self.cylinder, "result": self.result,
                "hole_mm": _rounded(self.hole), "landed_mm": _rounded(self.landed),
                "error_mm": _rounded(err, 4)}


def _rounded(p: tuple[float, float] | None, digits: int = 3) -> list[float] | None:
    return None if p is None else [round(float(p[0]), digits), round(float(p[1]), digits)]


def _box(params: Params, key: str, default: Box) -> Box:
    table = params.table(key, {})
    x = table.get_floats("x", list(default.x), length=2)
    y = table.get_floats("y", list(default.y), length=2)
    table.finish()
    for axis, (lo, hi) in (("x", x), ("y", y)):
        if lo >= hi:
            raise table.error(axis, f"expected [min, max] with min < max, got [{lo:g}, {hi:g}]")
    return Box((x[0], x[1]), (y[0], y[1]))


def read_layout(params: Params) -> CellLayout:
    """The ``[sim]`` keys of the table layout: ``region_a``, ``region_b`` ({x, y} ranges),
    ``table_z_mm``, ``cylinder`` {diameter_mm, height_mm, count}, ``plate`` {size_mm, thickness_mm,
    hole_diameter_mm, square_hole_mm, turn_deg}, ``cup`` {diameter_mm, compliance_mm}."""
    d = CellLayout()
    region_a = _box(params, "region_a", d.region_a)
    region_b = _box(params, "region_b", d.region_b)
    table_z = params.get_float("table_z_mm", d.table_z_mm)
    cyl = params.table("cylinder", {})
    cyl_d = cyl.get_float("diameter_mm", d.cylinder_diameter_mm, positive=True)
    cyl_h = cyl.get_float("height_mm", d.cylinder_height_mm, positive=True)
    count = cyl.get_int("count", d.cylinders_per_batch, min=1, max=50)
    cyl.finish()
    plate = params.table("plate", {})
    size = plate.get_floats("size_mm", list(d.plate_size_mm), length=2)
    thickness = plate.get_float("thickness_mm", d.plate_thickness_mm, positive=True)
    hole = plate.get_float("hole_diameter_mm", d.hole_diameter_mm, positive=True)
    square = plate.get_float("square_hole_mm", d.square_hole_mm, min=0.0)
    turn = plate.get_float("turn_deg", d.plate_turn_deg, min=0.0, max=90.0)
    plate.finish()
    if hole <= cyl_d:
        raise plate.error("hole_diameter_mm", f"the hole ({hole:g} mm) must be wider than the cylinder ({cyl_d:g} mm)")
    if thickness >= cyl_h:
        raise plate.error("thickness_mm", f"the plate ({thickness:g} mm) must be thinner than the cylinder is "
                                          f"tall ({cyl_h:g} mm)")
    # Room for the holes as `ScaraCellWorld._new_plate` lays them out: the round one in one half, the
    # square one in the other, each 4 mm clear of the edges and of the middle line.
    margin = 0.5 * hole + _HOLE_MARGIN_MM
    q = 0.5 * square * math.sqrt(2.0) + _HOLE_MARGIN_MM
    need_w = 4.0 * max(margin, q) if square else 2.0 * margin
    need_h = 2.0 * max(margin, q if square else 0.0)
    if size[0] < need_w or size[1] < need_h:
        raise plate.error("size_mm", f"a plate of {size[0]:g} x {size[1]:g} mm is too small for its holes (needs "
                                     f"{need_w:g} x {need_h:g} mm)")
    cup = params.table("cup", {})
    cup_d = cup.get_float("diameter_mm", d.cup_diameter_mm, positive=True)
    compliance = cup.get_float("compliance_mm", d.cup_compliance_mm, min=0.0)
    cup.finish()
    if cup_d >= cyl_d:
        raise cup.error("diameter_mm", f"the cup ({cup_d:g} mm) must be smaller than the cylinder's top ({cyl_d:g} mm)")
    return CellLayout(region_a, region_b, table_z, cyl_d, cyl_h, count, (size[0], size[1]), thickness, hole,
                      square, turn, cup_d, compliance)


def read_camera(params: Params) -> tuple[FixedCameraModel, float, float]:
    """The ``[sim.camera]`` table: ``size`` [w, h] px, ``focal_px``, ``principal_px``, ``lens``
    (k1, k2, p1, p2, k3), ``at_mm`` (optical centre, robot frame), ``yaw_deg``, ``blur_px``,
    ``noise_dn``. Returns the model, the blur and the read noise."""
    t = params.table("camera", {})
    d = FixedCameraModel()
    size = t.get_floats("size", [float(CHAMELEON3_SIZE[0]), float(CHAMELEON3_SIZE[1])], length=2)
    focal = t.get_float("focal_px", d.focal_px, positive=True)
    principal = t.get_floats("principal_px", list(d.principal_px), length=2)
    lens = t.get_floats("lens", list(DEFAULT_LENS), length=5)
    at = t.get_floats("at_mm", [305.0, 0.0, 320.0], length=3)
    yaw = t.get_float("yaw_deg", 0.0, min=-180.0, max=180.0)
    blur = t.get_float("blur_px", 1.0, min=0.0, max=5.0)
    noise = t.get_float("noise_dn", 1.5, min=0.0, max=50.0)
    t.finish()
    if any(v != int(v) or v < 16 for v in size):
        raise t.error("size", "expected [width, height] in whole pixels")
    try:
        model = FixedCameraModel((int(size[0]), int(size[1])), focal, (principal[0], principal[1]),
                                 tuple(lens), (at[0], at[1], at[2]), math.radians(yaw))
    except ValueError as exc:
        raise t.error(None, str(exc)) from None
    return model, blur, noise


class SimFixedCamera:
    """The fixed camera as a `devices.interfaces.Camera`: each grab renders the world as it is now."""

    def __init__(self, name: str, world: ScaraCellWorld) -> None:
        self.name = name
        self.world = world
        self._connected = False
        self._seq = 0
        self._broken: str | None = None

    def connect(self, timeout_s: float) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def fault(self) -> DeviceFault | None:
        if self._broken is not None:
            return DeviceFault(self.name, self._broken, code="no_frame")
        return None if self._connected else DeviceFault(self.name, "not connected", code="not_connected")

    def resolution(self) -> tuple[int, int]:
        return self.world.camera.model.size

    def grab(self) -> OpStatus[Frame]:
        fault = self.fault()
        if fault is not None:
            return OpStatus.failed(fault, "grab")
        self._seq += 1
        return OpStatus.finished(Frame(self.world.frame(), self.world.clock.now(), self.name, self._seq), "grab")

    def sim_unplug(self, reason: str = "no frame within 1 s: the camera's USB link is down") -> None:
        self._broken = reason

    def sim_plug(self) -> None:
        self._broken = None


class _SerialScara:
    """The real adapter on a null modem to the simulated ClearCore, built only when it connects."""

    def __init__(self, ctx: BuildContext) -> None:
        settings = read_link_settings(ctx.params, need_port=False)
        ctx.params.finish()
        self.baud = settings.baud
        self.modem: NullModem | None = None
        self.controller: SimulatedClearCore | None = None
        self.faults = LineFaults()        # wire faults a scenario arms (sim_garble_replies)
        # An unopened pyserial port: the adapter opens it once the null modem exists.
        self.port = serial.Serial()
        self.robot = ClearCoreScara(self.port, name=ctx.role, config=settings.config, baud=settings.baud,
                                    reply_timeout_s=settings.reply_timeout_s, poll_s=settings.poll_s,
                                    watchdog_s=settings.watchdog_s, home_on_connect=settings.home_on_connect,
                                    on_connect=self._start, on_close=self._stop)

    def _start(self) -> None:
        self._stop()
        self.modem = NullModem(baud=self.baud, manipulator=self.faults)
        self.controller = SimulatedClearCore(self.modem.port_b, baud=self.baud, name=self.robot.name)
        self.controller.start()
        self.port.port = self.modem.port_a
        self.port.baudrate = self.baud

    def _stop(self) -> None:
        if self.controller is not None:
            self.controller.close()
            self.controller = None
        if self.modem is not None:
            self.modem.close()
            self.modem = None

    def true_joints(self) -> tuple[float, ...]:
        joints = self.controller.sim_joints() if self.controller is not None else ()
        return joints if joints else self.robot.joint_positions()


class ScaraCellWorld(World):
    """The world (see the module docstring). Built by the station from its ``[sim]`` table."""

    title = "the simulated SCARA cell"

    def __init__(self, ctx: WorldContext) -> None:
        p = ctx.params
        self.clock: Clock = ctx.clock
        self.seed = ctx.seed
        self.link = p.get_str("link", "stepped", choices=("stepped", "serial"))
        self.repeatability_mm = p.get_float("repeatability_mm", 0.02, min=0.0, max=5.0)
        self.max_parts = p.get_int("parts", 0, min=0)
        self.layout = read_layout(p)
        model, blur, noise = read_camera(p)
        # Which image model the camera renders with: "own" (worlds/scara/camera.py) or "independent"
        # (worlds/imaging/camera_model/table_scene.py), so a scenario can run on both (issue 19).
        self.image_model = p.get_str("image_model", "own", choices=IMAGE_MODELS)
        p.finish()
        self.camera = FixedCamera(model, self.layout.plate_top_z, blur_px=blur, read_noise_dn=noise)
        self._check_in_view(p)
        streams = np.random.SeedSequence(ctx.seed).spawn(3)
        self._scene_rng = np.random.default_rng(streams[0])
        self._camera_rng = np.random.default_rng(streams[1])
        self._robot_rng = np.random.default_rng(streams[2])
        self.independent: table_scene.TableCamera | None = None
        if self.image_model == "independent":
            self.independent = table_scene.TableCamera(model, Lighting.room(), blur, noise, self._camera_rng)
        self.robot: SimulatedScara | ClearCoreScara | None = None
        self._serial: _SerialScara | None = None
        self.gripper: SimVacuumGripper | None = None
        self.cameras: list[SimFixedCamera] = []
        self.cylinders: list[SimCylinder] = []
        self.placements: list[Placement] = []
        self.frames = 0
        self._next_cylinder = 1
        self._refill = True
        self._round_hole = True
        self.plate = self._new_plate()
        self._new_batch()
        self._wall_origin: float | None = None
        self._sim_origin = 0.0

    def _check_in_view(self, params: Params) -> None:
        w, h = self.camera.model.size
        lay = self.layout
        for key, box, z in (("region_a", lay.region_a, lay.cylinder_top_z),
                            ("region_b", lay.region_b, lay.plate_top_z)):
            corners = np.column_stack((box.corners(), np.full(4, z)))
            px = self.camera.model.project(corners)
            if px[:, 0].min() < 8 or px[:, 1].min() < 8 or px[:, 0].max() > w - 9 or px[:, 1].max() > h - 9:
                raise params.error(key, f"{key} ({box.x[0]:g}..{box.x[1]:g}, {box.y[0]:g}..{box.y[1]:g} mm) is not "
                                        "wholly in the camera's view")

    # -- devices ------------------------------------------------------------------------------------
    def device(self, ctx: BuildContext) -> Device:
        return simulate(self, ctx)

    # -- stand-ins (devices.kinds) --------------------------------------------------------------------
    def simulate_scara(self, ctx: BuildContext) -> Device:
        return self._robot(ctx)

    def simulate_vacuum(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())   # the real cup's signals do not apply to the simulated one
        if self.robot is None:
            ctx.device(str(ctx.params.data.get("io", "robot")))
        if self.gripper is None:
            self.gripper = SimVacuumGripper(self.clock, self.tool_pose, pick=self._pick, release=self._release,
                                            name=ctx.role)
        return self.gripper

    def simulate_camera(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())
        camera = SimFixedCamera(ctx.role, self)
        self.cameras.append(camera)
        return camera

    def _robot(self, ctx: BuildContext) -> Device:
        if self.robot is not None:
            return self.robot
        if self.link == "serial":
            self._serial = _SerialScara(ctx)
            self.robot = self._serial.robot
        else:
            settings = read_link_settings(ctx.params, need_port=False)
            ctx.params.finish()
            self.robot = SimulatedScara(self.clock, settings.config, name=ctx.role, rng=self._robot_rng,
                                        repeatability_mm=self.repeatability_mm)
        return self.robot

    def tool_pose(self) -> Pose:
        """Where the cup truly is (the controller's own joints over the serial link)."""
        if self._serial is not None:
            return self._serial.robot.kinematics.forward(self._serial.true_joints())
        if self.robot is None:
            return Pose(0.0, 0.0, 1000.0)        # no arm built yet: the cup is nowhere near the table
        return self.robot.tcp_pose()

    # -- the scene ------------------------------------------------------------------------------------
    def _new_plate(self) -> SimPlate:
        lay = self.layout
        rng = self._scene_rng
        w, h = lay.plate_size_mm
        turn = math.radians(lay.plate_turn_deg)
        angle = float(rng.uniform(-turn, turn))
        c, s = abs(math.cos(angle)), abs(math.sin(angle))
        half = (0.5 * (w * c + h * s), 0.5 * (w * s + h * c))
        box = lay.region_b
        if box.x[1] - box.x[0] < 2 * half[0] or box.y[1] - box.y[0] < 2 * half[1]:
            raise ValueError("region_b is too small for the plate")
        x = float(rng.uniform(box.x[0] + half[0], box.x[1] - half[0]))
        y = float(rng.uniform(box.y[0] + half[1], box.y[1] - half[1]))
        # The round hole in one half of the plate, the square one in the other, each clear of the edges.
        side = 1.0 if rng.random() < 0.5 else -1.0
        margin = 0.5 * lay.hole_diameter_mm + _HOLE_MARGIN_MM
        lx = side * float(rng.uniform(margin, 0.5 * w - margin)) if lay.square_hole_mm else \
            float(rng.uniform(-0.5 * w + margin, 0.5 * w - margin))
        ly = float(rng.uniform(-0.5 * h + margin, 0.5 * h - margin))
        square = None
        if lay.square_hole_mm:
            q = 0.5 * lay.square_hole_mm * math.sqrt(2.0) + _HOLE_MARGIN_MM
            square = (-side * float(rng.uniform(q, 0.5 * w - q)), float(rng.uniform(-0.5 * h + q, 0.5 * h - q)))
        plate = SimPlate(x, y, angle, None, square, hole_local=(lx, ly) if self._round_hole else None)
        if plate.hole_local is not None:
            cc, ss = math.cos(angle), math.sin(angle)
            plate.hole = (x + cc * lx - ss * ly, y + ss * lx + cc * ly)
        return plate

    def _plate_geometry(self, plate: SimPlate) -> PartGeometry:
        lay = self.layout
        w, h = lay.plate_size_mm
        outline = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        holes = []
        if plate.hole_local is not None:
            holes.append(HoleSpec(plate.hole_local[0], plate.hole_local[1], lay.hole_diameter_mm))
        return PartGeometry(name="plate", outline_mm=outline, holes=tuple(holes))

    def _plate_flats(self, plate: SimPlate) -> list[Flat]:
        """The plate's top face, and the square hole as a separate dark square cut out of it.

        The renderer cuts round holes only; a square hole is drawn by splitting the plate into the
        four strips around it (one outline each, never overlapping).
        """
        lay = self.layout
        geometry = self._plate_geometry(plate)
        if plate.square is None:
            return [Flat(PlacedPart(geometry, plate.x, plate.y, plate.angle_rad), lay.plate_top_z)]
        w, h = lay.plate_size_mm
        sx, sy = plate.square
        q = 0.5 * lay.square_hole_mm
        strips = [(-w / 2, sx - q, -h / 2, h / 2), (sx + q, w / 2, -h / 2, h / 2),
                  (sx - q, sx + q, -h / 2, sy - q), (sx - q, sx + q, sy + q, h / 2)]
        flats = []
        for x0, x1, y0, y1 in strips:
            outline = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
            holes = tuple(hl for hl in geometry.holes
                          if x0 + hl.diameter_mm / 2 <= hl.x_mm <= x1 - hl.diameter_mm / 2
                          and y0 + hl.diameter_mm / 2 <= hl.y_mm <= y1 - hl.diameter_mm / 2)
            part = PartGeometry(name="plate", outline_mm=outline, holes=holes)
            flats.append(Flat(PlacedPart(part, plate.x, plate.y, plate.angle_rad), lay.plate_top_z))
        return flats

    def _new_batch(self) -> None:
        lay = self.layout
        rng = self._scene_rng
        box = lay.region_a
        r = 0.5 * lay.cylinder_diameter_mm
        spacing = lay.cylinder_diameter_mm + 10.0
        placed: list[tuple[float, float]] = []
        for _ in range(2000):
            if len(placed) >= lay.cylinders_per_batch:
                break
            x = float(rng.uniform(box.x[0] + r, box.x[1] - r))
            y = float(rng.uniform(box.y[0] + r, box.y[1] - r))
            if all(math.hypot(x - a, y - b) >= spacing for a, b in placed):
                placed.append((x, y))
        for x, y in placed:
            self.cylinders.append(SimCylinder(f"C{self._next_cylinder:04d}", x, y, "region_a"))
            self._next_cylinder += 1

    def standing(self) -> list[SimCylinder]:
        return [c for c in self.cylinders if c.where == "region_a"]

    def frame(self) -> np.ndarray:
        """What the fixed camera sees now: the plate in region B and the cylinders standing in region A."""
        lay = self.layout
        if self.independent is not None:
            self.frames += 1
            return self.independent.render(self._solids())
        flats = self._plate_flats(self.plate) if self.plate is not None and self.plate.filled_by is None else []
        top = disc(lay.cylinder_diameter_mm)
        flats += [Flat(PlacedPart(top, c.x, c.y, 0.0), lay.cylinder_top_z) for c in self.standing()]
        self.frames += 1
        return self.camera.render(flats, self._camera_rng)

    def _solids(self) -> list[table_scene.Solid]:
        """The same scene as `frame` draws, as solids for the second image model."""
        lay = self.layout
        solids = [table_scene.cylinder(c.x, c.y, lay.cylinder_diameter_mm, lay.table_z_mm, lay.cylinder_top_z)
                  for c in self.standing()]
        plate = self.plate
        if plate is not None and plate.filled_by is None:
            hole = (plate.hole_local, lay.hole_diameter_mm) if plate.hole_local is not None else None
            square = (plate.square, lay.square_hole_mm) if plate.square is not None else None
            assert self.independent is not None
            solids.append(table_scene.plate((plate.x, plate.y), plate.angle_rad, lay.plate_size_mm, lay.table_z_mm,
                                            lay.plate_top_z, hole, square, self.independent.corner_radius_mm))
        return solids

    # -- the gripper's physics ----------------------------------------------------------------------------
    def _pick(self, tool: Pose) -> str | None:
        lay = self.layout
        if abs(tool.z - lay.cylinder_top_z) > lay.cup_compliance_mm:
            return None
        reach = 0.5 * (lay.cylinder_diameter_mm - lay.cup_diameter_mm)
        for cyl in self.standing():
            if math.hypot(tool.x - cyl.x, tool.y - cyl.y) <= reach:
                cyl.where = "gripper"
                cyl.offset = (cyl.x - tool.x, cyl.y - tool.y)
                return cyl.id
        return None

    def _release(self, cylinder_id: str, tool: Pose) -> None:
        cyl = next(c for c in self.cylinders if c.id == cylinder_id)
        cyl.x, cyl.y = tool.x + cyl.offset[0], tool.y + cyl.offset[1]
        plate = self.plate
        lay = self.layout
        w, h = lay.plate_size_mm
        local = plate.to_local(cyl.x, cyl.y) if plate is not None else (math.inf, math.inf)
        over_plate = plate is not None and plate.filled_by is None and abs(local[0]) <= w / 2 + 0.5 * \
            lay.cylinder_diameter_mm and abs(local[1]) <= h / 2 + 0.5 * lay.cylinder_diameter_mm
        if not over_plate:
            cyl.where = "dropped"
            self.placements.append(Placement(len(self.placements) + 1, cyl.id, None, (cyl.x, cyl.y), "dropped"))
            return
        assert plate is not None
        hole = plate.hole
        inside = hole is not None and math.hypot(cyl.x - hole[0], cyl.y - hole[1]) <= lay.clearance_mm
        cyl.where = "in_hole" if inside else "on_rim"
        plate.filled_by = cyl.id
        self.placements.append(Placement(len(self.placements) + 1, cyl.id, hole, (cyl.x, cyl.y), cyl.where))

    # -- time -----------------------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        if self._serial is not None:
            self._keep_to_wall_clock(now)
        if isinstance(self.robot, SimulatedScara):
            self.robot.step(now)
        if self.gripper is not None:
            self.gripper.step(now)
        tool = self.tool_pose()
        lay = self.layout
        clear = 0.5 * lay.cylinder_diameter_mm + 10.0
        if self.plate.filled_by is not None and not lay.region_b.contains(tool.x, tool.y, clear):
            self.plate = self._new_plate()
        if self._refill and not self.standing() and not lay.region_a.contains(tool.x, tool.y, clear):
            self._new_batch()

    def _keep_to_wall_clock(self, now: float) -> None:
        """The serial controller moves in real time: never let the station clock run ahead of it."""
        wall = time.monotonic()
        if self._wall_origin is None:
            self._wall_origin, self._sim_origin = wall, now
            return
        ahead = (now - self._sim_origin) - (wall - self._wall_origin)
        if ahead > 0:
            time.sleep(min(ahead, 0.25))

    def finished(self) -> bool:
        holding = self.gripper is not None and self.gripper.held_part is not None
        return self.max_parts > 0 and len(self.placements) >= self.max_parts and not holding

    # -- test hooks -------------------------------------------------------------------------------------------
    def sim_link_silent(self, silent: bool = True) -> None:
        """Serial link only: nothing comes back from the controller (it hangs, or the cable is pulled)
        until called again with False."""
        modem = self._serial.modem if self._serial is not None else None
        if modem is None:
            raise RuntimeError("sim_link_silent needs [sim] link = \"serial\" and a connected robot")
        if silent:
            modem.silence(CONTROLLER_TO_HOST)
        else:
            modem.restore()

    def sim_garble_replies(self, count: int = 1) -> None:
        """Serial link only: the controller's next `count` replies arrive as line noise."""
        if self._serial is None:
            raise RuntimeError("sim_garble_replies needs [sim] link = \"serial\"")
        for _ in range(max(0, int(count))):
            self._serial.faults.garbage_next(CONTROLLER_TO_HOST)

    def sim_remove_hole(self) -> None:
        """The plate in region B (and every later one) has no round hole: a wrong plate was put down."""
        self._round_hole = False
        self.plate.hole = None
        self.plate.hole_local = None

    def sim_empty_region_a(self) -> None:
        """Take every cylinder out of region A, and bring no more."""
        self._refill = False
        for cyl in self.standing():
            cyl.where = "removed"

    def sim_set_plate(self, x: float, y: float, angle_rad: float = 0.0,
                      hole_local: tuple[float, float] | None = (0.0, 0.0)) -> SimPlate:
        """Put the plate at (x, y) turned by `angle_rad`, its round hole at `hole_local` (plate frame,
        None for none) and no square hole."""
        plate = SimPlate(x, y, angle_rad, None, None, hole_local=hole_local)
        if hole_local is not None:
            c, s = math.cos(angle_rad), math.sin(angle_rad)
            plate.hole = (x + c * hole_local[0] - s * hole_local[1], y + s * hole_local[0] + c * hole_local[1])
        self.plate = plate
        return plate

    # -- report -----------------------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        done = self.placements
        in_hole = [p for p in done if p.result == "in_hole"]
        errors = np.array([p.error for p in done if p.error is not None], dtype=float).reshape(-1, 2)
        stats: dict[str, Any] = {}
        if len(errors):
            a = np.abs(errors)
            radial = np.hypot(errors[:, 0], errors[:, 1])
            stats = {"mean_abs": [round(float(v), 4) for v in a.mean(axis=0)],
                     "max_abs": [round(float(v), 4) for v in a.max(axis=0)],
                     "mean": [round(float(v), 4) for v in errors.mean(axis=0)],
                     "std": [round(float(v), 4) for v in errors.std(axis=0)],
                     "mean_radial": round(float(radial.mean()), 4),
                     "max_radial": round(float(radial.max()), 4)}
        picked = sum(1 for c in self.cylinders if c.where not in ("region_a", "removed"))
        return {
            "parts_done": len(done),
            "placements": len(done),
            "in_hole": len(in_hole),
            "missed": len(done) - len(in_hole),
            "cylinders_picked": picked,
            "clearance_mm": round(self.layout.clearance_mm, 3),
            "positioning_error_mm": stats,
            "paper_mean_abs_error_mm": list(PAPER_MEAN_ERROR_MM),
            "link": self.link,
            "image_model": self.image_model,
            "frames": self.frames,
            "per_placement": [p.to_json() for p in done],
        }



def build(ctx: WorldContext) -> ScaraCellWorld:
    return ScaraCellWorld(ctx)
