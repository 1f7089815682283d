"""The QC skills' configuration and guards: errors name the file, line and key; a photo is taken only
where the camera's calibration holds; a plain-scale calibration works as well as a homography."""

from __future__ import annotations

from pathlib import Path

import pytest
from qc_kit import Cell, all_done, station_copy, station_with_records

from cell.errors import SourceErrors
from cell.station.runtime import Station, StationOptions
from cell.tree.status import FAILURE
from devices.params import ConfigError

FLANGE_HOMOGRAPHY = 'homography = "qc_calibration/flange_plane.json"'


@pytest.mark.parametrize(("old", "new", "message"), [
    (FLANGE_HOMOGRAPHY, FLANGE_HOMOGRAPHY + "\nmm_per_px = 0.25",
     r"calibration.flange_camera.mm_per_px: give either homography or mm_per_px"),
    ('at_pose = "photo"', 'at_pose = "nowhere"', r"calibration.flange_camera.at_pose: no pose 'nowhere' in \[poses\]"),
    ("grip_margin_mm = 1.5 ", "grip_margin_mm = 1.5\ngrip_mm = { plate = [32.0, 20.0] }\n",
     r"parts.grip_mm.plate: the 10 mm cup does not seal at \(32, 20\) on plate: off the part"),
    ('via = "over_storage"', 'via = "nowhere"', r"storage.via: no joint position 'nowhere' in \[joints\]"),
    ('via = "over_reject"', "", r"storage: give a via joint position for both the pallet and the reject bin"),
    ('catalog = "qc_parts.toml"', 'catalog = "missing.toml"', r"parts.catalog: cannot read the catalog"),
], ids=["both-maps", "unknown-pose", "grip-off-material", "unknown-via", "via-missing", "no-catalog"])
def test_a_bad_station_table_is_reported_with_file_line_and_key(tmp_path: Path, old: str, new: str,
                                                                 message: str) -> None:
    toml = station_copy(tmp_path, (old, new))
    # The simulated world reads [parts] catalog before the station parses its tables: either reports it.
    with pytest.raises((SourceErrors, ConfigError), match=r"qc_station.toml:\d+: error: " + message):
        Station.open(toml, options=StationOptions(sim=True))


def test_a_flange_camera_scale_without_its_place_in_the_robot_frame_is_refused(tmp_path: Path) -> None:
    toml = station_copy(tmp_path, (FLANGE_HOMOGRAPHY, "mm_per_px = 0.25"))
    with pytest.raises(SourceErrors, match=r"qc_subtrees.xml:\d+: error: .*not to the robot base frame"):
        Station.open(toml, options=StationOptions(sim=True))


def _cell(tmp_path: Path, toml: Path, parts: int = 1) -> Cell:
    station, records = station_with_records(toml, tmp_path / "r.sqlite",
                                            StationOptions(sim=True, seed=4, sim_overrides={"parts": parts}))
    station.connect()
    return Cell(station, records)


def test_no_photo_is_taken_away_from_the_calibrated_pose(tmp_path: Path) -> None:
    toml = station_copy(tmp_path, ('at_pose = "photo"', 'at_pose = "500;-310;194.3;-2.22144;2.22144;0"'))
    cell = _cell(tmp_path, toml)
    assert cell.run(lambda c: False, max_sim_s=30) is FAILURE
    (alarm,) = cell.alarms()
    assert alarm.code == "calibration" and "the tool is 20.0 mm and 0.00 deg away" in alarm.reason
    assert cell.world.cameras["flange_camera"].grabs == 0 and cell.parts() == []
    cell.finish()


def test_a_plain_scale_placed_in_the_robot_frame_locates_like_the_homography(tmp_path: Path) -> None:
    scale = "mm_per_px = 0.25\ncenter_mm = [430.0, -330.0]\nyaw_deg = -90.0\nimage_size = [1280, 720]"
    toml = station_copy(tmp_path, (FLANGE_HOMOGRAPHY, scale))
    cell = _cell(tmp_path, toml, parts=2)
    cell.world.sim_next_part("l_part", good=True)
    cell.world.sim_next_part("plate", "unknown_shape")
    cell.run(all_done, max_sim_s=60)
    assert [(p.part_type, p.verdict, p.destination) for p in cell.done()] == [
        ("l_part", "accept", "storage:0"), ("unknown", "reject", "reject_bin")]
    cell.finish()
