"""Camera calibration against known truth: intrinsics, lens, view rejection, the errors a person can fix."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from calib_kit import BOARD, CAMERA, DISTANCE_MM

from algo.calibration.board import BoardDetection, Checkerboard
from algo.calibration.errors import CalibrationError
from algo.calibration.intrinsics import (
    CalibrationOptions,
    CameraCalibration,
    calibrate_camera,
    calibrate_corners,
)
from worlds.imaging.calibration_boards import BoardRenderer, CameraTruth, RenderedView, point_set


def test_recovers_focal_principal_point_and_lens(calibration: CameraCalibration, camera_truth: CameraTruth) -> None:
    # Stated tolerances for 12 views of a 9x6 board at 640 x 480, blur 1 px, noise 2 grey levels.
    assert camera_truth.focal_error_pct(calibration.camera_matrix) < 0.05
    assert camera_truth.principal_error_px(calibration.camera_matrix) < 0.5
    field_rms, field_max = camera_truth.distortion_field_error_px(calibration.dist_coeffs)
    assert field_rms < 0.1 and field_max < 0.5
    assert calibration.rms_px < 0.05


def test_picks_the_lens_model_the_data_supports(calibration: CameraCalibration) -> None:
    # The true lens has k1, k2, p1, p2 and no k3: the information criterion drops k3.
    assert calibration.model == "k1k2p1p2"
    assert calibration.dist_coeffs[4] == 0.0


def test_reports_every_image(calibration: CameraCalibration, calib_views: list[RenderedView]) -> None:
    assert len(calibration.views) == len(calib_views)
    for report, view in zip(calibration.views, calib_views):
        if not view.has_board:
            assert not report.found and not report.used and "not found" in report.note
        elif view.meta.get("moving"):
            # The board moved during the readout: found, but it fits no single pose.
            assert report.found and not report.used and report.note.startswith("rejected")
            assert report.rms_px is not None and report.rms_px > 5 * calibration.rms_px
        else:
            assert report.used and report.rms_px is not None and report.rms_px < 0.05
    used = calibration.used_views()
    assert len(calibration.residuals) == len(used) * BOARD.cols * BOARD.rows
    assert np.sqrt(np.mean(np.sum(calibration.residuals[:, 2:] ** 2, axis=1))) == pytest.approx(calibration.rms_px,
                                                                                             rel=1e-3)


def test_keeping_the_bad_view_makes_it_worse(calib_views: list[RenderedView], checkerboard: Checkerboard,
                                             calibration: CameraCalibration, camera_truth: CameraTruth) -> None:
    names = [f"view{i:02d}" for i in range(len(calib_views))]
    kept = calibrate_corners(names, calibration.detections, CAMERA.image_size, checkerboard,
                             CalibrationOptions(outlier_factor=None))
    assert all(v.used for v in kept.views if v.found)
    assert camera_truth.focal_error_pct(kept.camera_matrix) > camera_truth.focal_error_pct(calibration.camera_matrix)
    assert kept.rms_px > 2 * calibration.rms_px


def test_absolute_threshold_rejects_and_recalibrates(calib_views: list[RenderedView], checkerboard: Checkerboard,
                                                     calibration: CameraCalibration) -> None:
    names = [f"view{i:02d}" for i in range(len(calib_views))]
    # Good views fit to ~1x the overall RMS, the moving one to many times it.
    limit = round(4 * calibration.rms_px, 4)
    strict = calibrate_corners(names, calibration.detections, CAMERA.image_size, checkerboard,
                               CalibrationOptions(max_view_rms_px=limit, outlier_factor=None))
    rejected = [v for v in strict.views if v.found and not v.used]
    assert len(rejected) == 1 and f"{limit:g} px threshold" in rejected[0].note


def test_reprojection_within_a_tenth_of_a_pixel_at_0_2_px_corner_noise(checkerboard: Checkerboard) -> None:
    rng = np.random.default_rng(7)
    true, noisy, _ = point_set(CAMERA, BOARD, 20, rng, distance_mm=DISTANCE_MM, noise_px=0.2)
    names = [f"v{i}" for i in range(20)]
    cal = calibrate_corners(names, [BoardDetection(True, c) for c in noisy], CAMERA.image_size, checkerboard)
    obj = checkerboard.object_points()
    err = []
    for t, rv, tv in zip(true, cal.rvecs, cal.tvecs):
        p, _ = cv2.projectPoints(obj, rv, tv, cal.camera_matrix, cal.dist_coeffs)
        err.append(np.linalg.norm(p.reshape(-1, 2) - t, axis=1))
    assert float(np.sqrt(np.mean(np.concatenate(err) ** 2))) <= 0.1
    # The residual cannot go below the noise (0.2 px per axis, 0.28 px radial).
    assert 0.2 < cal.rms_px < 0.32


def test_a_wide_angle_lens_keeps_k3(checkerboard: Checkerboard) -> None:
    wide = CameraTruth.pinhole(640, 480, 420.0, dist=(-0.33, 0.13, 0.0, 0.0, -0.03))
    rng = np.random.default_rng(17)
    _, noisy, _ = point_set(wide, BOARD, 20, rng, distance_mm=(130.0, 250.0), noise_px=0.02)
    names, found = [f"v{i}" for i in range(20)], [BoardDetection(True, c) for c in noisy]
    cal = calibrate_corners(names, found, wide.image_size, checkerboard)
    assert cal.model in ("k1k2p1p2k3", "rational")
    without_k3 = calibrate_corners(names, found, wide.image_size, checkerboard, CalibrationOptions(model="k1k2p1p2"))
    assert wide.distortion_field_error_px(cal.dist_coeffs)[0] < 0.5 * wide.distortion_field_error_px(
        without_k3.dist_coeffs)[0]


def test_board_found_in_no_image_is_an_error(checkerboard: Checkerboard) -> None:
    renderer = BoardRenderer(CAMERA, BOARD)
    rng = np.random.default_rng(1)
    images = [(f"empty{i}", renderer.render_empty(rng).image) for i in range(2)]
    with pytest.raises(CalibrationError, match="not found in any of the 2 images"):
        calibrate_camera(images, checkerboard)


def test_too_few_views_is_an_error(calib_views: list[RenderedView], checkerboard: Checkerboard) -> None:
    two = [(f"v{i}", v.image) for i, v in enumerate(calib_views) if v.has_board][:2]
    with pytest.raises(CalibrationError, match="only 2 of 2 images; need at least 3"):
        calibrate_camera(two, checkerboard)


def test_mixed_image_sizes_are_an_error(calib_views: list[RenderedView], checkerboard: Checkerboard) -> None:
    images = [("a.png", calib_views[0].image), ("b.png", cv2.resize(calib_views[1].image, (320, 240)))]
    with pytest.raises(CalibrationError, match=re.escape("b.png: image is 320x240, the first one is 640x480")):
        calibrate_camera(images, checkerboard)


def test_unknown_model_is_an_error() -> None:
    with pytest.raises(CalibrationError, match="distortion model 'fisheye'"):
        CalibrationOptions(model="fisheye")


def test_same_input_same_result(calib_views: list[RenderedView], checkerboard: Checkerboard) -> None:
    images = [(f"view{i:02d}", v.image) for i, v in enumerate(calib_views[:6])]
    serial = calibrate_camera(images, checkerboard, CalibrationOptions(workers=1))
    threaded = calibrate_camera(images, checkerboard, CalibrationOptions(workers=2))
    assert np.array_equal(serial.camera_matrix, threaded.camera_matrix)
    assert np.array_equal(serial.dist_coeffs, threaded.dist_coeffs)


def test_warns_when_the_views_cannot_decide_on_k3(checkerboard: Checkerboard) -> None:
    # A wide-angle lens whose k3 only shows where the board never was (the image corners).
    wide = CameraTruth.pinhole(1288, 964, 1400.0, dist=(-0.33, 0.13, 0.0, 0.0, -0.03))
    _, noisy, _ = point_set(wide, BOARD, 20, np.random.default_rng(5), distance_mm=(250.0, 400.0), noise_px=0.015)
    names, found = [f"v{i}" for i in range(20)], [BoardDetection(True, c) for c in noisy]
    cal = calibrate_corners(names, found, wide.image_size, checkerboard)
    assert cal.model in ("k1k2", "k1k2p1p2")
    assert any("do not decide whether the lens needs k3" in w for w in cal.warnings)
    forced = calibrate_corners(names, found, wide.image_size, checkerboard, CalibrationOptions(model="k1k2p1p2k3"))
    assert not any("k3" in w for w in forced.warnings)
