"""Synthetic calibration images with a known camera, lens and board pose: the truth a calibration must recover.

A checkerboard of COLS x ROWS inner corners (squares of ``square_mm``) on a white margin, seen by a
pinhole camera with Brown-Conrady lens distortion (radial k1, k2, k3 and tangential p1, p2, in OpenCV's
order ``k1, k2, p1, p2, k3``), is rendered the way a sensor sees it: every pixel integrates the scene
over its area (supersampling), the optics blur it (Gaussian point-spread), and the sensor adds noise.
The true corner positions come from `cv2.projectPoints` with the same model, so a detector's error is
measured against exactly what was drawn. Frames with no board (clutter only) exercise the rejection path.

Pixel convention is OpenCV's: integer coordinates are pixel centres. Randomness comes from the
`numpy.random.Generator` passed in, so a seed gives the same images.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True)
class CameraTruth:
    """The camera being simulated: intrinsics in px, distortion in OpenCV order, image size (w, h)."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    image_size: tuple[int, int]

    @classmethod
    def pinhole(cls, width: int, height: int, focal_px: float, *,
                dist: Sequence[float] = (0.0, 0.0, 0.0, 0.0, 0.0),
                principal: tuple[float, float] | None = None, aspect: float = 1.0) -> CameraTruth:
        cx, cy = principal if principal is not None else ((width - 1) / 2.0, (height - 1) / 2.0)
        k = np.array([[focal_px, 0.0, cx], [0.0, focal_px * aspect, cy], [0.0, 0.0, 1.0]])
        d = np.zeros(5)
        d[: len(dist)] = dist
        return cls(k, d, (int(width), int(height)))

    # -- scoring an estimate against this truth ---------------------------------------------------
    def _grid(self, n: tuple[int, int] = (33, 25)) -> np.ndarray:
        w, h = self.image_size
        g = np.stack(np.meshgrid(np.linspace(0, w - 1, n[0]), np.linspace(0, h - 1, n[1])), -1)
        return g.reshape(-1, 1, 2).astype(np.float64)

    def _true_rays(self) -> np.ndarray:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        return cv2.undistortPoints(self._grid(), self.camera_matrix, self.dist_coeffs,
                                   criteria=criteria).reshape(-1, 2)

    def focal_error_pct(self, camera_matrix: np.ndarray) -> float:
        """Mean relative error of fx and fy, percent."""
        k = np.asarray(camera_matrix)
        t = self.camera_matrix
        return float(50.0 * (abs(k[0, 0] / t[0, 0] - 1.0) + abs(k[1, 1] / t[1, 1] - 1.0)))

    def principal_error_px(self, camera_matrix: np.ndarray) -> float:
        k = np.asarray(camera_matrix)
        return float(np.hypot(k[0, 2] - self.camera_matrix[0, 2], k[1, 2] - self.camera_matrix[1, 2]))

    def distortion_field_error_px(self, dist_coeffs: np.ndarray) -> tuple[float, float]:
        """RMS and max, over a 33 x 25 grid spanning the image, of the difference between the true and
        the estimated lens displacement d(x) - x at the same normalised point, scaled by the true
        focal length to px. The intrinsic matrix does not enter: this is the lens alone."""
        x = self._true_rays()
        xh = np.column_stack([x, np.ones(len(x))]).reshape(-1, 1, 3)
        zero = np.zeros(3)
        true_d, _ = cv2.projectPoints(xh, zero, zero, np.eye(3), self.dist_coeffs)
        est_d, _ = cv2.projectPoints(xh, zero, zero, np.eye(3), np.asarray(dist_coeffs, dtype=np.float64))
        e = self.camera_matrix[0, 0] * np.linalg.norm((true_d - est_d).reshape(-1, 2), axis=1)
        return float(np.sqrt(np.mean(e ** 2))), float(e.max())

    def ray_map_error_px(self, camera_matrix: np.ndarray, dist_coeffs: np.ndarray) -> float:
        """RMS over the image grid of how far the estimated pixel-to-ray map (intrinsics and lens
        together, what a measurement uses) is from the true one, px at the true focal length."""
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
        est = cv2.undistortPoints(self._grid(), np.asarray(camera_matrix, dtype=np.float64),
                                  np.asarray(dist_coeffs, dtype=np.float64), criteria=criteria).reshape(-1, 2)
        e = self.camera_matrix[0, 0] * np.linalg.norm(est - self._true_rays(), axis=1)
        return float(np.sqrt(np.mean(e ** 2)))


