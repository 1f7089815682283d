"""The simulated PCB world: hot air and vacuum (a part comes off only when its joints are molten),
the thermal model, the camera view, and determinism."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from algo.geometry import Pose
from algo.vision import ibvs, smd
from cell.clock import SimClock
from devices.params import ConfigError, TomlSource
from worlds.pcb.demo import demo_board
from worlds.pcb.thermal import HotAirSpec, JointState, SolderSpec, jet_efficiency, relax
from worlds.pcb.world import PcbWorld, PcbWorldConfig


def _run(world: PcbWorld, clock: SimClock, seconds: float) -> None:
    for _ in range(round(seconds / clock.step_s)):
        world.step(clock.advance())


def _over(world: PcbWorld, ref: str, gap_mm: float, dx: float = 0.0) -> Pose:
    c = world.components[ref]
    return Pose(c.x_mm + dx, c.y_mm, c.top_z_mm + gap_mm)


@pytest.fixture
def cell() -> tuple[PcbWorld, SimClock]:
    clock = SimClock(step_s=0.1)
    world = PcbWorld(demo_board(), rng=np.random.default_rng(21), clock=clock)
    world.step(clock.now())
    return world, clock


def test_relax_is_exact_for_any_step() -> None:
    one = relax(25.0, 350.0, 3.0, 7.0)
    two = relax(relax(25.0, 350.0, 1.0, 7.0), 350.0, 2.0, 7.0)
    assert one == pytest.approx(two, rel=1e-12)
    assert one == pytest.approx(350.0 + (25.0 - 350.0) * math.exp(-3.0 / 7.0))
    assert relax(100.0, 25.0, 0.0, 5.0) == 100.0


def test_jet_reaches_less_with_distance() -> None:
    spec = HotAirSpec()
    assert jet_efficiency(spec, 0.0, 0.0) == 1.0
    assert jet_efficiency(spec, spec.standoff_ref_mm, 0.0) == pytest.approx(0.5)
    assert jet_efficiency(spec, 3.0, 10.0) < 0.2 * jet_efficiency(spec, 3.0, 0.0)


def test_joint_tracks_peak_and_overheat() -> None:
    j = JointState(tau_s=2.0, temperature_c=25.0)
    solder = SolderSpec()
    for _ in range(100):
        j.step(400.0, 0.1, solder)
    assert j.molten(solder) and j.peak_c > solder.damage_c and j.overheat_s > 0.0


def test_component_comes_off_only_after_enough_heat(cell: tuple[PcbWorld, SimClock]) -> None:
    world, clock = cell
    ref = "U2"
    comp = world.components[ref]
    world.set_tool_pose(_over(world, ref, 1.0))
    world.set_vacuum(True)
    world.set_hot_air(True, 380.0)
    _run(world, clock, 1.0)
    assert world.part_detected()                 # the cup has sealed on the part
    assert not comp.joints.molten(world.config.solder)
    # Lift too early: the joints hold, the seal breaks, the part stays.
    world.set_tool_pose(_over(world, ref, 15.0))
    _run(world, clock, 0.2)
    assert comp.state == "on_board" and not world.part_detected() and world.carried() is None
    # Back down, heat until the solder melts (about tau * ln((T_drive - T0) / (T_drive - T_melt))).
    world.set_tool_pose(_over(world, ref, 1.0))
    t_molten = None
    for i in range(600):
        world.step(clock.advance())
        if comp.joints.molten(world.config.solder):
            t_molten = i * clock.step_s
            break
    assert t_molten is not None and t_molten > 2.0
    _run(world, clock, 3.0)                       # dwell past the melt, as a reflow profile does
    assert comp.state == "on_board"               # molten alone does not move it
    world.set_tool_pose(_over(world, ref, 15.0))
    _run(world, clock, 0.2)
    assert comp.state == "lifted" and world.carried() == ref and world.part_detected()
    world.set_hot_air(False)
    world.set_vacuum(False)
    assert comp.state == "dropped" and world.carried() is None and not world.part_detected()


def test_removed_component_is_gone_from_the_camera_view(cell: tuple[PcbWorld, SimClock]) -> None:
    world, clock = cell
    ref = "Q1"
    cam = world.config.camera
    k = ibvs.CameraIntrinsics.from_diagonal_fov(cam.width, cam.height, cam.dfov_deg)
    comp = world.layout.get(ref)
    x, y = world.sim_component_xy(ref)
    view = Pose(x, y, 250.0)
    f = k.fx / 250.0
    size = (comp.size_x_mm * f, comp.size_y_mm * f)
    body = smd.locate_smd_body(world.render(view), k.principal, size, 5 * f)
    assert math.dist(body.xy, k.principal) < 0.5
    world.set_tool_pose(_over(world, ref, 1.0))
    world.set_vacuum(True)
    world.set_hot_air(True, 400.0)
    _run(world, clock, 25.0)
    world.set_tool_pose(_over(world, ref, 20.0))
    _run(world, clock, 0.2)
    assert world.components[ref].state == "lifted"
    with pytest.raises(smd.SmdNotFound, match="no component body"):
        smd.locate_smd_body(world.render(view), k.principal, size, 5 * f)


def test_no_vacuum_no_lift_and_off_axis_heat_is_weak(cell: tuple[PcbWorld, SimClock]) -> None:
    world, clock = cell
    world.set_tool_pose(_over(world, "U1", 2.0))
    world.set_hot_air(True, 400.0)
    _run(world, clock, 60.0)
    assert world.components["U1"].joints.molten(world.config.solder)
    # U2 is 25 mm away: warm, not molten.
    assert world.components["U2"].joints.temperature_c < world.config.solder.melt_c
    world.set_tool_pose(_over(world, "U1", 30.0))
    _run(world, clock, 0.5)
    assert world.components["U1"].state == "on_board"
    # Hot air off: the joints cool with the same time constant.
    world.set_hot_air(False)
    before = world.components["U1"].joints.temperature_c
    _run(world, clock, 10.0)
    assert world.components["U1"].joints.temperature_c < before - 50.0


def test_vacuum_does_not_seal_off_centre_or_too_high(cell: tuple[PcbWorld, SimClock]) -> None:
    world, clock = cell
    world.set_vacuum(True)
    world.set_tool_pose(_over(world, "U2", 1.0, dx=3.0))
    _run(world, clock, 0.2)
    assert not world.part_detected()
    world.set_tool_pose(_over(world, "U2", 5.0))
    _run(world, clock, 0.2)
    assert not world.part_detected()


def test_hot_air_set_point_is_checked(cell: tuple[PcbWorld, SimClock]) -> None:
    world, _ = cell
    with pytest.raises(ValueError, match="set point"):
        world.set_hot_air(True, 900.0)


def test_same_seed_same_world_other_seed_other_placement() -> None:
    a = PcbWorld(demo_board(), rng=np.random.default_rng(5), clock=SimClock())
    b = PcbWorld(demo_board(), rng=np.random.default_rng(5), clock=SimClock())
    c = PcbWorld(demo_board(), rng=np.random.default_rng(6), clock=SimClock())
    pose = Pose(200.0, 215.0, 280.0, 0.0, 0.0, 0.4)
    assert a.board_pose == b.board_pose != c.board_pose
    assert np.array_equal(a.render(pose), b.render(pose))
    offset = a.summary()["board_offset_mm"]
    assert 0.0 < max(abs(v) for v in offset) <= a.config.placement_error_mm


def test_view_scales_with_depth_and_turns_with_yaw(shared_world: PcbWorld) -> None:
    cam = shared_world.config.camera
    x, y = shared_world.sim_component_xy("U1")
    p = np.array([[x + 5.0, y, 0.0]])
    near = cam.project(Pose(x, y, 200.0), p)[0] - cam.principal_px
    far = cam.project(Pose(x, y, 400.0), p)[0] - cam.principal_px
    assert near == pytest.approx(2.0 * far)
    assert near[0] == pytest.approx(cam.focal_px * 5.0 / 200.0)
    turned = cam.project(Pose(x, y, 200.0, 0.0, 0.0, math.pi / 2), p)[0] - cam.principal_px
    assert turned == pytest.approx([0.0, near[0]], abs=1e-9)


def test_world_config_from_toml_rejects_unknown_keys() -> None:
    src = TomlSource.from_text('board_z_mm = 12.0\n[lasers]\ntilt_deg = 75\n', "st.toml")
    cfg = PcbWorldConfig.from_params(src.params())
    assert cfg.board_z_mm == 12.0 and cfg.lasers.tilt_deg == 75.0
    src = TomlSource.from_text('[lasers]\ntilt_degs = 75\n', "st.toml")
    with pytest.raises(ConfigError, match=r"st.toml:2: error: lasers.tilt_degs: unknown key"):
        PcbWorldConfig.from_params(src.params())


def test_depth_truth_and_nominal_positions(new_world: Callable[..., PcbWorld]) -> None:
    world = new_world(8)
    assert world.camera_depth_mm(Pose(0.0, 0.0, 260.0)) == pytest.approx(260.0)
    nx, ny = world.nominal_component_xy("U1")
    tx, ty = world.sim_component_xy("U1")
    assert 0.5 < math.hypot(nx - tx, ny - ty) < 8.0


def test_simulated_devices_implement_the_interfaces(cell: tuple[PcbWorld, SimClock]) -> None:
    from devices.interfaces import Camera, DigitalIO, VacuumGripper
    from worlds.pcb.devices import SimPcbCamera, SimPcbToolIO, SimPcbVacuum

    world, clock = cell
    camera, io, vacuum = SimPcbCamera("flange_camera", world), SimPcbToolIO("tool_io", world), \
        SimPcbVacuum("vacuum", world)
    assert isinstance(camera, Camera) and isinstance(io, DigitalIO) and isinstance(vacuum, VacuumGripper)
    assert camera.grab().error is not None and camera.fault() is not None     # not connected yet
    for dev in (camera, io, vacuum):
        dev.connect(1.0)
        assert dev.fault() is None
    frame = camera.grab().result
    assert frame.image.shape == (720, 1280, 3) and frame.seq == 1 and frame.timestamp == clock.now()
    assert io.write("hot_air", True).success and world.hot_air_on and io.read("hot_air")
    assert io.write("lasers", False).success and not world.lasers_on
    status = io.write("coolant", True)
    assert status.done and status.error is not None and status.error.code == "unknown_signal"
    with pytest.raises(KeyError):
        io.read("coolant")
    world.set_tool_pose(_over(world, "U3", 1.0))
    assert vacuum.set_vacuum(True).success and vacuum.vacuum_commanded()
    _run(world, clock, 0.2)
    assert vacuum.part_detected()
    for dev in (camera, io, vacuum):
        dev.close()


def test_world_factory_reads_the_board_file_and_builds_devices(tmp_path: Path) -> None:
    from devices.factory import BuildContext, WorldContext
    from worlds.pcb.devices import SimPcbCamera, SimPcbToolIO, SimPcbVacuum
    from worlds.pcb.world import build_world

    folder = tmp_path
    (folder / "board.csv").write_text("ref,x_mm,y_mm,size_x_mm,size_y_mm,package\nU9,20,15,4.9,3.9,SOIC-8\n")
    src = TomlSource.from_text('board = "board.csv"\nplacement_error_mm = 2.0\n', folder / "st.toml")
    world = build_world(WorldContext(src.params(), SimClock(), 4, folder))
    assert [c.ref for c in world.layout] == ["U9"] and world.config.placement_error_mm == 2.0
    empty = TomlSource.from_text("", folder / "st.toml").params()

    def ctx(role: str, kind: str) -> BuildContext:
        return BuildContext(role, kind, empty, world.clock, folder, world)

    # Each stand-in by the kind the station names (devices.kinds), whatever its role is called.
    assert isinstance(world.device(ctx("flange_camera", "opencv")), SimPcbCamera)
    assert isinstance(world.device(ctx("tool_io", "io_names")), SimPcbToolIO)
    assert isinstance(world.device(ctx("cup", "io_vacuum")), SimPcbVacuum)
    with pytest.raises(ValueError, match="the PCB repair cell has no 'ur_rtde' device \\(it simulates clearcore, "):
        world.device(ctx("robot", "ur_rtde"))
    bad = TomlSource.from_text('board = "board.csv"\nboard_sise = 1\n', folder / "st.toml")
    with pytest.raises(ConfigError, match="board_sise: unknown key"):
        build_world(WorldContext(bad.params(), SimClock(), 4, folder))
