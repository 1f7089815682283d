"""The device registry: every kind says how to build its real device and how a world simulates it."""

from __future__ import annotations

import logging
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from cell.clock import SimClock
from devices.factory import BuildContext, WorldContext
from devices.kinds import GROUP, DeviceKind, kind_named, simulate, simulated_kinds
from devices.params import ConfigError, TomlSource
from devices.ur.sim import SimUR5
from devices.vacuum.sim import SimVacuumGripper
from worlds.basic.world import BasicCellWorld
from worlds.line.world import RobotOnWires, ZoneLineWorld

LINE = Path(__file__).resolve().parents[2] / "trees" / "line.toml"


def basic_world(tmp_path: Path) -> BasicCellWorld:
    params = TomlSource.from_text("[sim]\n", tmp_path / "station.toml").params().table("sim")
    return BasicCellWorld(WorldContext(params=params, clock=SimClock(0.02), seed=3, station_dir=tmp_path))


def context(tmp_path: Path, world: object, devices: str, role: str) -> BuildContext:
    source = TomlSource.from_text(f"[devices]\n{devices}\n", tmp_path / "station.toml")
    table = source.params().table("devices").table(role)
    kind = table.get_str("kind")
    params = source.params().table("devices").table(role)
    params.mark_read("kind")
    built: dict[str, object] = {}

    def lookup(other: str) -> object:
        if other not in built:
            built[other] = simulate(world, context(tmp_path, world, devices, other))
        return built[other]

    return BuildContext(role, kind, params, SimClock(0.02), tmp_path, world, lookup)  # type: ignore[arg-type]


def test_every_registered_kind_is_a_device_kind_with_a_real_build_or_a_stand_in() -> None:
    names = sorted(ep.name for ep in entry_points(group=GROUP))
    assert {"ur_rtde", "io_vacuum", "opencv", "clearcore", "amr", "parallel_arm"} <= set(names)
    for name in names:
        kind = kind_named(name)
        assert isinstance(kind, DeviceKind) and kind.name == name
        assert kind.build is not None or kind.simulated_as is not None, name


def test_a_world_builds_the_stand_in_a_kind_names(tmp_path: Path) -> None:
    world = basic_world(tmp_path)
    devices = 'robot = { kind = "ur_rtde", host = "192.168.1.10" }\ncup = { kind = "io_vacuum", io = "robot" }'
    cup = simulate(world, context(tmp_path, world, devices, "cup"))
    assert isinstance(cup, SimVacuumGripper) and isinstance(world.robot, SimUR5)
    assert cup is world.gripper


def test_a_new_kind_simulates_as_a_ur5_in_a_world_that_never_heard_of_it(tmp_path: Path) -> None:
    # A second UR-compatible robot: its own adapter, and the UR5 stand-in every world with a UR5 offers.
    other_arm = DeviceKind("other_arm", build=None, simulated_as="simulate_ur5")
    world = basic_world(tmp_path)
    robot = other_arm.simulate(context(tmp_path, world, 'robot = { kind = "other_arm" }', "robot"), world)
    assert isinstance(robot, SimUR5) and robot is world.robot


def test_a_world_without_the_stand_in_says_which_kinds_it_simulates(tmp_path: Path) -> None:
    world = basic_world(tmp_path)
    with pytest.raises(ValueError) as info:
        simulate(world, context(tmp_path, world, 'eye = { kind = "opencv", index = 0 }', "eye"))
    assert str(info.value) == "the basic simulated cell has no 'opencv' device (it simulates io_vacuum, ur_rtde, vacuum_cup)"
    assert simulated_kinds(world) == ["io_vacuum", "ur_rtde", "vacuum_cup"]


def test_a_simulated_only_kind_without_sim_says_to_run_with_sim(tmp_path: Path) -> None:
    ctx = context(tmp_path, None, '\nrobot = { kind = "amr" }', "robot")
    amr = kind_named("amr")
    assert amr is not None
    with pytest.raises(ConfigError) as info:
        amr(ctx)
    assert info.value.format() == (f"{tmp_path / 'station.toml'}:3: error: devices.robot.kind: kind 'amr' has no "
                                   "real adapter yet: run the station with --sim")


