"""Laser depth on the second image model (worlds/imaging/camera_model, issue 19): its own board with
mask, pads and silkscreen, lasers that are not mirror images, a rolled camera, speckle and MJPEG.
Calibrated on a plain panel as the station is, then measured on the textured board."""

from __future__ import annotations

import math

import numpy as np
import pytest

from algo.vision import laser
from worlds.imaging.camera_model import board_art, laser_image

Rig = tuple[laser_image.LaserRig, laser.LaserCalibration, np.random.Generator]
CAL_DEPTHS = [200.0, 250.0, 300.0, 350.0, 400.0]


@pytest.fixture(scope="module")
def rig_and_calibration() -> Rig:
    rng = np.random.default_rng(21)
    rig = laser_image.LaserRig.build(rng)
    panel = board_art.draw_board(240.0, 180.0, rng, plain=True)
    images = [laser_image.render(rig, panel, laser_image.BoardView((120.0, 90.0), d, 0.2), rng) for d in CAL_DEPTHS]
    return rig, laser.calibrate_from_images(images, CAL_DEPTHS), rng


def test_the_rig_is_not_symmetric_and_the_camera_is_rolled() -> None:
    rig = laser_image.LaserRig.build(np.random.default_rng(21))
    (e0, e1), (d0, d1) = rig.exits, rig.directions
    assert abs(e0[0] + e1[0]) > 0.01 or abs(e0[1] + e1[1]) > 0.01
    assert abs(d0[0] + d1[0]) > 1e-4
    assert rig.roll_rad != 0.0


def test_depth_on_a_textured_board_with_the_lasers_off_frame(rig_and_calibration: Rig) -> None:
    rig, cal, rng = rig_and_calibration
    board = board_art.draw_board(240.0, 180.0, np.random.default_rng(5))
    errors, centre_errors = [], []
    for depth in (210.0, 265.0, 330.0, 395.0):
        for _ in range(1):
            view = laser_image.BoardView((float(rng.uniform(60, 180)), float(rng.uniform(50, 130))), depth,
                                         float(rng.uniform(-math.pi, math.pi)), (0.003, -0.004))
            off = laser_image.render(rig, board, view, rng, lasers=False)
            on = laser_image.render(rig, board, view, rng)
            reading = laser.measure_depth(on, cal, background=off)
            errors.append(abs(reading.depth_mm - depth))
            truth = [t.pixel for t in laser_image.spot_truth(rig, view) if t is not None]
            for u, v in reading.spots_px:
                centre_errors.append(min(math.hypot(u - tu, v - tv) for tu, tv in truth))
    # Targets: 0.2 mm mean, 0.5 mm worst (issue 19); margins of 50 % and 100 %.
    assert float(np.mean(errors)) < 0.3
    assert max(errors) < 1.0
    assert float(np.mean(centre_errors)) < 0.3


def test_without_lasers_there_is_no_spot(rig_and_calibration: Rig) -> None:
    rig, cal, rng = rig_and_calibration
    board = board_art.draw_board(240.0, 180.0, np.random.default_rng(5))
    off = laser_image.render(rig, board, laser_image.BoardView((120.0, 90.0), 300.0, 0.4), rng, lasers=False)
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(off, cal)
    assert info.value.code == "no_spot"