@dataclass(frozen=True)
class BoardTruth:
    """A printed checkerboard: inner corners COLS x ROWS, square edge in mm, white margin in squares."""

    cols: int
    rows: int
    square_mm: float
    margin_squares: float = 1.0

    def object_points(self) -> np.ndarray:
        """Inner corners in the board frame (mm, z = 0), row by row: OpenCV's order."""
        xs, ys = np.meshgrid(np.arange(self.cols), np.arange(self.rows))
        pts = np.zeros((self.rows * self.cols, 3))
        pts[:, 0] = xs.ravel() * self.square_mm
        pts[:, 1] = ys.ravel() * self.square_mm
        return pts

    def outline(self) -> np.ndarray:
        """The four corners of the printed sheet (squares plus margin), board frame, mm."""
        m = (1.0 + self.margin_squares) * self.square_mm
        x0, y0 = -m, -m
        x1 = (self.cols - 1) * self.square_mm + m
        y1 = (self.rows - 1) * self.square_mm + m
        return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])


@dataclass(frozen=True)
class Optics:
    """How the image is degraded: blur sigma (px), sensor noise sigma (grey levels), black/white levels."""

    blur_px: float = 0.8
    noise: float = 2.0
    black: float = 35.0
    white: float = 215.0
    background: float = 120.0
    supersample: int = 2


@dataclass(eq=False)
class RenderedView:
    """One synthetic frame and what is true about it (no pose or corners for an empty frame)."""

    image: np.ndarray
    rvec: np.ndarray | None = None
    tvec: np.ndarray | None = None
    corners: np.ndarray | None = None            # (N, 2) true corner positions, px
    meta: dict[str, float] = field(default_factory=dict)

    @property
    def has_board(self) -> bool:
        return self.corners is not None


def project(camera: CameraTruth, points: np.ndarray, rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """Board-frame points (N, 3) to distorted pixel positions (N, 2)."""
    img, _ = cv2.projectPoints(np.asarray(points, dtype=np.float64).reshape(-1, 1, 3), rvec, tvec,
                               camera.camera_matrix, camera.dist_coeffs)
    return img.reshape(-1, 2)


def _pixel_rays(camera: CameraTruth, pad: int) -> np.ndarray:
    """Undistorted normalised coordinates (H+2p, W+2p, 2) of pixel centres, from -pad to size-1+pad."""
    w, h = camera.image_size
    us, vs = np.meshgrid(np.arange(-pad, w + pad, dtype=np.float64), np.arange(-pad, h + pad, dtype=np.float64))
    pix = np.stack([us.ravel(), vs.ravel()], axis=1).reshape(-1, 1, 2)
    # Inverting Brown-Conrady has no closed form: OpenCV iterates; run it to convergence so the rendered
    # edges sit where projectPoints puts the true corners (to well under 1e-3 px).
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14)
    norm = cv2.undistortPoints(pix, camera.camera_matrix, camera.dist_coeffs, criteria=criteria)
    return norm.reshape(h + 2 * pad, w + 2 * pad, 2)


