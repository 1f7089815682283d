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


def _silkscreen_views(rig: laser_image.LaserRig, board: board_art.BoardArt, rng: np.random.Generator,
                      count: int) -> list[laser_image.BoardView]:
    """Views whose first spot's axis meets silkscreen: thin lines and text, so the spot lies astride
    silkscreen (reflectance 0.85) and solder mask (0.28)."""
    silk = board_art.MATERIALS.index(next(m for m in board_art.MATERIALS if m[0] == "silkscreen"))
    views: list[laser_image.BoardView] = []
    while len(views) < count:
        depth = float(rng.uniform(200.0, 400.0))
        view = laser_image.BoardView((float(rng.uniform(60, 180)), float(rng.uniform(50, 130))), depth,
                                     float(rng.uniform(-math.pi, math.pi)))
        spot = laser_image.spot_truth(rig, view)[0]
        if spot is not None and board.material_at(*spot.board_mm) == silk:
            views.append(view)
    return views


def test_without_a_lasers_off_frame_the_centre_trusts_the_spots_core(rig_and_calibration: Rig) -> None:
    """No background frame: the surface's own red and its reflectance step pull a centroid over the
    whole spot toward the silkscreen; weighing only the core (`core_share`) holds the centre and
    the depth (issue 19: 0.2 mm mean, 0.5 mm worst; margins of 50 % and 100 %)."""
    rig, cal, _ = rig_and_calibration
    rng = np.random.default_rng(8)
    board = board_art.draw_board(240.0, 180.0, np.random.default_rng(5))
    wide = laser.SpotFinderSettings(core_share=0.1)
    errors, centre, centre_wide = [], [], []
    for view in _silkscreen_views(rig, board, rng, 8):
        on = laser_image.render(rig, board, view, rng)
        truth = laser_image.spot_truth(rig, view)[0]
        assert truth is not None
        reading = laser.measure_depth(on, cal)
        errors.append(abs(reading.depth_mm - view.depth_mm))
        for errs, settings in ((centre, None), (centre_wide, wide)):
            spots = laser.find_spots(on, settings)
            errs.append(min(math.hypot(s.x - truth.pixel[0], s.y - truth.pixel[1]) for s in spots))
    assert float(np.mean(centre)) < float(np.mean(centre_wide))
    assert float(np.mean(errors)) < 0.3
    assert max(errors) < 1.0
