"""Depth from the two laser spots on the board (paper 2.3.2): find the spots, turn their separation into
the camera-to-board distance through a calibration.

**Finding the spots.** A 650 nm spot adds mostly red light to whatever it falls on, and much more
of it than the diffuse LED light: its core saturates the red channel, and where it is brightest the
green and blue channels too (their filters leak at 650 nm), so the core turns white. A pixel is
laser-red when R clearly beats max(G, B); a blob of such pixels is filled (a white core inside a red
rim, or a pink-white spot on silkscreen inside its red fringe) and kept only if its red channel
saturates somewhere. Glare (white, with no red rim), a red LED or a brown capacitor in plain light
(red but far from saturated) and the mask's texture are therefore not spots. With a laser-off frame
of the same view, the finder works on the difference instead (background subtraction, paper 2.8).
Each spot's position is the centroid of its red light above the local background and a floor, to a
fraction of a pixel; its bias is measured on both image models in bench/pcb_accuracy.py.

**The physical model.** For a pinhole camera (focal length f, principal point c) looking
perpendicular at a flat board at depth Z, a beam leaving the point E (camera frame) in direction d
meets the board at X(Z) = E_x + (Z - E_z) d_x / d_z, so its image coordinate is

    u(Z) = f X(Z) / Z + c_x = f (E_x - E_z d_x / d_z) / Z + (f d_x / d_z + c_x) = a_u + b_u / Z

and likewise v(Z): each spot moves on a straight image line, affine in 1/Z. The separation of the
two spots is then Delta(Z) = A + B / Z with A = a_1 - a_0, B = b_1 - b_0, and for beams in a plane
through the optical axis its length is the familiar |a + b / Z| (for beams tilted toward the axis a
is negative). This is the triangulation relation of laser range sensors, depth inversely
proportional to the spots' parallax (F. Blais, "Review of 20 years of range sensor development",
J. Electronic Imaging 13(1), 2004, sec. 2). The calibration fits a and b per spot and image axis by
linear least squares in 1/Z, from images at known depths; a measurement projects the separation on B
to get 1/Z, and checks that each spot lies on its own line at that depth (spots anywhere else are
not the lasers'). The paper's straight line, depth = c0 + c1 * separation, is fitted alongside for
comparison only: it cannot follow a hyperbola over 200-400 mm.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from devices.params import ConfigError

FORMAT = "cell.laser_calibration"
VERSION = 1


class LaserDepthError(Exception):
    """The spots cannot give a depth. `code`: ``no_spot``, ``one_spot``, ``implausible``, ``bad_image``."""

    def __init__(self, code: str, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason


@dataclass(frozen=True, slots=True)
class SpotFinderSettings:
    """Thresholds of the spot finder, in 8-bit levels and pixels."""

    red_excess: int = 25         # R - max(G, B) of a laser-red pixel
    red_min: int = 90            # and its red level at least
    white_min: int = 235         # a saturated core: every channel at least this, touching red
    saturation_min: int = 230    # a laser spot's red channel (nearly) saturates somewhere
    merge_px: int = 6            # red pieces this close are one spot
    min_area_px: int = 3
    max_area_px: int = 4000
    border_px: int = 2           # a spot this close to the image edge is cut off: not measured
    max_candidates: int = 8
    # On a laser-off difference image only the lasers' light is left: lower levels, no saturation.
    difference_red_min: int = 25
    difference_white_min: int = 60
    # The centroid weighs the red light above `share` x the spot's peak (above its surroundings).
    # Without a laser-off frame the wings carry the surface's own red and its reflectance (a spot
    # astride silkscreen and mask looks brighter on the silkscreen), so only the core counts; on a
    # difference the wings are the lasers' light alone and keep speckle averaging out.
    core_share: float = 0.7
    difference_core_share: float = 0.1


@dataclass(frozen=True, slots=True)
class Spot:
    """One red spot: sub-pixel centre (OpenCV pixel-centre convention), size and brightness."""

    x: float
    y: float
    area_px: int
    peak: int                    # brightest red level
    strength: float              # sum of the centroid weights (brighter and larger spots rank first)

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)


def find_spots(image: np.ndarray, settings: SpotFinderSettings | None = None, *,
               background: np.ndarray | None = None,
               region: tuple[int, int, int, int] | None = None) -> list[Spot]:
    """Every laser-like red spot in a BGR image, strongest first.

    `background` is a laser-off frame of the same view: when given, it is subtracted first, so red
    parts and glare that are there without the lasers drop out (paper 2.8). `region` (x0, y0, x1,
    y1) limits the search to part of the image; positions stay in full-image pixels.
    """
    s = settings or SpotFinderSettings()
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise LaserDepthError("bad_image", f"expected an 8-bit BGR colour image, got shape {image.shape} "
                                           f"of {image.dtype}")
    h, w = image.shape[:2]
    x0, y0, x1, y1 = (0, 0, w, h) if region is None else (
        max(0, region[0]), max(0, region[1]), min(w, region[2]), min(h, region[3]))
    if x1 - x0 < 3 or y1 - y0 < 3:
        return []
    view = image[y0:y1, x0:x1]
    if background is not None:
        if background.shape != image.shape:
            raise LaserDepthError("bad_image", f"background frame is {background.shape}, image is {image.shape}")
        # The laser's own light: what is there with the lasers off drops out.
        view = cv2.subtract(view, background[y0:y1, x0:x1])
        red_min, white_min, saturation_min = s.difference_red_min, s.difference_white_min, 0
    else:
        red_min, white_min, saturation_min = s.red_min, s.white_min, s.saturation_min
    b, g, r = cv2.split(view)
    _, red = cv2.threshold(cv2.subtract(r, cv2.max(g, b)), s.red_excess - 1, 255, cv2.THRESH_BINARY)
    _, red_lvl = cv2.threshold(r, red_min - 1, 255, cv2.THRESH_BINARY)
    red = cv2.bitwise_and(red, red_lvl)
    _, white = cv2.threshold(cv2.min(cv2.min(r, g), b), white_min - 1, 255, cv2.THRESH_BINARY)
    if cv2.countNonZero(white):
        # A white core counts only inside or against a red rim.
        near_red = cv2.dilate(red, np.ones((5, 5), np.uint8))
        red = cv2.bitwise_or(red, cv2.bitwise_and(white, near_red))
    # Contours, not connected-component labelling: on a mostly empty mask they cost a tenth.
    contours, _ = cv2.findContours(red, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    boxes: list[tuple[int, int, int, int]] = []
    for contour in contours:
        cx_, cy_, cw_, ch_ = cv2.boundingRect(contour)
        boxes.append((cx_, cy_, cw_, ch_))
    spots: list[Spot] = []
    for bx, by, bw, bh in _merge_boxes(boxes, s.merge_px):
        if bw * bh < s.min_area_px or bw * bh > s.max_area_px:
            continue
        if (x0 + bx < s.border_px or y0 + by < s.border_px or x0 + bx + bw > w - s.border_px
                or y0 + by + bh > h - s.border_px):
            continue
        spot = _centroid(view, red, bx, by, bw, bh, s, s.difference_core_share if background is not None
                         else s.core_share)
        if spot is None or spot.peak < saturation_min:
            continue
        spots.append(Spot(spot.x + x0, spot.y + y0, spot.area_px, spot.peak, spot.strength))
    spots.sort(key=lambda sp: -sp.strength)
    return spots[: s.max_candidates]


def _merge_boxes(boxes: list[tuple[int, int, int, int]], gap: int) -> list[tuple[int, int, int, int]]:
    """Union boxes closer than `gap` px: the pieces of one spot's red fringe (on white silkscreen the
    red channel saturates around the spot and only a broken fringe stays red)."""
    merged = [list(b) for b in boxes]
    changed = True
    while changed and len(merged) > 1:
        changed = False
        out: list[list[int]] = []
        for box in merged:
            for other in out:
                if (box[0] <= other[0] + other[2] + gap and other[0] <= box[0] + box[2] + gap
                        and box[1] <= other[1] + other[3] + gap and other[1] <= box[1] + box[3] + gap):
                    x0, y0 = min(box[0], other[0]), min(box[1], other[1])
                    x1 = max(box[0] + box[2], other[0] + other[2])
                    y1 = max(box[1] + box[3], other[1] + other[3])
                    other[:] = [x0, y0, x1 - x0, y1 - y0]
                    changed = True
                    break
            else:
                out.append(box)
        merged = out
    return [(b[0], b[1], b[2], b[3]) for b in merged]


def _centroid(image: np.ndarray, red: np.ndarray, bx: int, by: int, bw: int, bh: int,
              s: SpotFinderSettings, core_share: float) -> Spot | None:
    """Centre of the red light a spot adds, over the convex hull of its red pixels.

    The hull fills a white core inside its red rim and closes a broken fringe. The weight is the
    red level above the median of a ring just outside the hull (the surface the spot lies on, so a
    bright pad or silkscreen next to the spot does not pull its centre), less `core_share` of the
    spot's peak; a saturated core weighs as a flat top, symmetric about the beam's axis.

    On a laser-off difference the share is a tenth: that drops the speckled wings and the
    sub-surface halo, where noise outweighs the laser's light, and keeps the rest. Without one the
    wings also carry the surface's own red, and the laser's light there is scaled by each
    surface's reflectance (a spot astride silkscreen, 0.85 at 650 nm, and solder mask, 0.3, is
    brighter on the silkscreen), which no single background level removes; the core, where the
    beam's light is many times the surface's, is far less moved by either. Measured on both image
    models over 200-400 mm against where each beam's axis meets the board (bench/pcb_accuracy.py,
    ``spot_centres_without_background``; 88 spots each), a share of 0.7 instead of 0.1 took the mean
    centre error on the second model from 0.32 to 0.23 px (silkscreen 1.26 to 0.57 px) and its
    worst from 2.3 to 1.0 px; on the own model the mean went from 0.07 to 0.09 px (its worst spot,
    astride mask and silkscreen, 2.2 to 1.9 px). A higher share leaves too few pixels against
    speckle (0.95: 0.31 px mean on the second model).
    """
    pad = 4
    h, w = image.shape[:2]
    xa, ya, xb, yb = max(0, bx - pad), max(0, by - pad), min(w, bx + bw + pad), min(h, by + bh + pad)
    pts = cv2.findNonZero(red[by:by + bh, bx:bx + bw])
    if pts is None:
        return None
    blob = np.zeros((yb - ya, xb - xa), np.uint8)
    hull = cv2.convexHull(pts + np.array([bx - xa, by - ya], np.int32))
    cv2.fillConvexPoly(blob, hull, 1)
    area = int(cv2.countNonZero(blob))
    if area < s.min_area_px or area > s.max_area_px:
        return None
    win = image[ya:yb, xa:xb]
    bright = win[:, :, 2].astype(np.float32)
    support = cv2.dilate(blob, np.ones((3, 3), np.uint8)) > 0
    ring = ~(cv2.dilate(blob, np.ones((5, 5), np.uint8)) > 0)
    bg = float(np.median(bright[ring])) if ring.any() else float(bright.min())
    above = np.maximum(bright - bg, 0.0)
    above = np.maximum(above - core_share * float(above[support].max()), 0.0)
    weight = np.where(support, above, 0.0)
    total = float(weight.sum())
    if total <= 0:
        return None
    ys, xs = np.mgrid[ya:yb, xa:xb]
    cx = float((weight * xs).sum() / total)
    cy = float((weight * ys).sum() / total)
    peak = int(win[:, :, 2][blob > 0].max())
    return Spot(cx, cy, area, peak, total)


# -- calibration ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DepthReading:
    """One depth measurement: the physical model's depth, the spots and how well they fit."""

    depth_mm: float
    spots_px: tuple[tuple[float, float], tuple[float, float]]
    separation_px: float
    line_residual_px: float       # farthest spot from its calibrated line
    depth_linear_mm: float        # the paper's straight-line fit, for comparison

    def as_json(self) -> dict[str, Any]:
        return {"depth_mm": self.depth_mm, "spots_px": [list(p) for p in self.spots_px],
                "separation_px": self.separation_px, "line_residual_px": self.line_residual_px,
                "depth_linear_mm": self.depth_linear_mm}


