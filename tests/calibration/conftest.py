"""Synthetic calibration sets with known truth, rendered once per test session (small images, few boards)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from calib_kit import BOARD, CAMERA, DISTANCE_MM, OPTICS, RIG_ROTATION, RIG_TRANSLATION, RIGHT_CAMERA

from algo.calibration.board import Checkerboard
from algo.calibration.intrinsics import CameraCalibration, calibrate_camera
from worlds.imaging.calibration_boards import CameraTruth, RenderedView, calibration_set, stereo_calibration_set


@pytest.fixture(scope="session")
def camera_truth() -> CameraTruth:
    return CAMERA


@pytest.fixture(scope="session")
def checkerboard() -> Checkerboard:
    return Checkerboard(BOARD.cols, BOARD.rows, BOARD.square_mm)


@pytest.fixture(scope="session")
def calib_views() -> list[RenderedView]:
    """12 good views, one with the board moving during readout, one empty frame."""
    return calibration_set(CAMERA, BOARD, 12, np.random.default_rng(11), distance_mm=DISTANCE_MM, optics=OPTICS,
                           moving=1, empty=1)


@pytest.fixture(scope="session")
def calibration(calib_views: list[RenderedView], checkerboard: Checkerboard) -> CameraCalibration:
    return calibrate_camera([(f"view{i:02d}", v.image) for i, v in enumerate(calib_views)], checkerboard)


@pytest.fixture(scope="session")
def image_dir(calib_views: list[RenderedView], tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("calib_images")
    for i, v in enumerate(calib_views):
        cv2.imwrite(str(folder / f"view{i:02d}.png"), v.image)
    return folder


@pytest.fixture(scope="session")
def stereo_pairs() -> list[tuple[RenderedView, RenderedView]]:
    return stereo_calibration_set(CAMERA, RIGHT_CAMERA, RIG_ROTATION, RIG_TRANSLATION, BOARD, 10,
                                  np.random.default_rng(21), distance_mm=(220.0, 360.0), optics=OPTICS)
