"""Undistortion built from a camera file: images and points as an ideal pinhole camera would see them."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from calib_kit import BOARD, CAMERA, DISTANCE_MM, OPTICS

from algo.calibration.board import Checkerboard, find_board
from algo.calibration.errors import CalibrationError
from algo.calibration.files import save
from algo.calibration.intrinsics import CameraCalibration
from algo.calibration.undistort import Undistorter
from devices.interfaces import Frame
from worlds.imaging.calibration_boards import BoardRenderer, random_pose


@pytest.fixture(scope="module")
def undistorter(calibration: CameraCalibration, tmp_path_factory: pytest.TempPathFactory) -> Undistorter:
    path = tmp_path_factory.mktemp("undistort") / "camera.json"
    save(calibration, path)
    return Undistorter.from_file(path)


def _ideal(points_3d: np.ndarray, rvec: np.ndarray, tvec: np.ndarray, k: np.ndarray) -> np.ndarray:
    p, _ = cv2.projectPoints(points_3d, rvec, tvec, k, np.zeros(5))
    return p.reshape(-1, 2)


def test_points_land_where_a_pinhole_camera_puts_them(undistorter: Undistorter) -> None:
    rng = np.random.default_rng(4)
    rvec, tvec = random_pose(CAMERA, BOARD, rng, distance_mm=DISTANCE_MM)
    raw, _ = cv2.projectPoints(BOARD.object_points(), rvec, tvec, CAMERA.camera_matrix, CAMERA.dist_coeffs)
    fixed = undistorter.points(raw.reshape(-1, 2))
    ideal = _ideal(BOARD.object_points(), rvec, tvec, undistorter.camera_matrix)
    # Through the calibrated (not the true) model: within what the calibration recovered.
    assert float(np.max(np.linalg.norm(fixed - ideal, axis=1))) < 0.3
    assert np.allclose(undistorter.distort_points(fixed), raw.reshape(-1, 2), atol=1e-6)
    rays = undistorter.rays(raw.reshape(-1, 2))
    assert np.allclose(rays[:, 2], 1.0)


def test_undistorted_image_is_the_pinhole_image(checkerboard: Checkerboard) -> None:
    # Built from the true model, so what is left is the remap itself (fixed-point maps, 1/32 px steps).
    undistorter = Undistorter(CAMERA.camera_matrix, CAMERA.dist_coeffs, CAMERA.image_size)
    rng = np.random.default_rng(6)
    rvec, tvec = random_pose(CAMERA, BOARD, rng, distance_mm=(260.0, 280.0), max_tilt_rad=0.3)
    view = BoardRenderer(CAMERA, BOARD, OPTICS).render(rvec, tvec, rng)
    frame = Frame(image=view.image, timestamp=1.5, camera="top", seq=7)
    out = undistorter.frame(frame)
    assert (out.timestamp, out.camera, out.seq) == (1.5, "top", 7)
    assert out.image.shape == view.image.shape
    found = find_board(out.image, checkerboard)
    assert found.found and found.corners is not None
    ideal = _ideal(BOARD.object_points(), rvec, tvec, undistorter.camera_matrix)
    assert float(np.sqrt(np.mean(np.sum((found.corners - ideal) ** 2, axis=1)))) < 0.05
    # In the raw image the same corners are pixels away from the pinhole positions.
    assert float(np.max(np.linalg.norm(view.corners - ideal, axis=1))) > 2.0


def test_a_different_image_size_is_an_error(undistorter: Undistorter) -> None:
    with pytest.raises(CalibrationError, match=r"image is 320x240 but .* was calibrated at 640x480"):
        undistorter.image(np.zeros((240, 320), dtype=np.uint8))


def test_from_file_shares_one_instance_per_file(calibration: CameraCalibration, tmp_path: Path) -> None:
    save(calibration, tmp_path / "cam.json")
    a = Undistorter.from_file(tmp_path / "cam.json")
    assert Undistorter.from_file(tmp_path / "cam.json") is a
    assert Undistorter.from_file(tmp_path / "cam.json", alpha=0.0) is not a


def test_alpha_chooses_between_valid_pixels_and_all_pixels(calibration: CameraCalibration) -> None:
    valid = Undistorter.from_calibration(calibration, alpha=0.0)
    every = Undistorter.from_calibration(calibration, alpha=1.0)
    grey = np.full((480, 640), 200, dtype=np.uint8)
    # alpha 0: every output pixel comes from inside the raw image (no black border).
    assert valid.image(grey)[2:-2, 2:-2].min() > 150
    # alpha 1: every raw pixel is kept, so the view zooms out and a border appears.
    assert every.camera_matrix[0, 0] < valid.camera_matrix[0, 0]
    assert every.image(grey).min() == 0