@dataclass(frozen=True)
class LaserCalibration:
    """Each spot's image line p_i(Z) = a_i + b_i / Z, the paper's line for comparison, and limits."""

    a_px: tuple[tuple[float, float], tuple[float, float]]
    b_px_mm: tuple[tuple[float, float], tuple[float, float]]
    depth_range_mm: tuple[float, float]
    image_size: tuple[int, int]
    linear: tuple[float, float]                 # depth = c0 + c1 * signed separation
    line_tolerance_px: float = 25.0
    depth_margin_mm: float = 25.0
    fit: dict[str, float] = field(default_factory=dict)
    samples: tuple[tuple[float, tuple[float, float], tuple[float, float]], ...] = ()

    # -- the model ---------------------------------------------------------------------------------
    @property
    def sep_a(self) -> np.ndarray:
        return np.subtract(self.a_px[1], self.a_px[0])

    @property
    def sep_b(self) -> np.ndarray:
        return np.subtract(self.b_px_mm[1], self.b_px_mm[0])

    def signed_separation(self, p0: Sequence[float], p1: Sequence[float]) -> float:
        """Separation along the direction the spots part in as depth changes (px)."""
        b = self.sep_b
        return float(np.dot(np.subtract(p1, p0), b) / np.linalg.norm(b))

    def inverse_depth(self, p0: Sequence[float], p1: Sequence[float]) -> float:
        """1/Z from the separation, least squares on Delta = A + B w."""
        b = self.sep_b
        return float(np.dot(np.subtract(np.subtract(p1, p0), self.sep_a), b) / np.dot(b, b))

    def depth(self, p0: Sequence[float], p1: Sequence[float]) -> float:
        w = self.inverse_depth(p0, p1)
        return math.inf if w <= 0 else 1.0 / w

    def depth_linear(self, p0: Sequence[float], p1: Sequence[float]) -> float:
        return self.linear[0] + self.linear[1] * self.signed_separation(p0, p1)

    def expected_spots(self, depth_mm: float) -> np.ndarray:
        """(2, 2) image positions of the two spots on a flat board at `depth_mm`."""
        return np.asarray(self.a_px) + np.asarray(self.b_px_mm) / depth_mm

    def search_region(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1): where the spots can be over the calibrated depths, with the tolerances."""
        lo, hi = self.depth_range_mm
        near, far = max(1.0, lo - self.depth_margin_mm), hi + self.depth_margin_mm
        pts = np.concatenate([self.expected_spots(near), self.expected_spots(far)])
        m = 2.0 * self.line_tolerance_px
        w, h = self.image_size
        return (max(0, int(pts[:, 0].min() - m)), max(0, int(pts[:, 1].min() - m)),
                min(w, math.ceil(pts[:, 0].max() + m) + 1), min(h, math.ceil(pts[:, 1].max() + m) + 1))

    def line_residual(self, p0: Sequence[float], p1: Sequence[float], depth_mm: float) -> float:
        exp = self.expected_spots(depth_mm)
        return float(max(np.hypot(*(np.subtract(p0, exp[0]))), np.hypot(*(np.subtract(p1, exp[1])))))

    # -- file --------------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT, "version": VERSION, "model": "inverse_depth",
            "image_size": list(self.image_size),
            "depth_range_mm": list(self.depth_range_mm),
            "spots": [{"a_px": list(self.a_px[i]), "b_px_mm": list(self.b_px_mm[i])} for i in (0, 1)],
            "linear": {"intercept_mm": self.linear[0], "slope_mm_per_px": self.linear[1]},
            "plausibility": {"line_tolerance_px": self.line_tolerance_px,
                             "depth_margin_mm": self.depth_margin_mm},
            "fit": dict(self.fit),
            "samples": [{"depth_mm": d, "spots_px": [list(p0), list(p1)]} for d, p0, p1 in self.samples],
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=2) + "\n", encoding="utf-8")


def load_calibration(path: str | Path) -> LaserCalibration:
    """Read a calibration file; a bad one raises `ConfigError` naming the file, line and key."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read laser calibration: {exc.strerror or exc}", path=p) from None
    except UnicodeDecodeError:
        raise ConfigError("not a text file (expected a JSON laser calibration)", path=p) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not valid JSON: {exc.msg} (column {exc.colno})", path=p, line=exc.lineno) from None
    return calibration_from_json(data, source=p)


