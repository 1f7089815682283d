"""The sorting-line skills one at a time: locate and classify on rendered pairs with known truth, the slave
commands against pymodbus servers on a pty line, marker triangulation on a verged pair."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from sorting_kit import skill_tree, station_config, tick_until_done

from algo.geometry import Pose
from cell.alarms import AlarmLog
from cell.clock import SimClock
from cell.station.config import load_station_config
from cell.tree.node import NodeError
from cell.tree.status import FAILURE, SUCCESS
from devices.modbus.master import BusSettings, SlaveArmBus
from devices.modbus.sim_slaves import SimSlaveLine
from devices.sorting.kinematics import ParallelArmKinematics
from devices.sorting.layout import LineLayout
from skills.sorting.classify import parse_accept
from worlds.imaging.stereo import Optics, PinholeCamera, Scene, SceneMarker, SceneObject, SimStereoCamera, paper_rig
from worlds.sorting.objects import load_kinds

UNITS = {"conveyor_1": 1, "conveyor_2": 2, "conveyor_3": 3}


def _cameras(clock: SimClock, scene: Scene, left: PinholeCamera, right: PinholeCamera, seed: int = 0
             ) -> dict[str, SimStereoCamera]:
    cams = {"left_camera": SimStereoCamera("left_camera", left, lambda: scene, clock, np.random.default_rng(seed)),
            "right_camera": SimStereoCamera("right_camera", right, lambda: scene, clock,
                                            np.random.default_rng(seed + 1))}
    for cam in cams.values():
        cam.connect(1.0)
    return cams


def test_objects_are_located_in_3d_and_classified_as_the_truth() -> None:
    config = station_config()
    layout = LineLayout.from_station_file(config.params, config.directory)
    kinds = {(k.shape, k.size): k for k in load_kinds(layout.catalog_path)}
    placed = [(kinds[("object_3", "large")], 215.0, -45.0, 0.4, 12.0), (kinds[("object_1", "small")], 295.0, 45.0, 2.0, 6.0),
              (kinds[("object_2", "large")], 280.0, -45.0, 1.1, 9.0)]
    scene = Scene([SceneObject(f"o{i}", k.outline_mm, x, y, yaw, top) for i, (k, x, y, yaw, top) in enumerate(placed)])
    clock = SimClock(0.05)
    cams = _cameras(clock, scene, *paper_rig(center_mm=(225.0, 0.0)))
    body = ('<Sequence><LocateObjects3D objects="{objects}" count="{count}"/>'
            '<ClassifyObject objects="{objects}" accept="{accept}" pose="{pick}" shape="{shape}" size="{size}" '
            'type="{type}" conveyor="{conveyor}" height_mm="{height}"/></Sequence>')
    tree = skill_tree(body, cams, config, clock, initial={"accept": "*"})
    bb = tree.blackboard
    assert tick_until_done(tree, clock) is SUCCESS
    assert bb.get("count") == 3
    for seen in bb.get("objects"):
        truth = min(placed, key=lambda p: math.hypot(p[1] - seen.pose.x, p[2] - seen.pose.y))
        assert math.dist((seen.pose.x, seen.pose.y, seen.pose.z), (truth[1], truth[2], truth[4])) < 1.5
    # The nearest object to the robot goes first: object_3 at (215, -45), large, 12 mm high.
    assert (bb.get("shape"), bb.get("size"), bb.get("type"), bb.get("conveyor")) == ("object_3", "large", "L", 3)
    assert bb.get("height") == pytest.approx(12.0, abs=1.5)
    assert bb.get("pick").distance_to(Pose(215.0, -45.0, 12.0)) < 1.5
    # Only conveyors 1 and 2 are free: the nearest object for one of them.
    bb.set("accept", "1;2")
    assert tick_until_done(tree, clock) is SUCCESS
    assert (bb.get("shape"), bb.get("size"), bb.get("conveyor")) == ("object_2", "large", 2)
    # None free: FAILURE, and the reason names what waits.
    bb.set("accept", "")
    assert tick_until_done(tree, clock) is FAILURE
    node = tree.find("ClassifyObject")
    assert "no object for a free conveyor" in node.failure_reason and "object_3" in node.failure_reason


def test_accept_lists_conveyors_any_or_none() -> None:
    assert parse_accept("1;3;") == {1, 3} and parse_accept("*") is None and parse_accept("") == set()
    with pytest.raises(ValueError):
        parse_accept("one")


@pytest.fixture
def line_bus() -> Iterator[tuple[SimClock, SimSlaveLine, SlaveArmBus]]:
    clock = SimClock(0.05)
    with SimSlaveLine(clock, units=(1, 2, 3)) as line:
        bus = SlaveArmBus("slave_bus", BusSettings(port=line.master_port, timeout_s=0.5, retries=1,
                                                   poll_interval_s=0.005), UNITS, clock)
        bus.connect(3.0)
        try:
            yield clock, line, bus
        finally:
            bus.close()


def _wall_tick() -> None:
    time.sleep(0.002)   # the bus works in wall time on its own thread


def test_tell_slave_sends_the_joint_angles_of_a_named_pose_and_the_type(
        line_bus: tuple[SimClock, SimSlaveLine, SlaveArmBus]) -> None:
    clock, line, bus = line_bus
    config = station_config()
    layout = LineLayout.from_station_file(config.params, config.directory)
    # Station time runs far ahead of the wire here (no world keeps them in step): a long skill timeout.
    tree = skill_tree('<TellSlave slave="conveyor_3" pose="pick" dz_mm="12.5" type="L" sent_deg="{sent}" '
                      'timeout_ms="600000"/>',
                      {"slave_bus": bus}, config, clock)
    assert tick_until_done(tree, clock, _wall_tick) is SUCCESS
    expected = [math.degrees(q) for q in ParallelArmKinematics(layout.arm).inverse(
        layout.slave_pose("pick").moved(dz=12.5))]
    assert tree.blackboard.get("sent") == pytest.approx(expected)
    arm = line.arms[3]
    # The controller got the angles at the wire's resolution (1/100 deg) and the type character.
    assert arm.target() == pytest.approx(expected, abs=0.005)
    assert arm.type_code() == "L"
    assert [c.kind for c in arm.commands()] == ["angles", "type"]


def test_a_silent_slave_fails_tell_slave_with_an_alarm_naming_unit_and_function(
        line_bus: tuple[SimClock, SimSlaveLine, SlaveArmBus]) -> None:
    clock, line, bus = line_bus
    line.sim_silence(1)
    alarms = AlarmLog(clock.now)
    # A long skill timeout, so it is the bus's own bounded retries that end the wait.
    tree = skill_tree('<TellSlave slave="conveyor_1" pose="ready" timeout_ms="600000"/>', {"slave_bus": bus},
                      station_config(), clock, alarms=alarms)
    assert tick_until_done(tree, clock, _wall_tick) is FAILURE
    (alarm,) = alarms.active()
    assert alarm.source == "slave_bus.conveyor_1" and alarm.alarm_class == "hold"
    assert "unit 1 FC16" in alarm.reason


def test_waiting_for_an_object_that_never_comes_is_bounded(line_bus: tuple[SimClock, SimSlaveLine, SlaveArmBus]
                                                           ) -> None:
    clock, line, bus = line_bus
    alarms = AlarmLog(clock.now)
    tree = skill_tree('<WaitSlaveObject slave="conveyor_2" timeout_ms="500"/>', {"slave_bus": bus},
                      station_config(), clock, alarms=alarms)
    assert tick_until_done(tree, clock, _wall_tick) is FAILURE
    assert clock.now() >= 0.5
    (alarm,) = alarms.active()
    assert alarm.code == "timeout" and "unit 2" in alarm.reason and "proximity sensor" in alarm.reason
    # And it passes once the sensor sees one.
    line.arms[2].sim_set_proximity(True)
    tree = skill_tree('<WaitSlaveObject slave="conveyor_2" timeout_ms="600000"/>', {"slave_bus": bus},
                      station_config(), clock, alarms=alarms)
    assert tick_until_done(tree, clock, _wall_tick) is SUCCESS


def test_an_unbounded_wait_on_a_slave_is_refused_at_setup(line_bus: tuple[SimClock, SimSlaveLine, SlaveArmBus]
                                                          ) -> None:
    clock, _, bus = line_bus
    with pytest.raises(NodeError, match="timeout_ms must be positive"):
        skill_tree('<WaitSlaveDone slave="conveyor_1" timeout_ms="0"/>', {"slave_bus": bus}, station_config(), clock)
    with pytest.raises(NodeError, match="no unit 'conveyor_9'"):
        skill_tree('<WaitSlaveDone slave="conveyor_9"/>', {"slave_bus": bus}, station_config(), clock)


def _marker_station(tmp_path: Path, vision: str) -> object:
    (tmp_path / "m.xml").write_text('<root BTCPP_format="4"><BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree></root>')
    (tmp_path / "m.toml").write_text(vision)
    return load_station_config(tmp_path / "m.toml")


def _rows(m: np.ndarray) -> str:
    return "[" + ", ".join("[" + ", ".join(f"{v:.10g}" for v in row) + "]" for row in m) + "]"


def test_a_marker_is_triangulated_from_a_verged_pair(tmp_path: Path) -> None:
    # Two cameras 300 mm apart, both aimed at the work area: not parallel, not rectified (paper 003).
    left = PinholeCamera.look_at((-150.0, -200.0, 450.0), (0.0, 0.0, 50.0), (0.0, 1.0, 0.0), 800.0)
    right = PinholeCamera.look_at((150.0, -220.0, 430.0), (10.0, 0.0, 40.0), (0.0, 1.0, 0.0), 760.0)
    station = _marker_station(tmp_path, f"[vision.markers]\nleft_projection = {_rows(left.projection())}\n"
                                        f"right_projection = {_rows(right.projection())}\n")
    truth = (22.0, -14.0, 63.0)
    scene = Scene(markers=[SceneMarker("green", truth), SceneMarker("red", (-60.0, 40.0, 30.0))])
    clock = SimClock(0.05)
    tree = skill_tree('<LocateMarker3D colour="green" position="{p}" reprojection_px="{err}"/>',
                      _cameras(clock, scene, left, right), station, clock)
    assert tick_until_done(tree, clock) is SUCCESS
    assert tree.blackboard.get("p").distance_to(Pose(*truth)) < 1.0
    assert tree.blackboard.get("err") < 1.0
    # A colour that is not there: FAILURE with the reason.
    tree = skill_tree('<LocateMarker3D colour="blue" position="{p}"/>', _cameras(clock, scene, left, right),
                      station, clock)
    assert tick_until_done(tree, clock) is FAILURE
    assert "no blue marker" in tree.find("LocateMarker3D").failure_reason


def test_a_marker_is_triangulated_with_the_sorting_lines_parallel_rig(tmp_path: Path) -> None:
    left, right = paper_rig(center_mm=(225.0, 0.0))
    config = station_config()            # no [vision.markers]: the projections come from [vision.stereo]
    truth = (260.0, 30.0, 20.0)
    scene = Scene(markers=[SceneMarker("red", truth, radius_mm=5.0)])
    clock = SimClock(0.05)
    cams = _cameras(clock, scene, left, right)
    for cam in cams.values():
        cam.optics = Optics(noise_sd=1.0)
    tree = skill_tree('<LocateMarker3D colour="red" position="{p}"/>', cams, config, clock)
    assert tick_until_done(tree, clock) is SUCCESS
    assert tree.blackboard.get("p").distance_to(Pose(*truth)) < 1.0
