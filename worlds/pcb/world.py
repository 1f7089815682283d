"""The simulated PCB repair world: a board on the fixture, the flange camera's view, two laser spots,
hot air and a vacuum pick-up (issue 11, after the paper's sections 2.3, 2.7 and 4).

The board (from a board file, `catalog.boards`) lies on the fixture with a placement error of a few
mm and a small rotation, drawn once from the seeded generator: the station knows only the nominal
pose, so visual servoing has real work to do. The world takes the tool pose (x, y, z mm and yaw rad
about z, a SCARA's `Pose(x, y, z, 0, 0, yaw)`) and answers what the camera sees from there: the board
texture warped by the camera's plane homography (scale f / Z, rotation with the yaw), the diffuse
light's vignetting, the two laser spots where their rays meet the board, and sensor noise. Hot air
heats the components near the nozzle (`pcb_thermal`); a component comes off only when its joints
are molten and the vacuum holds it as the tool lifts.

Time comes only from `step(now)` (the station clock); randomness only from the generator passed in.
Test hooks and ground truth are named ``sim_*``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from algo.geometry import Pose
from catalog.boards import BoardLayout, load_board_file
from devices.base import Clock, Device, DeviceFault
from devices.factory import BuildContext, World, WorldContext
from devices.kinds import simulate
from devices.params import Params
from devices.scara.sim_robot import SimulatedScara
from worlds.imaging.camera_model import IMAGE_MODELS
from worlds.pcb.optics import CameraSpec, LaserMount, SpotGeometry, laser_spots
from worlds.pcb.render import (
    MATERIAL_INDEX,
    MATERIALS,
    BoardFeatures,
    BoardTexture,
    component_shape,
    default_features,
)
from worlds.pcb.thermal import HotAirSpec, JointState, SolderSpec, jet_efficiency, relax, time_constant_s

if TYPE_CHECKING:
    from worlds.imaging.camera_model.pcb_scene import IndependentPcbCamera

# Image level of a unit-reflectance surface under the laser core at a 0.3 mm (1-sigma) spot and
# power 1: a 40 mW class-3R diode into a webcam with auto-exposure off saturates by far (paper 3.3
# notes the glare), so this is a few times the sensor's 255.
_LASER_LEVEL = 2000.0
_LASER_REF_SIGMA_MM = 0.3
# Bayer filter leakage of 650 nm light into the green and blue channels: a bright spot turns white.
_LASER_BGR = np.array([0.06, 0.12, 1.0], np.float32)
_PSF_SIGMA_PX = 0.7              # the C270's lens blur, 1 sigma


@dataclass(frozen=True)
class PcbWorldConfig:
    """Everything about the simulated cell that is not in the board file."""

    board_origin_mm: tuple[float, float] = (180.0, 180.0)   # nominal robot-frame lower-left corner
    board_yaw_deg: float = 0.0                               # nominal rotation on the fixture
    board_z_mm: float = 0.0                                  # board surface height in the robot frame
    placement_error_mm: float = 5.0      # fixture tolerance: uniform in +-e on x and y
    placement_yaw_deg: float = 1.5       # and +-this on the rotation
    component_jitter_mm: float = 0.05    # each body's SMT placement error over its pads (1 sigma)
    component_jitter_deg: float = 0.5
    px_per_mm: float = 20.0
    camera: CameraSpec = field(default_factory=CameraSpec)
    lasers: LaserMount = field(default_factory=LaserMount)
    hot_air: HotAirSpec = field(default_factory=HotAirSpec)
    solder: SolderSpec = field(default_factory=SolderSpec)
    nozzle_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)  # nozzle tip in the tool frame
    grip_gap_mm: float = 1.5             # the vacuum seals on a part top within this gap ...
    grip_radius_mm: float = 1.0          # ... and this far off its centre
    noise_sigma: float = 2.0             # sensor noise, grey levels (1 sigma)
    vignetting: float = 0.2              # relative light loss in the image corners
    # The end-effector's laser mounting errors are drawn from this seed when set, not from the
    # world's: the same physical end-effector (and so one laser calibration file) over every run.
    laser_mount_seed: int | None = None
    board_arrives_s: float = 1.0         # the operator puts the board on the fixture at this time
    board_input: str = "di7"             # the robot controller's input that reads true while a board is there
    # Which image model the flange camera renders with: "own" (this module, worlds/pcb/render)
    # or "independent" (worlds/imaging/camera_model/pcb_scene), so a scenario can run on both (issue 19).
    image_model: str = "own"

    @classmethod
    def from_params(cls, params: Params) -> PcbWorldConfig:
        """Read a station's ``[sim]`` table (without ``world``); unknown keys are errors."""
        d = cls()
        origin = params.get_floats("board_origin_mm", list(d.board_origin_mm), length=2)
        cam = params.table("camera", {})
        camera = CameraSpec(
            width=cam.get_int("width", d.camera.width, min=16),
            height=cam.get_int("height", d.camera.height, min=16),
            dfov_deg=cam.get_float("dfov_deg", d.camera.dfov_deg, min=1.0, max=170.0),
            offset_mm=tuple(cam.get_floats("offset_mm", list(d.camera.offset_mm), length=3)),
            mount_yaw_rad=math.radians(cam.get_float("mount_yaw_deg", 0.0)),
        )
        cam.finish()
        las = params.table("lasers", {})
        lasers = LaserMount(
            baseline_mm=las.get_float("baseline_mm", d.lasers.baseline_mm, min=0.0),
            tilt_deg=las.get_float("tilt_deg", d.lasers.tilt_deg, min=1.0, max=90.0),
            exit_z_mm=las.get_float("exit_z_mm", d.lasers.exit_z_mm),
            axis_deg=las.get_float("axis_deg", d.lasers.axis_deg),
            power=las.get_float("power", d.lasers.power, positive=True),
            misalign_deg=las.get_float("misalign_deg", d.lasers.misalign_deg, min=0.0),
        )
        mount_seed = las.get_int("mount_seed", None, min=0)
        las.finish()
        air = params.table("hot_air", {})
        hot_air = HotAirSpec(
            setpoint_c=air.get_float("setpoint_c", d.hot_air.setpoint_c, min=50.0, max=d.hot_air.max_setpoint_c),
            jet_radius_mm=air.get_float("jet_radius_mm", d.hot_air.jet_radius_mm, positive=True),
            heater_tau_s=air.get_float("heater_tau_s", d.hot_air.heater_tau_s, positive=True),
        )
        air.finish()
        return cls(
            board_origin_mm=(origin[0], origin[1]),
            board_yaw_deg=params.get_float("board_yaw_deg", d.board_yaw_deg),
            board_z_mm=params.get_float("board_z_mm", d.board_z_mm),
            placement_error_mm=params.get_float("placement_error_mm", d.placement_error_mm, min=0.0),
            placement_yaw_deg=params.get_float("placement_yaw_deg", d.placement_yaw_deg, min=0.0),
            noise_sigma=params.get_float("noise_sigma", d.noise_sigma, min=0.0),
            camera=camera, lasers=lasers, hot_air=hot_air, laser_mount_seed=mount_seed,
            board_arrives_s=params.get_float("board_arrives_s", d.board_arrives_s, min=0.0),
            board_input=params.get_str("board_input", d.board_input),
            image_model=params.get_str("image_model", d.image_model, choices=IMAGE_MODELS),
        )