def calibration_from_json(data: Any, *, source: str | Path = "<calibration>") -> LaserCalibration:
    def bad(key: str, message: str) -> ConfigError:
        return ConfigError(f"{key}: {message}", path=source)

    def number(value: Any, key: str, *, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise bad(key, f"expected a finite number, got {value!r}")
        if positive and value <= 0:
            raise bad(key, f"expected a positive number, got {value!r}")
        return float(value)

    def pair(value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            raise bad(key, f"expected 2 numbers, got {value!r}")
        return (number(value[0], f"{key}[0]"), number(value[1], f"{key}[1]"))

    def table(value: Any, key: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise bad(key, f"expected an object, got {type(value).__name__}")
        return value

    top = table(data, "<top level>")
    if top.get("format") != FORMAT:
        raise bad("format", f"expected {FORMAT!r}, got {top.get('format')!r} (not a laser calibration)")
    if top.get("version") != VERSION:
        raise bad("version", f"expected {VERSION}, got {top.get('version')!r}")
    if top.get("model") != "inverse_depth":
        raise bad("model", f"expected 'inverse_depth', got {top.get('model')!r}")
    for key in ("image_size", "depth_range_mm", "spots", "linear"):
        if key not in top:
            raise bad(key, "missing (required)")
    size = pair(top["image_size"], "image_size")
    if size[0] < 1 or size[1] < 1 or size[0] != int(size[0]) or size[1] != int(size[1]):
        raise bad("image_size", f"expected two positive integers, got {top['image_size']!r}")
    lo, hi = pair(top["depth_range_mm"], "depth_range_mm")
    if not 0 < lo < hi:
        raise bad("depth_range_mm", f"expected 0 < near < far, got {top['depth_range_mm']!r}")
    spots = top["spots"]
    if not isinstance(spots, list) or len(spots) != 2:
        raise bad("spots", f"expected a list of 2 spot lines, got {spots!r}")
    a: list[tuple[float, float]] = []
    b: list[tuple[float, float]] = []
    for i, spot in enumerate(spots):
        spot = table(spot, f"spots[{i}]")
        for key in ("a_px", "b_px_mm"):
            if key not in spot:
                raise bad(f"spots[{i}].{key}", "missing (required)")
        a.append(pair(spot["a_px"], f"spots[{i}].a_px"))
        b.append(pair(spot["b_px_mm"], f"spots[{i}].b_px_mm"))
    if math.hypot(b[1][0] - b[0][0], b[1][1] - b[0][1]) < 1e-6:
        raise bad("spots", "the two spot lines are parallel: their separation does not change with depth")
    lin = table(top["linear"], "linear")
    for key in ("intercept_mm", "slope_mm_per_px"):
        if key not in lin:
            raise bad(f"linear.{key}", "missing (required)")
    linear = (number(lin["intercept_mm"], "linear.intercept_mm"), number(lin["slope_mm_per_px"],
                                                                       "linear.slope_mm_per_px"))
    plaus = table(top.get("plausibility", {}), "plausibility")
    tol = number(plaus.get("line_tolerance_px", 25.0), "plausibility.line_tolerance_px", positive=True)
    margin = number(plaus.get("depth_margin_mm", 0.1 * (hi - lo)), "plausibility.depth_margin_mm")
    fit = table(top.get("fit", {}), "fit")
    fit_values = {str(k): number(v, f"fit.{k}") for k, v in fit.items()}
    samples_raw = top.get("samples", [])
    if not isinstance(samples_raw, list):
        raise bad("samples", "expected a list")
    samples = []
    for i, smp in enumerate(samples_raw):
        smp = table(smp, f"samples[{i}]")
        d = number(smp.get("depth_mm"), f"samples[{i}].depth_mm", positive=True)
        pts = smp.get("spots_px")
        if not isinstance(pts, list) or len(pts) != 2:
            raise bad(f"samples[{i}].spots_px", "expected 2 points")
        samples.append((d, pair(pts[0], f"samples[{i}].spots_px[0]"), pair(pts[1], f"samples[{i}].spots_px[1]")))
    return LaserCalibration((a[0], a[1]), (b[0], b[1]), (lo, hi), (int(size[0]), int(size[1])), linear,
                            tol, margin, fit_values, tuple(samples))


def fit_calibration(samples: Sequence[tuple[float, Sequence[float], Sequence[float]]], *,
                    image_size: tuple[int, int], line_tolerance_px: float = 25.0,
                    depth_margin_mm: float | None = None) -> LaserCalibration:
    """Fit each spot's line a + b / Z from (depth, spot 0, spot 1) samples, and the paper's line.

    The samples' spots must already be in a consistent order (spot 0 is the same laser everywhere).
    """
    if len(samples) < 3:
        raise ValueError(f"a laser calibration needs at least 3 depths, got {len(samples)}")
    depths = np.array([float(s[0]) for s in samples])
    if np.any(~np.isfinite(depths)) or np.any(depths <= 0):
        raise ValueError("calibration depths must be positive numbers (mm)")
    if len(np.unique(np.round(depths, 6))) < 3:
        raise ValueError("a laser calibration needs at least 3 different depths")
    p = np.array([[s[1], s[2]] for s in samples], float)        # (n, 2 spots, 2 coords)
    w = 1.0 / depths
    design = np.column_stack([np.ones_like(w), w])
    coef, *_ = np.linalg.lstsq(design, p.reshape(len(w), 4), rcond=None)   # (2, 4): rows a, b
    a = coef[0].reshape(2, 2)
    b = coef[1].reshape(2, 2)
    lo, hi = float(depths.min()), float(depths.max())
    margin = depth_margin_mm if depth_margin_mm is not None else 0.1 * (hi - lo)
    provisional = LaserCalibration(((a[0, 0], a[0, 1]), (a[1, 0], a[1, 1])),
                                   ((b[0, 0], b[0, 1]), (b[1, 0], b[1, 1])),
                                   (lo, hi), image_size, (0.0, 0.0), line_tolerance_px, margin)
    if np.linalg.norm(provisional.sep_b) < 1e-6:
        raise ValueError("the spots' separation does not change with depth: check the depths and images")
    sep = np.array([provisional.signed_separation(s[1], s[2]) for s in samples])
    lin, *_ = np.linalg.lstsq(np.column_stack([np.ones_like(sep), sep]), depths, rcond=None)
    est = np.array([provisional.depth(s[1], s[2]) for s in samples])
    est_lin = lin[0] + lin[1] * sep
    pred = np.asarray(a)[None] + np.asarray(b)[None] / depths[:, None, None]
    fit = {
        "samples": float(len(samples)),
        "rms_mm": float(np.sqrt(np.mean((est - depths) ** 2))),
        "max_mm": float(np.max(np.abs(est - depths))),
        "linear_rms_mm": float(np.sqrt(np.mean((est_lin - depths) ** 2))),
        "linear_max_mm": float(np.max(np.abs(est_lin - depths))),
        "line_rms_px": float(np.sqrt(np.mean(np.sum((pred - p) ** 2, axis=2)))),
    }
    return LaserCalibration(provisional.a_px, provisional.b_px_mm, (lo, hi), image_size,
                            (float(lin[0]), float(lin[1])), line_tolerance_px, margin, fit,
                            tuple((float(d), (float(q[0][0]), float(q[0][1])), (float(q[1][0]), float(q[1][1])))
                                  for d, q in zip(depths, p)))


def order_spot_pairs(pairs: Sequence[tuple[float, tuple[float, float], tuple[float, float]]]
                     ) -> list[tuple[float, tuple[float, float], tuple[float, float]]]:
    """Give every (depth, spot, spot) sample the same laser order, following each spot along depth.

    The nearest depth is ordered left to right (then top to bottom); each next depth takes the order
    closest to where each spot's line, extrapolated in 1/Z from the depths before, puts it. This
    keeps the identity even where the beams pass each other within the range.
    """
    ordered = sorted(pairs, key=lambda s: s[0])
    out: list[tuple[float, tuple[float, float], tuple[float, float]]] = []
    for depth, p, q in ordered:
        if not out:
            first = (p, q) if (p[0], p[1]) <= (q[0], q[1]) else (q, p)
            out.append((depth, first[0], first[1]))
            continue
        if len(out) == 1:
            pred = np.array([out[0][1], out[0][2]])
        else:
            (d0, a0, b0), (d1, a1, b1) = out[-2], out[-1]
            w0, w1, w = 1.0 / d0, 1.0 / d1, 1.0 / depth
            t = (w - w1) / (w1 - w0) if w1 != w0 else 0.0
            pred = np.array([np.add(a1, t * np.subtract(a1, a0)), np.add(b1, t * np.subtract(b1, b0))])
        keep = np.linalg.norm(np.subtract(p, pred[0])) + np.linalg.norm(np.subtract(q, pred[1]))
        swap = np.linalg.norm(np.subtract(q, pred[0])) + np.linalg.norm(np.subtract(p, pred[1]))
        out.append((depth, p, q) if keep <= swap else (depth, q, p))
    return out


def calibrate_from_images(images: Sequence[np.ndarray], depths: Sequence[float], *,
                          settings: SpotFinderSettings | None = None,
                          names: Sequence[str] | None = None, **fit_options: Any) -> LaserCalibration:
    """Calibrate from images of a flat board at known depths (one per depth, two spots in each)."""
    if len(images) != len(depths):
        raise ValueError(f"{len(images)} images but {len(depths)} depths: give one depth per image")
    labels = list(names) if names is not None else [f"image {i + 1}" for i in range(len(images))]
    pairs = []
    size: tuple[int, int] | None = None
    for label, image, depth in zip(labels, images, depths):
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise ValueError(f"{label}: image is {w}x{h}, the first one is {size[0]}x{size[1]}")
        try:
            spots = find_spots(image, settings)
        except LaserDepthError as exc:
            raise ValueError(f"{label}: {exc.reason}") from None
        if len(spots) != 2:
            raise ValueError(f"{label}: found {len(spots)} laser spot(s), expected 2 (calibrate on a plain "
                             "surface with both spots in view)")
        pairs.append((float(depth), spots[0].xy, spots[1].xy))
    assert size is not None
    return fit_calibration(order_spot_pairs(pairs), image_size=size, **fit_options)


# -- measuring --------------------------------------------------------------------------------------

def measure_depth(image: np.ndarray, calibration: LaserCalibration, settings: SpotFinderSettings | None = None,
                  *, background: np.ndarray | None = None) -> DepthReading:
    """Depth from the two spots; raise `LaserDepthError` with the reason when there is none."""
    h, w = image.shape[:2]
    if (w, h) != tuple(calibration.image_size):
        raise LaserDepthError("bad_image", f"image is {w}x{h} but the calibration is for "
                                           f"{calibration.image_size[0]}x{calibration.image_size[1]}")
    # The spots can only be on their lines: look there first (a tenth of the frame), and look at
    # the whole frame only to say what is wrong when that finds no pair.
    spots = find_spots(image, settings, background=background, region=calibration.search_region())
    if len(spots) >= 2:
        found = _best_pair(spots, calibration)
        if found is not None and found[0] <= calibration.line_tolerance_px:
            return _reading(found, calibration)
    spots = find_spots(image, settings, background=background)
    if not spots:
        raise LaserDepthError("no_spot", "no laser spot in the image (lasers off, or the beams miss the "
                                         "board or fall on a dark part)")
    if len(spots) == 1:
        raise LaserDepthError("one_spot", f"only one laser spot, at ({spots[0].x:.1f}, {spots[0].y:.1f}) px "
                                          "(the other is off the board, on a dark part or out of view)")
    lo, hi = calibration.depth_range_mm
    margin = calibration.depth_margin_mm
    best = _best_pair(spots, calibration)
    where = ", ".join(f"({sp.x:.0f}, {sp.y:.0f})" for sp in spots)
    if best is not None and best[0] <= calibration.line_tolerance_px:
        return _reading(best, calibration)
    # Say what is wrong: spots on their lines but at a depth outside the calibration, or not on them.
    anywhere = _best_pair(spots, calibration, in_range=False)
    if anywhere is not None and anywhere[0] <= calibration.line_tolerance_px:
        raise LaserDepthError("implausible", f"spots at {where} px read {anywhere[1]:.0f} mm, outside the "
                                             f"calibrated {lo:g}-{hi:g} mm (+-{margin:g} mm)")
    off = min(b[0] for b in (best, anywhere) if b is not None) if (best or anywhere) else math.inf
    raise LaserDepthError("implausible", f"spots at {where} px are not where the lasers can put them: the "
                                         f"best pair is {off:.1f} px off its lines (tolerance "
                                         f"{calibration.line_tolerance_px:g} px)")


def _best_pair(spots: Sequence[Spot], calibration: LaserCalibration, *,
               in_range: bool = True) -> tuple[float, float, Spot, Spot] | None:
    """The (line residual, depth, spot 0, spot 1) of the ordered pair that fits the lines best,
    among the pairs that read a depth within the calibration (any positive depth if not `in_range`)."""
    lo, hi = calibration.depth_range_mm
    margin = calibration.depth_margin_mm
    best: tuple[float, float, Spot, Spot] | None = None
    for i in range(len(spots)):
        for j in range(len(spots)):
            if i == j:
                continue
            p0, p1 = spots[i].xy, spots[j].xy
            depth = calibration.depth(p0, p1)
            if not math.isfinite(depth) or (in_range and not lo - margin <= depth <= hi + margin):
                continue
            res = calibration.line_residual(p0, p1, depth)
            if best is None or res < best[0]:
                best = (res, depth, spots[i], spots[j])
    return best


def _reading(found: tuple[float, float, Spot, Spot], calibration: LaserCalibration) -> DepthReading:
    res, depth, s0, s1 = found
    sep = float(math.hypot(s1.x - s0.x, s1.y - s0.y))
    return DepthReading(depth, (s0.xy, s1.xy), sep, res, calibration.depth_linear(s0.xy, s1.xy))
