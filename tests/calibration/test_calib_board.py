"""The board renderer's truth and the board finder against it: found, precise, ordered, rejected when absent."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from calib_kit import BOARD, CAMERA, DISTANCE_MM, OPTICS

from algo.calibration.board import BoardSearch, Checkerboard, find_board
from algo.calibration.errors import CalibrationError
from worlds.imaging.calibration_boards import BoardRenderer, BoardTruth, CameraTruth, Optics, RenderedView, random_pose


def _good(views: list[RenderedView]) -> list[RenderedView]:
    return [v for v in views if v.has_board and not v.meta.get("moving")]


def test_rendering_is_deterministic_for_a_seed() -> None:
    renderer = BoardRenderer(CAMERA, BOARD, OPTICS)
    pose = random_pose(CAMERA, BOARD, np.random.default_rng(3), distance_mm=DISTANCE_MM)
    a = renderer.render(*pose, np.random.default_rng(4))
    b = renderer.render(*pose, np.random.default_rng(4))
    c = renderer.render(*pose, np.random.default_rng(5))
    assert np.array_equal(a.image, b.image)
    assert not np.array_equal(a.image, c.image)          # the noise comes from the generator


def test_rendered_corners_sit_on_the_dark_light_crossings() -> None:
    # Noise-free, unblurred: at each true corner the four quadrants alternate dark / light.
    renderer = BoardRenderer(CAMERA, BOARD, Optics(blur_px=0.0, noise=0.0))
    view = renderer.render(*random_pose(CAMERA, BOARD, np.random.default_rng(8), distance_mm=DISTANCE_MM),
                           np.random.default_rng(0))
    assert view.corners is not None
    img = view.image.astype(float)
    grid = view.corners.reshape(BOARD.rows, BOARD.cols, 2)
    e1 = grid[0, 1] - grid[0, 0]
    e2 = grid[1, 0] - grid[0, 0]
    for p in view.corners[::7]:
        quads = [img[round(float(q[1])), round(float(q[0]))] for q in
                 (p + 0.25 * (e1 + e2), p + 0.25 * (e1 - e2), p - 0.25 * (e1 + e2), p - 0.25 * (e1 - e2))]
        assert abs(quads[0] - quads[2]) < 20 and abs(quads[1] - quads[3]) < 20
        assert abs(quads[0] - quads[1]) > 100


def test_finder_recovers_true_corners(calib_views: list[RenderedView], checkerboard: Checkerboard) -> None:
    errors = []
    for v in _good(calib_views)[:6]:
        det = find_board(v.image, checkerboard)
        assert det.found, det.note
        assert det.corners is not None and v.corners is not None
        errors.append(np.linalg.norm(det.corners - v.corners, axis=1))
    e = np.concatenate(errors)
    # Blur 1 px, noise 2 grey levels: cornerSubPix alone is at ~0.02 px here.
    assert float(np.sqrt(np.mean(e ** 2))) < 0.03
    assert float(e.max()) < 0.12


def test_edge_lines_beat_corner_subpix_alone(calib_views: list[RenderedView], checkerboard: Checkerboard) -> None:
    plain, edges = [], []
    for v in _good(calib_views)[:6]:
        a = find_board(v.image, checkerboard, BoardSearch(edge_passes=0))
        b = find_board(v.image, checkerboard)
        assert a.corners is not None and b.corners is not None and v.corners is not None
        plain.append(a.corners - v.corners)
        edges.append(b.corners - v.corners)
    rms_plain = float(np.sqrt(np.mean(np.sum(np.vstack(plain) ** 2, axis=1))))
    rms_edges = float(np.sqrt(np.mean(np.sum(np.vstack(edges) ** 2, axis=1))))
    assert rms_edges < 0.9 * rms_plain


def test_corner_zero_is_next_to_a_dark_square_whatever_the_roll(checkerboard: Checkerboard) -> None:
    renderer = BoardRenderer(CAMERA, BOARD, OPTICS)
    rng = np.random.default_rng(5)
    for roll in (0.0, np.pi):
        rvec, tvec = random_pose(CAMERA, BOARD, rng, distance_mm=(250.0, 260.0), max_tilt_rad=0.3)
        r = cv2.Rodrigues(rvec)[0] @ cv2.Rodrigues(np.array([0.0, 0.0, roll]))[0]
        centre = np.array([(BOARD.cols - 1) * BOARD.square_mm / 2, (BOARD.rows - 1) * BOARD.square_mm / 2, 0.0])
        # Keep the board centre where it was while turning it half a turn about its own normal.
        t = tvec + cv2.Rodrigues(rvec)[0] @ centre - r @ centre
        view = renderer.render(cv2.Rodrigues(r)[0].ravel(), t, rng)
        det = find_board(view.image, checkerboard)
        assert det.found and det.corners is not None and view.corners is not None
        # The renderer's square (-1, -1) is dark, so its corner 0 is the finder's corner 0.
        assert np.linalg.norm(det.corners[0] - view.corners[0]) < 0.2


@pytest.mark.parametrize("kind", ["clutter", "sensor_noise"])
def test_frames_without_a_board_are_rejected(kind: str, checkerboard: Checkerboard) -> None:
    renderer = BoardRenderer(CAMERA, BOARD, OPTICS)
    view = renderer.render_empty(np.random.default_rng(2), kind=kind)
    det = find_board(view.image, checkerboard)
    assert not det.found
    assert "not found" in det.note


def test_large_images_are_searched_downscaled_and_refined_full_size(checkerboard: Checkerboard) -> None:
    big = CameraTruth.pinhole(960, 720, 900.0, dist=(-0.1, 0.03, 0.0, 0.0, 0.0))
    board = BoardTruth(9, 6, 15.0)
    view = BoardRenderer(big, board, OPTICS).render(
        *random_pose(big, board, np.random.default_rng(9), distance_mm=(250.0, 350.0)), np.random.default_rng(1))
    det = find_board(view.image, checkerboard, BoardSearch(detect_max_px=480))
    assert det.found and det.corners is not None and view.corners is not None
    assert float(np.max(np.linalg.norm(det.corners - view.corners, axis=1))) < 0.1
    # The wrong board size is not found, and the note says the search ran on the small copy.
    wrong = find_board(view.image, Checkerboard(8, 6, 15.0), BoardSearch(detect_max_px=480))
    assert not wrong.found and "480x360" in wrong.note


@pytest.mark.parametrize("text", ["9", "9x", "x6", "9x6x2", "nine by six", ""])
def test_board_size_must_be_cols_x_rows(text: str) -> None:
    with pytest.raises(CalibrationError, match="COLSxROWS"):
        Checkerboard.parse(text, 20.0)


def test_board_checks() -> None:
    assert Checkerboard.parse(" 9 x 6 ", 21.7) == Checkerboard(9, 6, 21.7)
    with pytest.raises(CalibrationError, match="different numbers"):
        Checkerboard(7, 7, 20.0)
    with pytest.raises(CalibrationError, match="at least 3x3"):
        Checkerboard(2, 5, 20.0)
    with pytest.raises(CalibrationError, match="positive"):
        Checkerboard(9, 6, float("nan"))
    with pytest.raises(CalibrationError, match="positive"):
        Checkerboard(9, 6, -1.0)
