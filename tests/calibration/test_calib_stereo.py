"""Stereo rig calibration from rendered pairs with a known rig, and triangulation back to the board."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from calib_kit import BOARD, CAMERA, RIG_ROTATION, RIG_TRANSLATION, RIGHT_CAMERA

from algo.calibration.board import Checkerboard
from algo.calibration.errors import CalibrationError
from algo.calibration.stereo import StereoCalibration, calibrate_stereo, triangulate
from worlds.imaging.calibration_boards import RenderedView


@pytest.fixture(scope="module")
def rig(stereo_pairs: list[tuple[RenderedView, RenderedView]], checkerboard: Checkerboard) -> StereoCalibration:
    left = [(f"L{i}", p[0].image) for i, p in enumerate(stereo_pairs)]
    right = [(f"R{i}", p[1].image) for i, p in enumerate(stereo_pairs)]
    return calibrate_stereo(left, right, checkerboard)


def test_recovers_the_rig(rig: StereoCalibration) -> None:
    assert rig.baseline_mm == pytest.approx(float(np.linalg.norm(RIG_TRANSLATION)), rel=2e-3)
    assert np.allclose(rig.translation, RIG_TRANSLATION, atol=0.3)
    angle = np.linalg.norm(cv2.Rodrigues(rig.rotation @ RIG_ROTATION.T)[0])
    assert np.degrees(angle) < 0.05
    assert CAMERA.focal_error_pct(rig.left.camera_matrix) < 0.1
    assert RIGHT_CAMERA.focal_error_pct(rig.right.camera_matrix) < 0.1
    assert rig.rms_px < 0.05
    assert all(p.used for p in rig.pairs)


def test_epipolar_geometry_is_consistent(rig: StereoCalibration,
                                         stereo_pairs: list[tuple[RenderedView, RenderedView]]) -> None:
    left, right = stereo_pairs[0]
    assert left.corners is not None and right.corners is not None
    nl = cv2.undistortPoints(left.corners.reshape(-1, 1, 2), rig.left.camera_matrix, rig.left.dist_coeffs)
    nr = cv2.undistortPoints(right.corners.reshape(-1, 1, 2), rig.right.camera_matrix, rig.right.dist_coeffs)
    xl = np.column_stack([nl.reshape(-1, 2), np.ones(len(nl))])
    xr = np.column_stack([nr.reshape(-1, 2), np.ones(len(nr))])
    # x_r^T E x_l = 0 for the true correspondences (normalised coordinates); E scales with the baseline,
    # so divided by it the residual is an angle: 5e-5 rad is 0.03 px at f = 600 px.
    assert np.max(np.abs(np.einsum("ij,jk,ik->i", xr, rig.essential, xl))) < 5e-5 * rig.baseline_mm
    # Rectified rows line up: the same corner lands on the same row in both rectified images.
    rl = cv2.undistortPoints(left.corners.reshape(-1, 1, 2), rig.left.camera_matrix, rig.left.dist_coeffs,
                             R=rig.rect_left, P=rig.proj_left).reshape(-1, 2)
    rr = cv2.undistortPoints(right.corners.reshape(-1, 1, 2), rig.right.camera_matrix, rig.right.dist_coeffs,
                             R=rig.rect_right, P=rig.proj_right).reshape(-1, 2)
    assert np.max(np.abs(rl[:, 1] - rr[:, 1])) < 0.1


def test_triangulation_recovers_the_board(rig: StereoCalibration,
                                          stereo_pairs: list[tuple[RenderedView, RenderedView]]) -> None:
    left, right = stereo_pairs[3]
    assert left.corners is not None and right.corners is not None and left.rvec is not None
    truth = BOARD.object_points() @ cv2.Rodrigues(left.rvec)[0].T + left.tvec
    points = triangulate(rig, left.corners, right.corners)
    err = np.linalg.norm(points - truth, axis=1)
    # Depth resolution at 300 mm with a 60 mm baseline and f = 600 px: ~2.5 mm per px of disparity.
    assert float(np.sqrt(np.mean(err ** 2))) < 0.5
    # The board's own geometry comes back: neighbouring corners one square apart.
    spacing = np.linalg.norm(np.diff(points.reshape(BOARD.rows, BOARD.cols, 3), axis=1), axis=2)
    assert np.allclose(spacing, BOARD.square_mm, atol=0.3)


def test_residuals_cover_both_cameras(rig: StereoCalibration) -> None:
    cams = rig.residuals[:, 4]
    assert (cams == 0).sum() == (cams == 1).sum() == len(rig.pairs) * BOARD.cols * BOARD.rows


def test_mismatched_pair_counts_are_an_error(stereo_pairs: list[tuple[RenderedView, RenderedView]],
                                             checkerboard: Checkerboard) -> None:
    left = [(f"L{i}", p[0].image) for i, p in enumerate(stereo_pairs[:4])]
    right = [(f"R{i}", p[1].image) for i, p in enumerate(stereo_pairs[:3])]
    with pytest.raises(CalibrationError, match="4 left images and 3 right images"):
        calibrate_stereo(left, right, checkerboard)


def test_triangulate_needs_matching_points(rig: StereoCalibration) -> None:
    with pytest.raises(CalibrationError, match="2 left points and 1 right points"):
        triangulate(rig, [[1.0, 2.0], [3.0, 4.0]], [[1.0, 2.0]])
