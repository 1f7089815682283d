"""The simulated QC cell's pieces: the parts the feeder makes and their truth, the vacuum cup's seal,
the bookkeeping check, the shipped calibration against the simulated camera, and the reach of every
pose the station uses."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.calibration.files import load_homography
from algo.geometry import Pose
from catalog.grip import default_grip, seal_clearance
from catalog.parts import Catalog
from cell.station.config import shipped_trees_dir
from cell.station.runtime import Station, StationOptions
from worlds.imaging.render import PlacedPart
from worlds.qc.parts import DEFECTS, GripRule, PartMaker, judge_truth
from worlds.qc.places import FEEDER, GRIPPER, Places, SimPart
from worlds.qc.world import QCCellWorld

CATALOG = Catalog.load(shipped_trees_dir() / "qc_parts.toml")
GRIP = GripRule(cup_diameter_mm=10.0, margin_mm=1.5)
MAKER = PartMaker(CATALOG, GRIP, guard_mm=0.2)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(sorted(CATALOG)),
       defect=st.sampled_from([None, *DEFECTS]))
def test_every_made_part_has_a_clear_truth_and_can_still_be_gripped(seed: int, name: str, defect: str | None) -> None:
    made = MAKER.make(np.random.default_rng(seed), name, defect)
    spec = CATALOG[name]
    assert made.truth_reasons == judge_truth(made.geometry, None if made.made_as is None else spec)
    if defect is None:
        assert made.good and made.defect is None
        # Inside every tolerance by the guard band.
        w, h = made.geometry.extents()
        assert abs(w - spec.width_mm) <= spec.tolerance_mm - 0.2 + 1e-9
        assert abs(h - spec.height_mm) <= spec.tolerance_mm - 0.2 + 1e-9
    else:
        assert not made.good and made.defect in DEFECTS
    if made.made_as is not None:
        grip = default_grip(spec, 10.0, 1.5)
        assert grip is not None and seal_clearance(made.geometry, grip) >= 5.0


def test_the_truth_names_each_defect_with_the_vision_s_reason() -> None:
    rng = np.random.default_rng(1)
    expected = {"hole_missing": {"hole_missing"}, "hole_extra": {"hole_extra"},
                "hole_diameter": {"hole_diameter_out_of_tolerance"}, "unknown_shape": {"unknown_shape"}}
    for defect, reasons in expected.items():
        made = MAKER.make(rng, "plate", defect)
        assert made.defect == defect and set(made.truth_reasons) == reasons
    made = MAKER.make(rng, "disc", "dimension")
    assert set(made.truth_reasons) == {"width_out_of_tolerance", "height_out_of_tolerance"}
    # A part without holes cannot lose one: the maker gives it another defect instead.
    bare = Catalog.from_text("[parts.square]\noutline_mm = [[0, 0], [50, 0], [50, 50], [0, 50]]\ntolerance_mm = 0.5\n")
    made = PartMaker(bare, GRIP).make(rng, "square", "hole_missing")
    assert made.defect != "hole_missing" and not made.good


@pytest.fixture
def world() -> QCCellWorld:
    station = Station.open("qc_station", options=StationOptions(sim=True, seed=1))
    assert isinstance(station.world, QCCellWorld)
    return station.world


def _lying(world: QCCellWorld, name: str) -> SimPart:
    geometry = CATALOG[name].nominal
    part = SimPart("T1", geometry, None, FEEDER, PlacedPart.centred(geometry, 430.0, -330.0, 0.0), 3.0)
    world.places.add(part, 0.0)
    return part


def _down(x: float, y: float, z: float) -> Pose:
    return Pose(x, y, z, math.pi, 0.0, 0.0)


def test_the_cup_seals_only_on_material_at_the_part_s_top(world: QCCellWorld) -> None:
    part = _lying(world, "bracket")        # centroid at (430, -330), its 6 mm hole 15 mm along +x
    assert world._seal(_down(445.0, -330.0, 3.0)) is None          # over the 6 mm hole
    assert world._seal(_down(430.0, -300.0, 3.0)) is None          # beyond the edge (40 mm wide part)
    assert world._seal(_down(430.0, -330.0, 8.0)) is None          # 5 mm above the top face
    assert world._seal(Pose(430.0, -330.0, 3.0, 0.3, 0.0, 0.0)) is None   # the tool tilted
    assert world._seal(_down(430.0, -330.0, 3.0)) == "T1"
    assert part.place == GRIPPER and part.held is not None
    # Sealed behind the cup's back (the cup device itself was not asked): the check notices.
    assert world.check() == ["the vacuum cup holds nothing but the gripper place has T1"]


def test_the_bookkeeping_check_finds_a_part_in_two_places_or_nowhere() -> None:
    places = Places(slots=2)
    geometry = CATALOG["disc"].nominal
    a = SimPart("A", geometry, None, FEEDER, None)
    b = SimPart("B", geometry, None, "storage:1", None)
    places.add(a, 0.0)
    places.add(b, 0.0)
    assert places.check() == []
    places.slots[0].append(a)                           # a part in two places
    places.slots[1].remove(b)                           # a part nowhere
    problems = places.check()
    assert any("A is in two places" in p for p in problems)
    assert any("B is nowhere" in p for p in problems)


def test_the_shipped_flange_calibration_matches_the_simulated_camera_at_the_photo_pose(world: QCCellWorld) -> None:
    robot = world.robot
    assert robot is not None
    photo = Pose.parse(Station.open("qc_station", options=StationOptions(sim=True)).config.table("poses").raw("photo"))
    robot.sim_set_joints(robot.kinematics.inverse(photo, robot.joint_positions()).tolist())
    view, _ = world.cameras["flange_camera"].scene()
    cal, _ = load_homography(shipped_trees_dir() / "qc_calibration" / "flange_plane.json")
    corners = np.array([[0.0, 0.0], [1279.0, 0.0], [0.0, 719.0], [1279.0, 719.0], [640.0, 360.0]])
    assert np.abs(cal.image_to_robot(corners) - view.to_table(corners)).max() < 0.01


def test_every_target_of_the_station_is_reachable_on_the_paths_it_uses(world: QCCellWorld) -> None:
    from skills.quality.storage import STORAGE
    from skills.targets import StationTargets

    station = Station.open("qc_station", options=StationOptions(sim=True))
    targets = StationTargets.from_tables(station.config.tables)
    storage = station.config.tables.get(STORAGE)
    robot = world.robot
    assert robot is not None
    k = robot.kinematics
    ready = targets.joints["ready"]
    for name, q in targets.joints.items():
        assert k.joints_error(q) is None, name
    photo = targets.poses["photo"]
    assert k.linear_path_error(ready, photo) is None
    q_photo = k.inverse(photo, ready)
    # Pick: from the photo pose down to any place of the picking zone, at any turn of the tool.
    for dx in (-25.0, 25.0):
        for dy in (-70.0, 70.0):
            for yaw in np.linspace(-math.pi, math.pi, 9):
                c, s = math.cos(yaw), math.sin(yaw)
                r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
                from algo.geometry import matrix_to_rotvec

                pick = Pose(430.0 + dx, -330.0 + dy, 3.0, *matrix_to_rotvec(r))
                above = pick.moved(dz=60.0)
                assert k.linear_path_error(q_photo, above) is None
                assert k.linear_path_error(k.inverse(above, q_photo), pick) is None
                assert targets.workspace is not None and targets.workspace.violation(pick) is None
    # Place: from the via position down into every slot and over the bin, and back up.
    for slot in range(storage.slots):
        pose = storage.slot_pose(slot)
        q_via = targets.joints["over_storage"]
        above = pose.moved(dz=50.0)
        assert k.linear_path_error(q_via, above) is None, slot
        assert k.linear_path_error(k.inverse(above, q_via), pose) is None, slot
        assert targets.workspace is not None and targets.workspace.violation(pose) is None
    q_bin = targets.joints["over_reject"]
    assert k.linear_path_error(q_bin, storage.bin_pose.moved(dz=50.0)) is None
    # The measuring pose is where the fixed camera's calibration holds.
    measure = k.forward(targets.joints["measure"])
    assert abs(measure.z - station.config.table("calibration").table("fixed_camera").get_float("plane_z")) < 0.01


def test_the_world_refuses_a_camera_it_does_not_know(tmp_path: Path) -> None:
    from qc_kit import station_copy

    from devices.params import ConfigError

    toml = station_copy(tmp_path, ("[sim.cameras.fixed_camera]", "[sim.cameras.other]"))
    with pytest.raises(ConfigError, match=r"qc_station.toml:\d+: error: devices.fixed_camera: .*no "
                                          r"\[sim.cameras.fixed_camera\]"):
        Station.open(toml, options=StationOptions(sim=True))