@dataclass
class ComponentState:
    """A component's truth: where it really is (robot frame), its joints, and whether it is still on."""

    ref: str
    x_mm: float
    y_mm: float
    yaw_rad: float
    top_z_mm: float
    joints: JointState
    state: str = "on_board"          # on_board, lifted (on the nozzle), dropped


class PcbWorld(World):
    """The PCB repair cell's simulated world (see the module docstring)."""

    title = "the PCB repair cell"

    def __init__(self, layout: BoardLayout, config: PcbWorldConfig | None = None, *,
                 rng: np.random.Generator, clock: Clock, features: BoardFeatures | None = None,
                 laser_rays: tuple[tuple[np.ndarray, np.ndarray], ...] | None = None) -> None:
        """`laser_rays` puts the same end-effector (its lasers' mounting errors) over another board,
        e.g. the calibration panel; by default they are drawn from `rng`."""
        self.layout = layout
        self.config = cfg = config or PcbWorldConfig()
        self.clock = clock
        self._rng = rng
        self.features = features or default_features(layout)
        e = cfg.placement_error_mm
        yaw_err = math.radians(cfg.placement_yaw_deg)
        self.board_pose = (cfg.board_origin_mm[0] + float(rng.uniform(-e, e)),
                           cfg.board_origin_mm[1] + float(rng.uniform(-e, e)),
                           math.radians(cfg.board_yaw_deg) + float(rng.uniform(-yaw_err, yaw_err)))
        placements: dict[str, tuple[float, float, float]] = {}
        for c in layout:
            jx, jy = rng.normal(0.0, cfg.component_jitter_mm, 2)
            ja = rng.normal(0.0, math.radians(cfg.component_jitter_deg))
            placements[c.ref] = (c.x_mm + float(jx), c.y_mm + float(jy), c.rotation_rad + float(ja))
        self.texture = BoardTexture(layout, placements, self.features, rng, px_per_mm=cfg.px_per_mm)
        drawn = cfg.lasers.rays(rng)      # drawn either way: the rest of the world stays the same
        if laser_rays is None and cfg.laser_mount_seed is not None:
            laser_rays = cfg.lasers.rays(np.random.default_rng(cfg.laser_mount_seed))
        self.laser_rays = laser_rays if laser_rays is not None else drawn
        self.components: dict[str, ComponentState] = {}
        for c in layout:
            shape = component_shape(c)
            bx, by, ba = placements[c.ref]
            wx, wy = self.board_to_world(bx, by)
            tau = time_constant_s(cfg.solder, shape.body_x_mm * shape.body_y_mm)
            self.components[c.ref] = ComponentState(
                c.ref, wx, wy, ba + self.board_pose[2], cfg.board_z_mm + shape.height_mm,
                JointState(tau, cfg.hot_air.ambient_c, cfg.hot_air.ambient_c))
        w, h = cfg.camera.width, cfg.camera.height
        self._noise = []
        if cfg.noise_sigma > 0:
            for _ in range(4):
                n = rng.standard_normal((h, w, 3), dtype=np.float32) * np.float32(cfg.noise_sigma)
                self._noise.append((np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8)))
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        cx, cy = cfg.camera.principal_px
        r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (cx ** 2 + cy ** 2)
        self._gain = (1.0 - cfg.vignetting * r2).astype(np.float32)
        self._gain_u8 = np.repeat(np.round(self._gain * 255.0).astype(np.uint8)[:, :, None], 3, axis=2)
        lut = np.zeros((256, 3), np.float32)
        for i, m in enumerate(MATERIALS):
            lut[i] = (m.laser_reflectance, m.halo_fraction, m.halo_mm)
        self._material_lut = lut
        # Actuators and the tool.
        self._tool = Pose(cfg.board_origin_mm[0], cfg.board_origin_mm[1], cfg.board_z_mm + 300.0)
        self._pose_source: Callable[[], Pose] | None = None
        self.robot: SimulatedScara | None = None    # built by `device` for a SCARA role (station runs)
        self.lasers_on = True
        self._dead_lasers = 0                # sim_laser_fault: how many of the two diodes give no light
        self.exposure = 1.0                  # relative exposure of the camera (1: the diffuse light's white)
        self.hot_air_on = False
        self.hot_air_setpoint_c = cfg.hot_air.setpoint_c
        self.air_temperature_c = cfg.hot_air.ambient_c
        self.vacuum_on = False
        self._sealed: str | None = None      # the component the vacuum cup sits on
        self._carried: str | None = None     # the component lifted on the nozzle
        self._last_step: float | None = None
        self.frames_rendered = 0
        self.independent: IndependentPcbCamera | None = None
        if cfg.image_model == "independent":
            from worlds.imaging.camera_model.pcb_scene import IndependentPcbCamera

            # Its own stream, drawn last: the rest of the world is the same on either model.
            self.independent = IndependentPcbCamera(self, np.random.default_rng(int(rng.integers(2 ** 63))))

    # -- frames -----------------------------------------------------------------------------------
    def board_to_world(self, x: float, y: float) -> tuple[float, float]:
        """Truth: robot-frame position of a board-frame point, with the placement error."""
        bx, by, ba = self.board_pose
        c, s = math.cos(ba), math.sin(ba)
        return (bx + c * x - s * y, by + s * x + c * y)

    def world_to_board(self, x: float, y: float) -> tuple[float, float]:
        bx, by, ba = self.board_pose
        c, s = math.cos(ba), math.sin(ba)
        dx, dy = x - bx, y - by
        return (c * dx + s * dy, -s * dx + c * dy)

    def _board_matrix(self) -> np.ndarray:
        bx, by, ba = self.board_pose
        c, s = math.cos(ba), math.sin(ba)
        return np.array([[c, -s, bx], [s, c, by], [0.0, 0.0, 1.0]])

    # -- the tool ---------------------------------------------------------------------------------
    def attach_pose_source(self, source: Callable[[], Pose] | None) -> None:
        """Read the tool pose from a robot (e.g. the simulated SCARA's `tcp_pose`) from now on."""
        self._pose_source = source

    def set_tool_pose(self, pose: Pose) -> None:
        """Put the tool at `pose` (for a world driven without a robot: benchmarks, tests)."""
        if not pose.is_finite():
            raise ValueError(f"tool pose must be finite, got {pose}")
        self._tool = pose

    def tool_pose(self) -> Pose:
        return self._pose_source() if self._pose_source is not None else self._tool

    def nozzle_position(self, pose: Pose | None = None) -> np.ndarray:
        p = pose or self.tool_pose()
        return p.position() + p.rotation_matrix() @ np.asarray(self.config.nozzle_offset_mm, float)

    # -- camera -----------------------------------------------------------------------------------
    def camera_depth_mm(self, pose: Pose | None = None) -> float:
        """Truth: distance from the optical centre to the board along the optical axis."""
        centre, r_wc = self.config.camera.world_pose(pose or self.tool_pose())
        axis = r_wc[:, 2]
        if axis[2] >= 0:
            return math.inf
        return float((self.config.board_z_mm - centre[2]) / axis[2])

    def texel_to_image(self, pose: Pose, level: int) -> np.ndarray:
        h = self.config.camera.plane_homography(pose, self.config.board_z_mm)
        return h @ self._board_matrix() @ self.texture.texel_to_board(level)

    def render(self, pose: Pose | None = None) -> np.ndarray:
        """The camera image (BGR, uint8) from the tool pose (default: the current one)."""
        cfg = self.config
        pose = pose or self.tool_pose()
        depth = self.camera_depth_mm(pose)
        w, h = cfg.camera.width, cfg.camera.height
        if not math.isfinite(depth) or depth <= 1.0:
            return np.zeros((h, w, 3), np.uint8)
        if self.independent is not None:
            spots = laser_spots(cfg.camera, cfg.lasers, self.laser_rays, pose, cfg.board_z_mm) if self.lasers_on \
                else [None, None]
            on = [None] * self._dead_lasers + list(spots[self._dead_lasers:])
            self.frames_rendered += 1
            return self.independent.render(pose, depth, on, self.exposure)
        level = self.texture.level_for(depth / cfg.camera.focal_px)
        m = self.texel_to_image(pose, level)
        table = MATERIALS[MATERIAL_INDEX["table"]].bgr
        img = cv2.warpPerspective(self.texture.colour_levels[level], m, (w, h), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_CONSTANT, borderValue=table)
        img = cv2.multiply(img, self._gain_u8, scale=self.exposure / 255.0)
        if self.lasers_on:
            spots = laser_spots(cfg.camera, cfg.lasers, self.laser_rays, pose, cfg.board_z_mm)
            for spot in spots[self._dead_lasers:]:
                if spot is not None:
                    self._draw_spot(img, spot, m, level)
        if self._noise:
            pos, neg = self._noise[int(self._rng.integers(len(self._noise)))]
            cv2.add(img, pos, dst=img)
            cv2.subtract(img, neg, dst=img)
        self.frames_rendered += 1
        return img

    def _draw_spot(self, img: np.ndarray, spot: SpotGeometry, m: np.ndarray, level: int) -> None:
        """Add one laser spot: a core Gaussian on every surface, a halo where light scatters under it."""
        h, w = img.shape[:2]
        cov = spot.cov_px + np.eye(2) * _PSF_SIGMA_PX ** 2
        s = spot.px_per_mm
        max_halo = max(mat.halo_mm for mat in MATERIALS) * s
        half = math.ceil(max(4.0 * math.sqrt(float(np.max(np.linalg.eigvalsh(cov)))), 3.0 * max_halo))
        u, v = float(spot.pixel[0]), float(spot.pixel[1])
        x0, y0 = math.floor(u) - half, math.floor(v) - half
        x1, y1 = x0 + 2 * half + 2, y0 + 2 * half + 2
        cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if cx0 >= cx1 or cy0 >= cy1:
            return
        shift = np.array([[1.0, 0.0, -cx0], [0.0, 1.0, -cy0], [0.0, 0.0, 1.0]])
        mats = cv2.warpPerspective(self.texture.material_levels[level], shift @ m, (cx1 - cx0, cy1 - cy0),
                                   flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                                   borderValue=MATERIAL_INDEX["table"])
        props = self._material_lut[np.asarray(mats, dtype=np.intp)]  # (rows, cols, 3): reflectance, halo share, halo mm
        yy, xx = np.mgrid[cy0:cy1, cx0:cx1].astype(np.float32)
        dx, dy = xx - u, yy - v
        inv = np.linalg.inv(cov)
        core = np.exp(-0.5 * (inv[0, 0] * dx * dx + 2 * inv[0, 1] * dx * dy + inv[1, 1] * dy * dy))
        core *= s * s / (2.0 * math.pi * math.sqrt(float(np.linalg.det(cov))))        # per mm^2
        sig_h = np.maximum(props[:, :, 2] * s, 0.5)
        halo = np.exp(-0.5 * (dx * dx + dy * dy) / (sig_h * sig_h)) * (s * s / (2.0 * math.pi * sig_h * sig_h))
        level_scale = self.config.lasers.power * _LASER_LEVEL * 2.0 * math.pi * _LASER_REF_SIGMA_MM ** 2
        light = level_scale * props[:, :, 0] * ((1.0 - props[:, :, 1]) * core + props[:, :, 1] * halo)
        light *= self._gain[cy0:cy1, cx0:cx1] * self.exposure
        roi = img[cy0:cy1, cx0:cx1].astype(np.float32)
        roi += light[:, :, None] * _LASER_BGR
        img[cy0:cy1, cx0:cx1] = np.clip(roi, 0, 255).astype(np.uint8)

    # -- ground truth for tests and benchmarks ----------------------------------------------------
    def sim_spots(self, pose: Pose | None = None) -> list[SpotGeometry | None]:
        cfg = self.config
        return laser_spots(cfg.camera, cfg.lasers, self.laser_rays, pose or self.tool_pose(), cfg.board_z_mm)

    def sim_material_at(self, x_mm: float, y_mm: float) -> str:
        """What is at a robot-frame point of the board plane (``table`` off the board)."""
        bx, by = self.world_to_board(x_mm, y_mm)
        return self.texture.material_at(bx, by)

    def sim_spot_surfaces(self, pose: Pose | None = None, radius_scale: float = 1.5) -> list[dict[str, float]]:
        """For each spot: share of each material within `radius_scale` beam radii of its centre."""
        out: list[dict[str, float]] = []
        for spot in self.sim_spots(pose):
            if spot is None:
                out.append({})
                continue
            r = radius_scale * self.config.lasers.beam_radius_mm(spot.path_mm) / math.cos(
                math.radians(90.0 - self.config.lasers.tilt_deg))
            counts: dict[str, float] = {}
            ring = [(0.0, 0.0)] + [(r * f * math.cos(a), r * f * math.sin(a))
                                   for f in (0.5, 1.0) for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)]
            for dx, dy in ring:
                name = self.sim_material_at(float(spot.point_mm[0] + dx), float(spot.point_mm[1] + dy))
                counts[name] = counts.get(name, 0.0) + 1.0 / len(ring)
            out.append(counts)
        return out

    def sim_component_xy(self, ref: str) -> tuple[float, float]:
        c = self.components[ref]
        return (c.x_mm, c.y_mm)

    def nominal_component_xy(self, ref: str) -> tuple[float, float]:
        """Where the station believes a component is: the board file on the nominal board pose."""
        c = self.layout.get(ref)
        ox, oy = self.config.board_origin_mm
        a = math.radians(self.config.board_yaw_deg)
        return (ox + math.cos(a) * c.x_mm - math.sin(a) * c.y_mm, oy + math.sin(a) * c.x_mm + math.cos(a) * c.y_mm)

    # -- faults a scenario injects ---------------------------------------------------------------
    def sim_laser_fault(self, dead: int = 2) -> None:
        """`dead` of the two laser diodes give no light (2: no spot at all, 1: one spot); 0 repairs them."""
        if dead not in (0, 1, 2):
            raise ValueError(f"dead lasers: 0, 1 or 2, got {dead!r}")
        self._dead_lasers = int(dead)

    def sim_bump_board(self, dx_mm: float, dy_mm: float) -> None:
        """Someone knocks the board in its fixture: it and every part on it move by (dx, dy) mm in the
        robot frame (a part on the nozzle stays there). What the camera was tracking jumps away."""
        bx, by, ba = self.board_pose
        self.board_pose = (bx + float(dx_mm), by + float(dy_mm), ba)
        for comp in self.components.values():
            if comp.ref != self._carried:
                comp.x_mm += float(dx_mm)
                comp.y_mm += float(dy_mm)

    # -- hot air and vacuum -----------------------------------------------------------------------
    def set_lasers(self, on: bool) -> None:
        self.lasers_on = bool(on)

    def set_exposure(self, exposure: float) -> None:
        """Camera exposure relative to the default (the C270 takes a manual exposure over UVC):
        a depth frame is taken short, so white silkscreen stays below saturation and a spot on it
        still shows its red fringe (paper 2.8: fixed exposure settings)."""
        if not 0.0 < exposure <= 4.0:
            raise ValueError(f"exposure must be in (0, 4], got {exposure!r}")
        self.exposure = float(exposure)

    def set_hot_air(self, on: bool, setpoint_c: float | None = None) -> None:
        if setpoint_c is not None:
            if not 0.0 < setpoint_c <= self.config.hot_air.max_setpoint_c:
                raise ValueError(f"hot-air set point must be in (0, {self.config.hot_air.max_setpoint_c:g}] C, "
                                 f"got {setpoint_c:g}")
            self.hot_air_setpoint_c = float(setpoint_c)
        self.hot_air_on = bool(on)

    def set_vacuum(self, on: bool) -> None:
        self.vacuum_on = bool(on)
        if not on and self._carried is not None:
            self.components[self._carried].state = "dropped"
            self._carried = None
        if not on:
            self._sealed = None

    def part_detected(self) -> bool:
        """The vacuum sensor: the cup is sealed on a part, or carries one."""
        return self.vacuum_on and (self._sealed is not None or self._carried is not None)

    def carried(self) -> str | None:
        return self._carried

    def step(self, now: float) -> None:
        """Advance the robot, heat and vacuum to station time `now` (seconds)."""
        if self.robot is not None:
            self.robot.step(now)
            self.robot.sim_set_input(self.config.board_input, now >= self.config.board_arrives_s)
        if self._last_step is None:
            self._last_step = now
            return
        dt = now - self._last_step
        self._last_step = now
        if dt <= 0:
            return
        cfg = self.config
        ambient = cfg.hot_air.ambient_c
        target = self.hot_air_setpoint_c if self.hot_air_on else ambient
        self.air_temperature_c = relax(self.air_temperature_c, target, dt, cfg.hot_air.heater_tau_s)
        nozzle = self.nozzle_position()
        for comp in self.components.values():
            if comp.state != "on_board":
                comp.joints.step(ambient, dt, cfg.solder)
                continue
            drive = ambient
            if self.hot_air_on:
                eff = jet_efficiency(cfg.hot_air, float(nozzle[2] - comp.top_z_mm),
                                     math.hypot(nozzle[0] - comp.x_mm, nozzle[1] - comp.y_mm))
                drive = ambient + eff * (self.air_temperature_c - ambient)
            comp.joints.step(drive, dt, cfg.solder)
        self._update_vacuum(nozzle)

    def _near(self, comp: ComponentState, nozzle: np.ndarray) -> bool:
        gap = float(nozzle[2] - comp.top_z_mm)
        return (-0.5 <= gap <= self.config.grip_gap_mm
                and math.hypot(nozzle[0] - comp.x_mm, nozzle[1] - comp.y_mm) <= self.config.grip_radius_mm)

    def _update_vacuum(self, nozzle: np.ndarray) -> None:
        if not self.vacuum_on or self._carried is not None:
            return
        if self._sealed is None:
            for comp in self.components.values():
                if comp.state == "on_board" and self._near(comp, nozzle):
                    self._sealed = comp.ref
                    break
            return
        comp = self.components[self._sealed]
        if self._near(comp, nozzle):
            return
        # The nozzle moved off the part: it comes along only if its joints are molten.
        if comp.joints.molten(self.config.solder) and nozzle[2] > comp.top_z_mm:
            comp.state = "lifted"
            self._carried = comp.ref
            self.texture.remove_component(comp.ref)
            if self.independent is not None:
                self.independent.remove_component(comp.ref)
        self._sealed = None

    def device(self, ctx: BuildContext) -> Device:
        return simulate(self, ctx)

    # -- stand-ins (devices.kinds) ----------------------------------------------------------------
    def simulate_scara(self, ctx: BuildContext) -> Device:
        """The stepped SCARA simulator, read from the robot's table (its kinematics), stepped by the
        world and carrying the camera and nozzle; its input `board_input` reads true once the board is
        on the fixture."""
        if self.robot is None:
            robot = SimulatedScara.from_context(ctx)
            if robot.signals().get(self.config.board_input) != "in":
                inputs = ", ".join(k for k, v in robot.signals().items() if v == "in")
                raise DeviceFault(ctx.role, f"[sim] board_input = {self.config.board_input!r} is not an input "
                                            f"of the SCARA controller (inputs: {inputs})", code="config")
            self.robot = robot
            self.attach_pose_source(robot.tcp_pose)
        else:
            ctx.params.mark_read(*ctx.params.keys())
        return self.robot

    def simulate_camera(self, ctx: BuildContext) -> Device:
        from worlds.pcb.devices import SimPcbCamera

        ctx.params.mark_read(*ctx.params.keys())    # the real device's settings do not apply here
        return SimPcbCamera(ctx.role, self)

    def simulate_named_io(self, ctx: BuildContext) -> Device:
        """The tool's I/O as the world drives it: hot air, lasers, the vacuum valve and its sensor."""
        from worlds.pcb.devices import SimPcbToolIO

        ctx.params.mark_read(*ctx.params.keys())
        return SimPcbToolIO(ctx.role, self)

    def simulate_vacuum(self, ctx: BuildContext) -> Device:
        from worlds.pcb.devices import SimPcbVacuum

        ctx.params.mark_read(*ctx.params.keys())
        return SimPcbVacuum(ctx.role, self)

    def summary(self) -> dict[str, Any]:
        bx, by, ba = self.board_pose
        ox, oy = self.config.board_origin_mm
        return {
            "image_model": self.config.image_model,
            "board_offset_mm": [bx - ox, by - oy],
            "board_yaw_error_deg": math.degrees(ba) - self.config.board_yaw_deg,
            "components": {
                ref: {"x_mm": c.x_mm, "y_mm": c.y_mm, "state": c.state,
                      "peak_c": round(c.joints.peak_c, 1), "overheat_s": round(c.joints.overheat_s, 2)}
                for ref, c in self.components.items()
            },
        }

    def score_records(self, parts: list[dict[str, Any]]) -> dict[str, Any]:
        """Grade the station's part records (one per component) against this world's truth
        (`worlds.pcb.score`): ``cell run --sim`` adds it to the run's summary."""
        from worlds.pcb.score import score_repair_records

        return score_repair_records(self, parts)


def build_world(ctx: WorldContext) -> PcbWorld:
    """The ``[sim] world = "pcb"`` factory: ``board = "FILE.csv"`` (default: the demo board) and the
    `PcbWorldConfig` keys."""
    from worlds.pcb.demo import demo_board

    board = ctx.params.get_path("board", None, base=ctx.station_dir)
    layout = load_board_file(board) if board is not None else demo_board()
    config = PcbWorldConfig.from_params(ctx.params)
    ctx.params.finish()
    return PcbWorld(layout, config, rng=np.random.default_rng(ctx.seed), clock=ctx.clock)