def test_the_old_spelling_builds_the_same_device_with_one_deprecation_line(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    world = basic_world(tmp_path)
    devices = 'robot = { kind = "sim", model = "ur5" }'
    with caplog.at_level(logging.WARNING, logger="cell.devices"):
        first = simulate(world, context(tmp_path, world, devices, "robot"))
        again = simulate(world, context(tmp_path, world, devices, "robot"))
    assert isinstance(first, SimUR5) and again is first
    assert [r.getMessage() for r in caplog.records] == [
        f'{tmp_path / "station.toml"}:2: deprecated: devices.robot.kind: kind = "sim", model = "ur5" is the old '
        'spelling: write kind = "ur_rtde" (under --sim every device is simulated)']


def test_an_old_simulator_kind_says_what_to_write_instead(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    scara_sim = kind_named("scara_sim")
    assert scara_sim is not None and scara_sim.simulated_as == "simulate_scara"
    with caplog.at_level(logging.WARNING, logger="cell.devices"):
        scara_sim(context(tmp_path, None, 'robot = { kind = "scara_sim" }', "robot"))
    assert [r.getMessage() for r in caplog.records] == [
        f"{tmp_path / 'station.toml'}:2: deprecated: devices.robot.kind: 'scara_sim' is an old kind: write "
        'kind = "clearcore" and run with --sim']


def test_the_ur5_on_the_line_wiring_answers_its_wired_inputs_hooks(tmp_path: Path) -> None:
    params = TomlSource(LINE).params().table("sim")
    params.mark_read("world", "seed")          # the line's keys, not the world's
    line = ZoneLineWorld(WorldContext(params=params, clock=SimClock(0.02), seed=1, station_dir=LINE.parent))
    view = line.station_world("ur5_b")          # a second UR5 station (the line's own is its QC station)
    robot = view.device(context(tmp_path, view, 'robot = { kind = "ur_rtde" }', "robot"))
    assert isinstance(robot, RobotOnWires)
    hooks = {n for n in dir(robot) if n.startswith("sim_")}
    assert {"sim_drop", "sim_stick", "sim_bounce", "sim_restore", "sim_protective_stop", "sim_link_lost"} <= hooks
    robot.connect(1.0)
    robot.sim_stick("digital_in5", True)
    line.wiring.step(0.02)
    assert robot.read("digital_in5") and robot.io.sim_faults() == {"digital_in5": "stick"}
    robot.sim_drop("digital_in5")
    line.wiring.step(0.04)
    assert not robot.read("digital_in5")
    robot.sim_set_input("tool_in0", True)           # the UR5's own tool input stays the robot's
    assert robot.read("tool_in0") and robot.robot.read("tool_in0")
    robot.sim_link_lost()                           # the RTDE link (the robot's), not the wiring's
    assert robot.robot.fault() is not None and robot.io.fault() is None
    with pytest.raises(AttributeError):
        robot.sim_warp()


def test_devices_check_skips_a_simulated_only_kind(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cell.cli.main import main

    (tmp_path / "st.xml").write_text('<root BTCPP_format="4" main_tree_to_execute="Main">'
                                     '<BehaviorTree ID="Main"><AlwaysSuccess/></BehaviorTree></root>\n')
    path = tmp_path / "st.toml"
    path.write_text('[station]\nname = "st"\n\n[devices]\nmover = { kind = "amr" }\n')
    assert main(["devices", "check", str(path), "--timeout", "2"]) == 0
    err = capsys.readouterr().err
    assert 'mover: simulated (kind = "amr"), not checked' in err and "has no real device to check" in err


def test_the_old_spelling_without_a_model_says_what_to_write(tmp_path: Path) -> None:
    world = basic_world(tmp_path)
    with pytest.raises(ConfigError) as info:
        simulate(world, context(tmp_path, world, 'robot = { kind = "sim" }', "robot"))
    assert info.value.message == ('devices.robot.kind: kind = "sim" is the old spelling and names no model: write the '
                                  "device's own kind (ur_rtde, amr, ...) and run with --sim")
