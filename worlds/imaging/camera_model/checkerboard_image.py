"""A printed checkerboard seen through a distorting lens, as the second image model forms it.

Forward projection, where the first model (`worlds.imaging.calibration_boards`) traces each pixel's ray back to the
board: every square's outline, each edge cut into short pieces, is projected through the true camera
(`cv2.projectPoints` with its distortion), and the projected loops are covered by the scanline
coverage of `parts_image`. Then the sheet's paper grain, a table around it, the PSF (Gaussian x
defocus disc), cos^4 vignetting with a light gradient, and the Poisson-plus-read-noise sensor.
"""

from __future__ import annotations

import cv2
import numpy as np

from worlds.imaging.calibration_boards import BoardTruth, CameraTruth, RenderedView, random_pose
from worlds.imaging.camera_model.parts_image import coverage
from worlds.imaging.camera_model.sensor import Lens, Sensor, illumination
from worlds.imaging.camera_model.textures import smooth_noise

_PIECES = 24          # pieces per square edge: a distorted edge is curved


def _loop(corners: np.ndarray) -> np.ndarray:
    """The closed loop through `corners` (board mm, z = 0) cut into `_PIECES` pieces per edge."""
    out = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0)):
        t = np.linspace(0.0, 1.0, _PIECES, endpoint=False)[:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def _project(camera: CameraTruth, pts: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    px, _ = cv2.projectPoints(np.asarray(pts, np.float64), rvec, tvec, camera.camera_matrix, camera.dist_coeffs)
    return np.asarray(px.reshape(-1, 2))


def render_view(camera: CameraTruth, board: BoardTruth, rvec: np.ndarray, tvec: np.ndarray,
                rng: np.random.Generator, *, black: float = 35.0, white: float = 215.0) -> RenderedView:
    """One mono frame of `board` at pose (rvec, tvec), with its true inner corners."""
    w, h = camera.image_size
    s = board.square_mm
    sheet = _loop(board.outline()[:, :2])
    squares = []
    for r in range(-1, board.rows):
        for c in range(-1, board.cols):
            if (r + c) % 2:
                continue
            x0, y0 = c * s, r * s
            squares.append(_loop(np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]])))

    def lift(loop: np.ndarray) -> np.ndarray:
        return np.column_stack([loop, np.zeros(len(loop))])

    sheet_px = _project(camera, lift(sheet), rvec, tvec)
    squares_px = [_project(camera, lift(q), rvec, tvec) for q in squares]
    table = 110.0 * (1.0 + 0.12 * smooth_noise((h, w), 6.0, rng))
    scene = np.asarray(table, np.float32)
    x0, y0, cov_sheet = coverage((w, h), [(sheet_px, False)], 3)
    if cov_sheet.size:
        rows, cols = slice(y0, y0 + cov_sheet.shape[0]), slice(x0, x0 + cov_sheet.shape[1])
        paper = white * (1.0 + 0.015 * smooth_noise(cov_sheet.shape, 1.5, rng))
        scene[rows, cols] = scene[rows, cols] * (1.0 - cov_sheet) + paper * cov_sheet
        bx, by, cov_black = coverage((w, h), [(q, False) for q in squares_px], 3)
        rb, cb = slice(by, by + cov_black.shape[0]), slice(bx, bx + cov_black.shape[1])
        scene[rb, cb] -= (scene[rb, cb] - black) * cov_black
    lens = Lens(sigma_px=float(rng.uniform(0.8, 1.3)), defocus_radius_px=float(rng.uniform(0.2, 1.0)))
    light = illumination((w, h), float(camera.camera_matrix[0, 0]),
                         (float(rng.uniform(-0.12, 0.12)), float(rng.uniform(-0.12, 0.12))), 0.18)
    image = Sensor(full_well_e=10000.0, read_noise_dn=2.5).expose(lens.apply(scene) * light, rng)
    corners = _project(camera, board.object_points(), rvec, tvec)
    return RenderedView(image, np.asarray(rvec, float), np.asarray(tvec, float), corners, {"model": 1.0})


def calibration_views(camera: CameraTruth, board: BoardTruth, count: int, rng: np.random.Generator, *,
                      distance_mm: tuple[float, float], max_tilt_rad: float = 0.7) -> list[RenderedView]:
    """`count` good views at random poses (the first model's pose sampler: poses are not pixels)."""
    views = []
    for _ in range(count):
        rvec, tvec = random_pose(camera, board, rng, distance_mm=distance_mm, max_tilt_rad=max_tilt_rad)
        views.append(render_view(camera, board, rvec, tvec, rng))
    return views