class BoardRenderer:
    """Renders a board for one camera; the per-pixel ray map is computed once and reused for every pose."""

    def __init__(self, camera: CameraTruth, board: BoardTruth, optics: Optics | None = None) -> None:
        self.camera = camera
        self.board = board
        self.optics = optics or Optics()
        self._pad = 1
        self._rays = _pixel_rays(camera, self._pad)

    def _window(self, rvec: np.ndarray, tvec: np.ndarray) -> tuple[int, int, int, int]:
        """Pixel box (x0, y0, x1, y1), end exclusive, holding the sheet and its blur: only it is rendered."""
        w, h = self.camera.image_size
        o = self.outline_px(rvec, tvec)
        grow = 3.0 * self.optics.blur_px + 3.0
        x0 = int(np.clip(np.floor(o[:, 0].min() - grow), 0, w))
        y0 = int(np.clip(np.floor(o[:, 1].min() - grow), 0, h))
        x1 = int(np.clip(np.ceil(o[:, 0].max() + grow) + 1, 0, w))
        y1 = int(np.clip(np.ceil(o[:, 1].max() + grow) + 1, 0, h))
        return x0, y0, x1, y1

    def outline_px(self, rvec: np.ndarray, tvec: np.ndarray, per_edge: int = 64) -> np.ndarray:
        """The sheet's edge in the image, densely sampled (distortion bends straight edges)."""
        c = self.board.outline()
        s = np.linspace(0.0, 1.0, per_edge, endpoint=False)[:, None]
        edge = np.vstack([c[i] + s * (c[(i + 1) % 4] - c[i]) for i in range(4)])
        return project(self.camera, edge, rvec, tvec)

    def _rays_in(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """Rays at sub-pixel sample centres of a pixel box, interpolated from the pixel-centre map.

        The map from pixel to ray is smooth (its curvature is of order k1 / f^2), so bilinear
        interpolation between pixel centres is exact to ~1e-4 px.
        """
        n = self.optics.supersample
        x0, y0, x1, y1 = box
        p = self._pad
        src = self._rays[y0: y1 + 2 * p, x0: x1 + 2 * p]
        big = cv2.resize(src, (src.shape[1] * n, src.shape[0] * n), interpolation=cv2.INTER_LINEAR)
        # cv2.resize samples dst pixel j at src (j + 0.5) / n - 0.5: the sub-pixel centres of the source.
        return big[p * n: (p + y1 - y0) * n, p * n: (p + x1 - x0) * n].astype(np.float32)

    def _reflectance(self, rvec: np.ndarray, tvec: np.ndarray, box: tuple[int, int, int, int],
                     motion: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Scene brightness at every sub-pixel sample of `box`: squares, white margin, grey background.

        With `motion` (change of rvec and tvec over one frame readout), each sample row sees the pose
        at its own readout time: a rolling shutter and a board that moves.
        """
        o = self.optics
        rays = self._rays_in(box)
        if motion is None:
            hinv = _plane_to_board(rvec, tvec)[None, :, :]
        else:
            n = o.supersample
            h = self.camera.image_size[1]
            rows = box[1] + (np.arange(rays.shape[0]) + 0.5) / n - 0.5
            hinv = np.stack([_plane_to_board(rvec + f * motion[0], tvec + f * motion[1])
                             for f in rows / max(1, h - 1)])
        # One 3x3 per sample row (or one for all): broadcast its entries down the rows.
        c = [[hinv[:, i, j][:, None].astype(np.float32) for j in range(3)] for i in range(3)]
        x, y = rays[..., 0], rays[..., 1]
        bw = c[2][0] * x + c[2][1] * y + c[2][2]
        # The ray meets the plane in front of the camera only where the homogeneous scale is positive
        # (it is 1 / depth along the ray).
        ahead = bw > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            bx = (c[0][0] * x + c[0][1] * y + c[0][2]) / bw
            by = (c[1][0] * x + c[1][1] * y + c[1][2]) / bw
        # Anti-aliasing by area coverage: each sample is a small box whose footprint on the board is
        # |J| wide along each board axis (J: the local Jacobian of board mm per sample); a step edge
        # seen through a box is a linear ramp of that width. The edge position stays continuous, so a
        # rendered corner carries no quantisation bias from the sample grid.
        fx = np.abs(np.gradient(bx, axis=1)) + np.abs(np.gradient(bx, axis=0))
        fy = np.abs(np.gradient(by, axis=1)) + np.abs(np.gradient(by, axis=0))
        fx = np.where(np.isfinite(fx) & (fx > 0), fx, 1e-9)
        fy = np.where(np.isfinite(fy) & (fy > 0), fy, 1e-9)
        bx = np.where(ahead, bx, 1e9)
        by = np.where(ahead, by, 1e9)
        s = self.board.square_mm
        sx = _square_wave(bx / s, 2.0 * s / fx)
        sy = _square_wave(by / s, 2.0 * s / fy)
        in_squares = _inside(bx, -s, self.board.cols * s, fx) * _inside(by, -s, self.board.rows * s, fy)
        sheet = self.board.outline()
        on_sheet = _inside(bx, sheet[0, 0], sheet[1, 0], fx) * _inside(by, sheet[0, 1], sheet[2, 1], fy)
        # Square (i, j) is dark when i + j is even: the sign product of the two square waves is +1 there.
        dark = 0.5 + 0.5 * sx * sy
        out = o.background + (o.white - o.background) * on_sheet - (o.white - o.black) * dark * in_squares
        return out.astype(np.float32)

    def _expose(self, scene: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Optics blur, pixel integration and sensor noise: full-size high-resolution scene to uint8."""
        return self._noise(self._integrate(scene), rng)

    def _integrate(self, scene: np.ndarray) -> np.ndarray:
        """Blur by the point-spread function, then average each pixel's n x n samples."""
        o = self.optics
        n = o.supersample
        if o.blur_px > 0:
            scene = cv2.GaussianBlur(scene, (0, 0), sigmaX=o.blur_px * n, borderType=cv2.BORDER_REPLICATE)
        # INTER_AREA with an integer factor is the mean over each pixel's n x n samples.
        return cv2.resize(scene, (scene.shape[1] // n, scene.shape[0] // n),
                          interpolation=cv2.INTER_AREA).astype(np.float64)

    def _noise(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self.optics.noise > 0:
            img = img + rng.normal(0.0, self.optics.noise, size=img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def render(self, rvec: Sequence[float] | np.ndarray, tvec: Sequence[float] | np.ndarray,
               rng: np.random.Generator, *, motion_mm: Sequence[float] | np.ndarray | None = None,
               motion_rad: Sequence[float] | np.ndarray | None = None) -> RenderedView:
        """The board at pose (rvec, tvec): board frame to camera frame, mm and rad.

        `motion_mm` / `motion_rad`: how far the board moves (camera frame) and turns while a rolling
        shutter reads the frame out top to bottom; the view then fits no single pose, which is the
        kind of view a calibration must reject. Its `corners` are where each one was read out.
        """
        rv = np.asarray(rvec, dtype=np.float64).reshape(3)
        tv = np.asarray(tvec, dtype=np.float64).reshape(3)
        motion = None
        if motion_mm is not None or motion_rad is not None:
            motion = (np.asarray(motion_rad if motion_rad is not None else (0.0, 0.0, 0.0), dtype=np.float64),
                      np.asarray(motion_mm if motion_mm is not None else (0.0, 0.0, 0.0), dtype=np.float64))
        w, h = self.camera.image_size
        frame = np.full((h, w), self.optics.background, dtype=np.float64)
        box = self._window(rv, tv)
        if motion is not None:
            end = self._window(rv + motion[0], tv + motion[1])
            box = (min(box[0], end[0]), min(box[1], end[1]), max(box[2], end[2]), max(box[3], end[3]))
        x0, y0, x1, y1 = box
        if x1 > x0 and y1 > y0:
            frame[y0:y1, x0:x1] = self._integrate(self._reflectance(rv, tv, box, motion))
        obj = self.board.object_points()
        corners = project(self.camera, obj, rv, tv)
        if motion is not None:
            # Each corner is read out at the time its row is: a fixed point, found in a few rounds.
            for _ in range(4):
                f = np.clip(corners[:, 1] / max(1, h - 1), 0.0, 1.0)
                corners = np.vstack([project(self.camera, obj[i: i + 1], rv + fi * motion[0], tv + fi * motion[1])
                                     for i, fi in enumerate(f)])
        meta = {"moving": 1.0} if motion is not None else {}
        return RenderedView(image=self._noise(frame, rng), rvec=rv, tvec=tv, corners=corners, meta=meta)

    def render_empty(self, rng: np.random.Generator, *, kind: str = "clutter", clutter: int = 60) -> RenderedView:
        """A frame with no board.

        ``clutter``: textured background with dark and light rectangles and lines (many quads and
        edges). ``sensor_noise``: a dark scene at high gain, nothing but noise; this is the frame on
        which a full-size `findChessboardCorners` search takes seconds before it says "no board".
        """
        o = self.optics
        w, h = self.camera.image_size
        if kind == "sensor_noise":
            img = rng.normal((o.black + o.white) / 2.0, (o.white - o.black) / 4.0, size=(h, w))
            return RenderedView(image=np.clip(np.rint(img), 0, 255).astype(np.uint8), meta={"noise": 1.0})
        if kind != "clutter":
            raise ValueError(f"unknown empty-frame kind {kind!r}: clutter or sensor_noise")
        n = o.supersample
        coarse = rng.uniform(o.black, o.white, size=(max(2, h // 40), max(2, w // 40))).astype(np.float32)
        scene = cv2.resize(coarse, (w * n, h * n), interpolation=cv2.INTER_CUBIC)
        for _ in range(clutter):
            level = float(rng.choice([o.black, o.white]))
            x0, y0 = int(rng.integers(0, w * n)), int(rng.integers(0, h * n))
            sx, sy = int(rng.integers(4 * n, 60 * n)), int(rng.integers(4 * n, 60 * n))
            if rng.random() < 0.7:
                cv2.rectangle(scene, (x0, y0), (x0 + sx, y0 + sy), level, thickness=-1)
            else:
                cv2.line(scene, (x0, y0), (x0 + sx * 3, y0 - sy * 2), level, thickness=int(2 * n))
        return RenderedView(image=self._expose(np.clip(scene, 0, 255), rng))


def _plane_to_board(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    """The inverse of H = [r1 r2 t], which maps the board plane z = 0 to the normalised image plane
    (Zhang 2000, eq. 2)."""
    r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))
    hmat = np.column_stack([r[:, 0], r[:, 1], np.asarray(tvec, dtype=np.float64).ravel()])
    return np.linalg.inv(hmat)


def _ramp(x: np.ndarray) -> np.ndarray:
    return np.clip(x, -1.0, 1.0, out=x)


def _square_wave(u: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """(-1)^floor(u), box-filtered: a ramp across each edge; `gain` is 2 / footprint width in u units."""
    k = np.rint(u)
    ramp = _ramp((u - k) * gain)
    # (-1)^k: flip the ramp where the nearest edge index is odd.
    odd = (k.astype(np.int64) & 1).astype(bool)
    np.negative(ramp, out=ramp, where=odd)
    return ramp


def _inside(x: np.ndarray, lo: float, hi: float, width: np.ndarray) -> np.ndarray:
    """Coverage of the band lo <= x <= hi, box-filtered with footprint `width` (same units as x)."""
    return np.clip(0.5 + (x - lo) / width, 0.0, 1.0) * np.clip(0.5 + (hi - x) / width, 0.0, 1.0)


def random_pose(camera: CameraTruth, board: BoardTruth, rng: np.random.Generator, *,
                distance_mm: tuple[float, float], max_tilt_rad: float = 0.7,
                edge_margin_px: float = 12.0, tries: int = 500) -> tuple[np.ndarray, np.ndarray]:
    """A board pose with the whole sheet in view: random distance, tilt about an in-plane axis, roll.

    Tilt gives the views the foreshortening calibration needs (Zhang 2000, sec. 3: parallel views add
    no constraint on the intrinsics).
    """
    w, h = camera.image_size
    k = camera.camera_matrix
    centre = np.array([(board.cols - 1) * board.square_mm / 2.0, (board.rows - 1) * board.square_mm / 2.0, 0.0])
    sheet = board.outline()
    for _ in range(tries):
        z = rng.uniform(*distance_mm)
        axis_angle = rng.uniform(0.0, 2.0 * np.pi)
        tilt = rng.uniform(0.15, max_tilt_rad)
        roll = rng.uniform(-np.pi, np.pi) * 0.25
        tilt_r, _ = cv2.Rodrigues(np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0]) * tilt)
        roll_r, _ = cv2.Rodrigues(np.array([0.0, 0.0, roll]))
        r = tilt_r @ roll_r
        # Anywhere in the image: poses near the edges survive when the board is small enough there, which
        # is how an operator covers the corners of the image.
        target = np.array([rng.uniform(0.02 * w, 0.98 * w), rng.uniform(0.02 * h, 0.98 * h)])
        ray = np.linalg.solve(k, np.array([target[0], target[1], 1.0]))
        t = ray * z - r @ centre
        rvec, _ = cv2.Rodrigues(r)
        cam_pts = (r @ sheet.T).T + t
        if np.any(cam_pts[:, 2] <= 0):
            continue
        px = project(camera, sheet, rvec.ravel(), t)
        if (px[:, 0].min() >= edge_margin_px and px[:, 1].min() >= edge_margin_px
                and px[:, 0].max() <= w - 1 - edge_margin_px and px[:, 1].max() <= h - 1 - edge_margin_px):
            return rvec.ravel(), t
    raise ValueError("no board pose fits in the image: board too large for the distance range")


def calibration_set(camera: CameraTruth, board: BoardTruth, count: int, rng: np.random.Generator, *,
                    distance_mm: tuple[float, float], optics: Optics | None = None, empty: int = 0,
                    noise_frames: int = 0, moving: int = 0, moving_mm: float = 3.0,
                    max_tilt_rad: float = 0.7) -> list[RenderedView]:
    """What an operator brings back from commissioning, in shuffled order.

    `count` good board views at random poses; `moving` views in which the board moved `moving_mm`
    during the rolling-shutter readout; `empty` cluttered frames and `noise_frames` dark high-gain
    frames with no board.
    """
    renderer = BoardRenderer(camera, board, optics)
    views = [renderer.render(*random_pose(camera, board, rng, distance_mm=distance_mm, max_tilt_rad=max_tilt_rad),
                             rng) for _ in range(count)]
    for _ in range(moving):
        rvec, tvec = random_pose(camera, board, rng, distance_mm=distance_mm, max_tilt_rad=max_tilt_rad)
        direction = rng.normal(size=3)
        direction[2] *= 0.2
        views.append(renderer.render(rvec, tvec, rng, motion_mm=direction / np.linalg.norm(direction) * moving_mm))
    views += [renderer.render_empty(rng) for _ in range(empty)]
    views += [renderer.render_empty(rng, kind="sensor_noise") for _ in range(noise_frames)]
    order = rng.permutation(len(views))
    return [views[i] for i in order]


def point_set(camera: CameraTruth, board: BoardTruth, count: int, rng: np.random.Generator, *,
              distance_mm: tuple[float, float], noise_px: float,
              max_tilt_rad: float = 0.7) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Corner positions without rendering: (true, noisy with Gaussian sigma `noise_px`, object points)."""
    true, noisy, obj = [], [], []
    for _ in range(count):
        rvec, tvec = random_pose(camera, board, rng, distance_mm=distance_mm, max_tilt_rad=max_tilt_rad)
        c = project(camera, board.object_points(), rvec, tvec)
        true.append(c)
        noisy.append(c + rng.normal(0.0, noise_px, size=c.shape))
        obj.append(board.object_points())
    return true, noisy, obj


def stereo_calibration_set(left: CameraTruth, right: CameraTruth, rotation: np.ndarray, translation: np.ndarray,
                           board: BoardTruth, count: int, rng: np.random.Generator, *,
                           distance_mm: tuple[float, float], optics: Optics | None = None,
                           max_tilt_rad: float = 0.6, edge_margin_px: float = 12.0,
                           tries: int = 2000) -> list[tuple[RenderedView, RenderedView]]:
    """Board views seen by a rig at once: x_right = rotation @ x_left + translation (mm).

    Each pose keeps the whole sheet inside both images. The paper rig (002, sec. VI) is two parallel
    cameras 60 mm apart: rotation = I, translation = (-60, 0, 0).
    """
    r_rig = np.asarray(rotation, dtype=np.float64)
    t_rig = np.asarray(translation, dtype=np.float64).reshape(3)
    left_renderer = BoardRenderer(left, board, optics)
    right_renderer = BoardRenderer(right, board, optics)
    sheet = board.outline()
    w, h = right.image_size
    pairs: list[tuple[RenderedView, RenderedView]] = []
    for _ in range(tries):
        if len(pairs) == count:
            break
        rvec, tvec = random_pose(left, board, rng, distance_mm=distance_mm, max_tilt_rad=max_tilt_rad,
                                 edge_margin_px=edge_margin_px)
        r_left, _ = cv2.Rodrigues(rvec)
        r_right, _ = cv2.Rodrigues(r_rig @ r_left)
        t_right = r_rig @ tvec + t_rig
        px = project(right, sheet, r_right.ravel(), t_right)
        if (px[:, 0].min() < edge_margin_px or px[:, 1].min() < edge_margin_px
                or px[:, 0].max() > w - 1 - edge_margin_px or px[:, 1].max() > h - 1 - edge_margin_px):
            continue
        pairs.append((left_renderer.render(rvec, tvec, rng), right_renderer.render(r_right.ravel(), t_right, rng)))
    if len(pairs) < count:
        raise ValueError(f"only {len(pairs)} of {count} board poses fit in both cameras")
    return pairs
