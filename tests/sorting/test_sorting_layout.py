"""The shipped station's layout agrees with itself: drops on their belts, slaves at their belts' ends, the
stereo calibration equal to the simulated rig; a layout that does not is refused with file, line and key."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sorting_kit import STATION, station_config

from algo.geometry import Pose
from algo.vision.stereo import StereoRig
from devices.params import ConfigError, TomlSource
from devices.sorting.kinematics import ParallelArmKinematics
from devices.sorting.layout import LineLayout
from worlds.imaging.stereo import paper_rig
from worlds.sorting.config import SortingSimConfig


def test_each_drop_pose_is_on_its_belt_and_each_over_joint_is_above_it() -> None:
    config = station_config()
    layout = LineLayout.from_station_file(config.params, config.directory)
    arm = ParallelArmKinematics(layout.arm)
    poses, joints = config.table("poses"), config.table("joints")
    for number, conveyor in layout.conveyors.items():
        drop = Pose.parse(poses.get_str(f"drop_{number}"))
        s, lateral = conveyor.along(drop.x, drop.y)
        assert abs(s) < 1.0 and abs(lateral) < 1.0
        assert 0.0 < drop.z - conveyor.belt_z_mm - 15.0 < 25.0      # released just above the thickest object
        over = arm.forward(joints.get_floats(f"over_{number}"))
        assert over.distance_to(drop.moved(dz=50.0)) < 0.5
        seen = conveyor.to_slave((*conveyor.end, conveyor.belt_z_mm))
        assert math.dist(seen, layout.slave_pose("pick").position()) < 2.0
        for code in ("S", "L"):
            assert arm.reach_error(layout.slave_pose(f"bin_{code}")) is None


def test_the_stereo_calibration_is_the_simulated_rig() -> None:
    config = station_config()
    rig = StereoRig.from_params(config.table("vision").table("stereo"))
    sim = SortingSimConfig.from_params(config.sim.params).cameras
    left, _ = paper_rig(sim.height_mm, sim.focal_px, sim.baseline_mm, sim.centre_mm)
    r, t = left.robot_from_camera()
    assert np.allclose(rig.R, r) and np.allclose(rig.t, t)
    assert (rig.focal_px, rig.baseline_mm) == (sim.focal_px, sim.baseline_mm)


def test_home_is_out_of_the_cameras_view() -> None:
    config = station_config()
    layout = LineLayout.from_station_file(config.params, config.directory)
    home = ParallelArmKinematics(layout.arm).forward(config.table("joints").get_floats("home"))
    left, right = paper_rig(center_mm=(225.0, 0.0))
    for camera in (left, right):
        u, v = camera.project(np.array([[home.x, home.y, home.z]]))[0]
        assert not (0 <= u < 640 and 0 <= v < 480)


def test_a_slave_that_does_not_stand_at_its_belts_end_is_refused(tmp_path: Path) -> None:
    text = STATION.read_text().replace('slave_base = "0;960;0;0;0;-1.570796"', 'slave_base = "0;990;0;0;0;-1.570796"')
    bad = tmp_path / "sorting_line.toml"
    bad.write_text(text)
    (tmp_path / "sorting_objects.toml").write_text((STATION.parent / "sorting_objects.toml").read_text())
    with pytest.raises(ConfigError) as caught:
        LineLayout.from_station_file(TomlSource(bad).params(), tmp_path)
    message = str(caught.value)
    line = next(i for i, row in enumerate(text.splitlines(), start=1) if "0;990;0" in row)
    assert f"{bad}:{line}: error: job.conveyors.2.slave_base" in message
    assert "pick pose" in message


def test_the_straight_lines_from_home_to_every_table_spot_stay_in_reach() -> None:
    # Pick approaches in a straight line from home: a 3-joint arm refuses a line that leaves its reach.
    config = station_config()
    layout = LineLayout.from_station_file(config.params, config.directory)
    arm = ParallelArmKinematics(layout.arm)
    home = arm.forward(config.table("joints").get_floats("home"))
    sim = SortingSimConfig.from_params(config.sim.params)
    jitter = sim.slot_jitter_mm
    for sx, sy in sim.slots_mm:
        for dx in (-jitter, 0.0, jitter):
            for dy in (-jitter, 0.0, jitter):
                for top in (sim.thickness_mm[0] - 2.0, sim.thickness_mm[1] + 2.0):
                    target = np.array([sx + dx, sy + dy, layout.table_z_mm + top + 40.0])
                    for u in np.linspace(0.0, 1.0, 200):
                        p = home.position() + (target - home.position()) * u
                        assert arm.reach_error(Pose(*(float(v) for v in p))) is None, (sx, sy, dx, dy, top, u)
