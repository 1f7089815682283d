"""Accuracy and speed of the part vision on rendered images with known truth.

    python bench/vision_accuracy.py [--json] [--quick] [--seed N]

Measure: the QC station's fixed camera (Mako G-125B, 1292 x 964 px, 0.1 mm/px) over the backlight
(and some frames of a bright part on a dark field), every catalog part of ``trees/qc_parts.toml``
at a random pose, with exact area coverage, a Gaussian PSF of 0.6-1.6 px, read and shot noise,
uneven illumination, and defects: overall dimensions off by 0.2-1.5 mm, hole diameters off,
missing and extra holes, asymmetric parts upside down, shapes the catalog does not know. Locate:
the flange camera (1280 x 720, ~0.25 mm/px) with one to three parts per frame, half the frames
mapped through a homography to the table frame instead of a plain scale. Every figure is given for
both image models (``own``: worlds/imaging/render.py; ``independent``: worlds/imaging/camera_model) on the
same scenes; the catalog gets issue 19's asymmetric L on top of the station's parts.

Ours runs side by side with a plain threshold-and-contour baseline (the paper's method without the
sub-pixel work: Otsu threshold, pixel contours, moments, minimum enclosing circles for holes, Hu
moments to name the part) on the same frames, and both are printed next to the published figures:
seed 004 (Table 3-5) reached 0.031 mm mean absolute error on hole diameters with a backlight and
0.325 mm without (the means over its two series); the SCARA study (seed 001) positioned parts to
(0.314, 0.155) mm. Timings are per call on one core (``cv2.setNumThreads(1)``): the median wall
time, and the median CPU time of the calling thread, which a busy machine inflates less.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from algo import polygon
from algo.vision import flipped
from algo.vision import measure as vm
from algo.vision.locate import LocateResult, locate
from algo.vision.plane import ImagePlane
from catalog.parts import Catalog, HoleSpec, PartGeometry, PartSpec
from worlds.imaging.camera_model import parts_image
from worlds.imaging.render import FLANGE_WORKING_HEIGHT_MM, CameraView, Lighting, Optics, PlacedPart, render

ROOT = Path(__file__).resolve().parents[1]
CATALOG = ROOT / "trees" / "qc_parts.toml"
# Issue 19's asymmetric L (unequal arms, principal axes far from its edges), added to the station's
# catalog for the benchmark: its extents are set by corners, which blur and fillets round.
EXTRA_PARTS = """
[parts.l_unequal]
outline_mm = [[0, 0], [20, 0], [20, 30], [70, 30], [70, 50], [0, 50]]
holes = [{ x_mm = 44.964, y_mm = 39.984, diameter_mm = 8 }, { x_mm = 10.036, y_mm = 25.016, diameter_mm = 8 }]
tolerance_mm = 0.6
hole_tolerance_mm = 0.3
"""
Renderer = Callable[[CameraView, Sequence[PlacedPart], Lighting, Optics, np.random.Generator], np.ndarray]
# Both image models, on the same scenes (own: worlds/imaging/render.py; independent: worlds/imaging/camera_model).
IMAGE_MODELS: dict[str, Renderer] = {"own": render, "independent": parts_image.render}
BAND_MM = 0.05

PAPER = {
    "hole_diameter_mean_abs_error_mm_with_backlight": 0.031,
    "hole_diameter_mean_abs_error_mm_without_backlight": 0.325,
    "scara_locate_mean_error_mm_xy": [0.314, 0.155],
    "source": "seed 004 Tables 3-5 (UR5 QC station, Mako G-125B); seed 001 (SCARA pick-and-place)",
}
TARGETS = {
    "hole_diameter_mean_abs_error_mm": 0.005,
    "width_height_mean_abs_error_mm": 0.005,
    "locate_centroid_mean_error_mm": 0.03,
    "locate_angle_mean_error_deg": 0.05,
    "locate_centroid_worst_mm": 0.2,
    "locate_angle_worst_deg": 1.0,
    "verdict_accuracy_outside_band": 1.0,
    "measure_median_ms": 10.0,
    "locate_median_ms": 10.0,
}


# -- scenes --------------------------------------------------------------------------------------
def unknown_shapes(catalog: Catalog) -> list[PartGeometry]:
    """Parts the catalog does not describe (some close to a catalog part on purpose)."""
    bracket_holes = catalog["bracket"].holes if "bracket" in catalog else ()
    ngon = [[30 * math.cos(a), 30 * math.sin(a)] for a in np.arange(6) * math.pi / 3]
    return [
        PartGeometry.unknown([[0, 0], [60, 0], [30, 50]], [HoleSpec(30, 18, 8)]),
        PartGeometry.unknown(ngon, [HoleSpec(0, 0, 10)]),
        # The bracket with one corner broken off: Hu moments barely see it, the outline does.
        PartGeometry.unknown([[0, 0], [60, 0], [60, 34], [54, 34], [54, 40], [0, 40]], bracket_holes),
        PartGeometry.unknown([[0, 0], [60, 0], [60, 15], [40, 15], [40, 50], [20, 50], [20, 15], [0, 15]]),
        # A plate of the bracket's kind but 55 x 42: the same area within 4 %.
        PartGeometry.unknown([[0, 0], [55, 0], [55, 42], [0, 42]], bracket_holes),
        PartGeometry.unknown([[0, 0], [50, 0], [50, 20], [35, 20], [35, 45], [15, 45], [15, 20], [0, 20]],
                             [HoleSpec(25, 10, 6)]),
    ]


@dataclass
class Truth:
    """What a rendered measure frame really shows."""

    part: str | None
    width: float
    height: float
    holes: dict[int, float]            # drawn index -> true diameter (present holes only)
    hole_xy: dict[int, tuple[float, float]]  # drawn index -> true centre, part frame
    reasons: tuple[str, ...]
    in_band: bool
    kind: str


def _defective(spec: PartSpec, rng: np.random.Generator, unknowns: Sequence[PartGeometry]
               ) -> tuple[PartGeometry, str]:
    kind = rng.choice(["good", "good", "good", "width", "height", "hole_diameter", "hole_missing",
                       "hole_extra", "unknown", "flipped"])
    g = spec.nominal
    if kind == "flipped":
        # Upside down: the mirror image, which only an asymmetric part shows.
        return (flipped.mirrored(spec).nominal, "flipped") if flipped.is_chiral(spec) else (g, "good")
    w, h = g.extents()
    round_part = spec.circle_diameter_mm is not None
    if kind == "unknown":
        return unknowns[int(rng.integers(len(unknowns)))], "unknown"
    if kind == "good":
        # Good parts are not perfect: small deviations well inside the tolerances.
        dw, dh = rng.uniform(-0.15, 0.15, 2)
        g = g.resized(w + dw, w + dw) if round_part else g.resized(w + dw, h + dh)
        for j, hole in enumerate(spec.holes):
            g = g.with_hole_diameter(j, hole.diameter_mm + rng.uniform(-0.1, 0.1))
        return g, "good"
    if kind in ("width", "height"):
        delta = rng.uniform(0.2, 1.5) * rng.choice([-1.0, 1.0])
        if round_part:
            return g.resized(w + delta, w + delta), "diameter"
        return (g.resized(w + delta, h), kind) if kind == "width" else (g.resized(w, h + delta), kind)
    if not spec.holes:
        return g, "good"
    j = int(rng.integers(len(spec.holes)))
    if kind == "hole_diameter":
        delta = rng.uniform(0.1, 1.0) * rng.choice([-1.0, 1.0])
        return g.with_hole_diameter(j, spec.holes[j].diameter_mm + delta), kind
    if kind == "hole_missing":
        return g.without_hole(j), kind
    return g.with_extra_hole(_free_spot(g, rng)), kind


def _free_spot(g: PartGeometry, rng: np.random.Generator) -> HoleSpec:
    """A hole of 3-6 mm where the material is whole: 2 mm from the edges and from other holes."""
    lo, hi = g.outline_mm.min(axis=0), g.outline_mm.max(axis=0)
    for _ in range(500):
        d = rng.uniform(3.0, 6.0)
        x, y = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
        p = np.array([[x, y]])
        if not polygon.contains(g.outline_mm, p)[0]:
            continue
        if polygon.boundary_distance(g.outline_mm, p)[0] < 0.5 * d + 2.0:
            continue
        if any(math.hypot(x - hl.x_mm, y - hl.y_mm) < 0.5 * (d + hl.diameter_mm) + 2.0 for hl in g.holes):
            continue
        return HoleSpec(float(x), float(y), float(d))
    raise RuntimeError("no room for an extra hole")


def _truth(spec: PartSpec, g: PartGeometry, kind: str) -> Truth:
    if g.name is None:
        return Truth(None, *g.extents(), {}, {}, (vm.UNKNOWN_SHAPE,), False, kind)
    w, h = g.extents()
    near: list[float] = [abs(w - spec.width_mm) - spec.tolerance_mm, abs(h - spec.height_mm) - spec.tolerance_mm]
    present: dict[int, float] = {}
    where: dict[int, tuple[float, float]] = {}
    for hole in g.holes:
        for j, drawn in enumerate(spec.holes):
            if math.hypot(hole.x_mm - drawn.x_mm, hole.y_mm - drawn.y_mm) < 3.0 and j not in present:
                present[j] = hole.diameter_mm
                where[j] = (hole.x_mm, hole.y_mm)
                break
    reasons = [vm.FLIPPED] if kind == "flipped" else []
    if near[0] > 0:
        reasons.append(vm.WIDTH_OUT)
    if near[1] > 0:
        reasons.append(vm.HEIGHT_OUT)
    if len(present) < len(spec.holes):
        reasons.append(vm.HOLE_MISSING)
    if len(g.holes) > len(present):
        reasons.append(vm.HOLE_EXTRA)
    hole_near = [abs(d - spec.holes[j].diameter_mm) - spec.hole_tolerance_mm for j, d in present.items()]
    if any(v > 0 for v in hole_near):
        reasons.append(vm.HOLE_DIAMETER_OUT)
    in_band = any(abs(v) < BAND_MM for v in near + hole_near)
    return Truth(spec.name, w, h, present, where, tuple(reasons), in_band, kind)


def _hole_errors(truth: Truth, holes: Sequence[tuple[tuple[float, float], float]], placed: PlacedPart,
                 view: CameraView) -> list[float]:
    """Measured minus true diameter per hole, each measured hole paired with the true one it sits on.

    Pairing goes by where the holes are in the image, not by the catalog index the vision gave them:
    on a part with k-fold symmetry (the disc's four equal holes) the index is only defined up to
    that symmetry, the hole itself is not.
    """
    if not truth.hole_xy or not holes:
        return []
    keys = list(truth.hole_xy)
    true_mm = polygon.transform(np.array([truth.hole_xy[k] for k in keys]), placed.angle_rad,
                                (placed.x_mm, placed.y_mm))
    true_px = view.to_px(true_mm)
    out = []
    for centre_px, diameter in holes:
        d = np.hypot(*(true_px - np.array(centre_px)).T)
        j = int(d.argmin())
        if d[j] < 2.0 / view.mm_per_px:
            out.append(diameter - truth.holes[keys[j]])
    return out


def _random_optics(rng: np.random.Generator) -> Optics:
    return Optics(blur_sigma_px=float(rng.uniform(0.6, 1.6)), read_noise_dn=float(rng.uniform(1.0, 3.0)),
                  shot_noise_gain=float(rng.uniform(0.02, 0.08)))


def _random_lighting(rng: np.random.Generator, backlight: bool) -> Lighting:
    gradient = (float(rng.uniform(-0.15, 0.15)), float(rng.uniform(-0.15, 0.15)))
    vignetting = float(rng.uniform(0.0, 0.15))
    if backlight:
        return Lighting(float(rng.uniform(190, 240)), float(rng.uniform(15, 45)), gradient, vignetting)
    return Lighting(float(rng.uniform(30, 70)), float(rng.uniform(170, 220)), gradient, vignetting)


def _radius(g: PartGeometry) -> float:
    c = np.array(g.centroid())
    return float(np.hypot(*(g.outline_mm - c).T).max())


def _place(view: CameraView, g: PartGeometry, rng: np.random.Generator, margin_mm: float = 2.0) -> PlacedPart:
    """A random pose with the whole part in view (its bounding circle inside the image)."""
    reach_px = (_radius(g) + margin_mm) / view.mm_per_px
    size = np.array(view.size, dtype=float)
    lo = np.minimum(reach_px, (size - 1) / 2.0)
    hi = np.maximum(size - 1 - reach_px, (size - 1) / 2.0)
    centre_px = rng.uniform(lo, hi)
    x, y = view.to_table(centre_px[None, :])[0]
    return PlacedPart.centred(g, float(x), float(y), float(rng.uniform(0.0, 2.0 * math.pi)))


def _render_time(view: CameraView, catalog: Catalog, rng: np.random.Generator, parts: int,
                 renderer: Renderer, frames: int = 30) -> tuple[float | None, float | None]:
    """Median ms per frame as a station's simulated camera renders: fixed light and optics."""
    lighting = Lighting.backlight() if parts == 1 else Lighting.room()
    optics = Optics()
    specs = catalog.specs()
    wall: list[float] = []
    cpu: list[float] = []
    for i in range(frames):
        placed = [_place(view, specs[(i + k) % len(specs)].nominal, rng) for k in range(parts)]
        _timed(partial(renderer, view, placed, lighting, optics, rng), wall, cpu)
    return _median_ms(wall), _median_ms(cpu)


# -- the baseline: threshold and contour, no sub-pixel work ----------------------------------------
@dataclass
class BaselineResult:
    part: str | None
    verdict: str
    reasons: tuple[str, ...]
    width: float | None = None
    height: float | None = None
    holes: list[tuple[tuple[float, float], float]] = field(default_factory=list)   # (centre px, d mm)


def _baseline_contours(image: np.ndarray) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    gray = cv2.GaussianBlur(image, (5, 5), 0)
    level, binary = cv2.threshold(gray, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    if np.median(np.concatenate([gray[0], gray[-1], gray[:, 0], gray[:, -1]])) > level:
        binary = cv2.bitwise_not(binary)
    contours, hierarchy = cv2.findContours(binary, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    if hierarchy is None:
        return []
    links = hierarchy.reshape(-1, 4)
    out = []
    h, w = binary.shape
    for i, c in enumerate(contours):
        if links[i, 3] != -1 or cv2.contourArea(c) < 2000:
            continue
        x, y, bw, bh = cv2.boundingRect(c)
        if x <= 0 or y <= 0 or x + bw >= w or y + bh >= h:
            continue
        holes, child = [], links[i, 2]
        while child != -1:
            if cv2.contourArea(contours[child]) > 12:
                holes.append(contours[child])
            child = links[child, 0]
        out.append((c, holes))
    return out


def _baseline_name(contour: np.ndarray, scale: float, catalog: Catalog) -> PartSpec | None:
    area = cv2.contourArea(contour) * scale * scale
    best: tuple[float, PartSpec] | None = None
    for spec in catalog.specs():
        outline = np.ascontiguousarray(spec.outline, dtype=np.float32).reshape(-1, 1, 2)
        d = cv2.matchShapes(contour.astype(np.float32), outline, cv2.CONTOURS_MATCH_I1, 0.0)
        if d < 0.15 and abs(area / spec.area_mm2 - 1.0) < 0.15 and (best is None or d < best[0]):
            best = (d, spec)
    return best[1] if best else None


def baseline_measure(image: np.ndarray, catalog: Catalog, scale: float) -> BaselineResult:
    found = _baseline_contours(image)
    if not found:
        return BaselineResult(None, "reject", (vm.NO_PART,))
    contour, holes = max(found, key=lambda item: cv2.contourArea(item[0]))
    m = cv2.moments(contour)
    axis = 0.5 * math.atan2(2 * m["mu11"], m["mu20"] - m["mu02"])
    w, h = polygon.extents(contour.reshape(-1, 2).astype(float), axis)
    w, h = max(w, h) * scale, min(w, h) * scale
    circles = [cv2.minEnclosingCircle(c) for c in holes]
    found_holes = [((float(c[0][0]), float(c[0][1])), 2.0 * c[1] * scale) for c in circles]
    diameters = sorted(d for _, d in found_holes)
    spec = _baseline_name(contour, scale, catalog)
    if spec is None:
        return BaselineResult(None, "reject", (vm.UNKNOWN_SHAPE,), w, h, found_holes)
    reasons = []
    if abs(w - spec.width_mm) > spec.tolerance_mm:
        reasons.append(vm.WIDTH_OUT)
    if abs(h - spec.height_mm) > spec.tolerance_mm:
        reasons.append(vm.HEIGHT_OUT)
    drawn = sorted(hl.diameter_mm for hl in spec.holes)
    if len(diameters) < len(drawn):
        reasons.append(vm.HOLE_MISSING)
    elif len(diameters) > len(drawn):
        reasons.append(vm.HOLE_EXTRA)
    elif any(abs(a - b) > spec.hole_tolerance_mm for a, b in zip(diameters, drawn)):
        reasons.append(vm.HOLE_DIAMETER_OUT)
    return BaselineResult(spec.name, "reject" if reasons else "accept", tuple(reasons), w, h, found_holes)


def baseline_locate(image: np.ndarray, catalog: Catalog, scale: float) -> list[tuple[str | None, float, float, float]]:
    out = []
    for contour, _ in _baseline_contours(image):
        m = cv2.moments(contour)
        cx, cy = m["m10"] / m["m00"], m["m01"] / m["m00"]
        axis = 0.5 * math.degrees(math.atan2(2 * m["mu11"], m["mu20"] - m["mu02"]))
        spec = _baseline_name(contour, scale, catalog)
        out.append((spec.name if spec else None, (cx + 0.5) * scale, (cy + 0.5) * scale, axis))
    return out


# -- statistics ------------------------------------------------------------------------------------
def _stats(errors: Sequence[float]) -> dict[str, Any]:
    if not errors:
        return {"n": 0, "mean_abs": None, "max_abs": None, "mean": None}
    a = np.abs(np.asarray(errors, dtype=float))
    return {"n": len(errors), "mean_abs": round(float(a.mean()), 5), "max_abs": round(float(a.max()), 5),
            "mean": round(float(np.mean(errors)), 5)}


def _median_ms(values: Sequence[float]) -> float | None:
    return round(statistics.median(values) * 1e3, 3) if values else None


def _timed(fn: Callable[[], Any], wall: list[float], cpu: list[float]) -> Any:
    t0, c0 = time.perf_counter(), time.thread_time()
    out = fn()
    cpu.append(time.thread_time() - c0)
    wall.append(time.perf_counter() - t0)
    return out


def _angle_error(measured: float, truth: float, period: float) -> float:
    if period <= 0:
        return 0.0
    return (measured - truth + 0.5 * period) % period - 0.5 * period


# -- the two benchmarks -------------------------------------------------------------------------
def bench_measure(catalog: Catalog, frames: int, rng: np.random.Generator, renderer: Renderer = render,
                  noise: np.random.Generator | None = None) -> dict[str, Any]:
    """`rng` draws the scenes, `noise` (default: `rng`) what the image model draws per frame: two
    models given generators seeded alike see the same parts, poses and lights."""
    noise = noise or rng
    view = CameraView.fixed()
    scale = view.mm_per_px
    plane = ImagePlane.from_scale(scale)
    unknowns = unknown_shapes(catalog)
    specs = catalog.specs()
    errs: dict[str, dict[str, list[float]]] = {k: {"width": [], "height": [], "hole": []} for k in ("ours", "base")}
    verdicts = {k: {"right_out": 0, "n_out": 0, "right_in": 0, "n_in": 0, "reasons_right": 0} for k in ("ours", "base")}
    wall: dict[str, list[float]] = {"ours": [], "base": []}
    cpu: dict[str, list[float]] = {"ours": [], "base": []}
    misses: list[dict[str, Any]] = []
    polarity = {"dark_on_bright": 0, "bright_on_dark": 0}
    seen: dict[str, int] = {}
    ident: dict[str, int] = {}
    for i in range(frames):
        spec = specs[int(rng.integers(len(specs)))]
        g, kind = _defective(spec, rng, unknowns)
        truth = _truth(flipped.mirrored(spec) if kind == "flipped" else spec, g, kind)
        backlight = rng.random() < 0.8
        polarity["dark_on_bright" if backlight else "bright_on_dark"] += 1
        placed = _place(view, g, rng)
        lighting, optics = _random_lighting(rng, backlight), _random_optics(rng)
        image = renderer(view, [placed], lighting, optics, noise)
        ours: vm.Measurement = _timed(partial(vm.measure, image, catalog, plane), wall["ours"], cpu["ours"])
        base: BaselineResult = _timed(partial(baseline_measure, image, catalog, scale), wall["base"], cpu["base"])
        if truth.part is not None:
            seen[truth.part] = seen.get(truth.part, 0) + 1
            ident[truth.part] = ident.get(truth.part, 0) + int(ours.part == truth.part)
        # Dimensions, where the part was named right.
        if ours.part == truth.part and truth.part is not None and ours.width_mm is not None:
            errs["ours"]["width"].append(ours.width_mm - truth.width)
            errs["ours"]["height"].append((ours.height_mm or 0.0) - truth.height)
            errs["ours"]["hole"].extend(_hole_errors(truth, [(h.center_px, h.diameter_mm) for h in ours.holes],
                                                     placed, view))
        if base.part == truth.part and truth.part is not None and base.width is not None:
            errs["base"]["width"].append(base.width - truth.width)
            errs["base"]["height"].append((base.height or 0.0) - truth.height)
            errs["base"]["hole"].extend(_hole_errors(truth, base.holes, placed, view))
        expected = "reject" if truth.reasons else "accept"
        for key, verdict, reasons in (("ours", ours.verdict, ours.reasons), ("base", base.verdict, base.reasons)):
            v = verdicts[key]
            right = verdict == expected
            if truth.in_band:
                v["n_in"] += 1
                v["right_in"] += int(right)
            else:
                v["n_out"] += 1
                v["right_out"] += int(right)
                v["reasons_right"] += int(set(reasons) == set(truth.reasons))
                if key == "ours" and (not right or set(reasons) != set(truth.reasons)) and len(misses) < 10:
                    misses.append({"frame": i, "part": truth.part, "kind": kind, "expected": list(truth.reasons),
                                   "got": list(reasons), "seen_as": ours.part,
                                   "close": [list(c) for c in ours.close]})

    def summary(key: str) -> dict[str, Any]:
        v = verdicts[key]
        return {
            "width_mm": _stats(errs[key]["width"]),
            "height_mm": _stats(errs[key]["height"]),
            "hole_diameter_mm": _stats(errs[key]["hole"]),
            "verdict_accuracy_outside_band": round(v["right_out"] / v["n_out"], 4) if v["n_out"] else None,
            "verdicts_outside_band": v["n_out"],
            "reason_codes_right_outside_band": round(v["reasons_right"] / v["n_out"], 4) if v["n_out"] else None,
            "verdict_accuracy_in_band": round(v["right_in"] / v["n_in"], 4) if v["n_in"] else None,
            "verdicts_in_band": v["n_in"],
            "median_ms": _median_ms(wall[key]),
            "median_cpu_ms": _median_ms(cpu[key]),
        }

    render_ms, render_cpu = _render_time(view, catalog, noise, 1, renderer)
    by_part = {name: {"n": n, "identified": ident[name]} for name, n in seen.items()}
    return {"frames": frames, "image_px": list(view.size), "mm_per_px": scale, "polarity": polarity,
            "ours": summary("ours"), "baseline": summary("base"), "ours_misses": misses,
            "identified_by_part": by_part,
            "render_median_ms": render_ms, "render_median_cpu_ms": render_cpu}


def bench_locate(catalog: Catalog, frames: int, rng: np.random.Generator, renderer: Renderer = render,
                 noise: np.random.Generator | None = None) -> dict[str, Any]:
    noise = noise or rng
    specs = catalog.specs()
    err: dict[str, list[float]] = {"c": [], "x": [], "y": [], "a": [], "bc": [], "bx": [], "by": [], "ba": []}
    ident = {"ours": 0, "base": 0, "n": 0, "found": 0, "base_found": 0}
    wall: dict[str, list[float]] = {"ours": [], "base": []}
    cpu: dict[str, list[float]] = {"ours": [], "base": []}
    homography_frames = 0
    for i in range(frames):
        view = CameraView.flange(float(rng.uniform(200, 600)), float(rng.uniform(-200, 200)),
                                 float(rng.uniform(-math.pi, math.pi)),
                                 FLANGE_WORKING_HEIGHT_MM * float(rng.uniform(0.97, 1.03)))
        scale = view.mm_per_px
        use_h = i % 2 == 1
        homography_frames += int(use_h)
        plane = ImagePlane.from_homography(view.table_from_px) if use_h else ImagePlane.from_scale(scale)
        placed: list[PlacedPart] = []
        for _ in range(int(rng.integers(1, 4))):
            for _attempt in range(40):
                g = specs[int(rng.integers(len(specs)))].nominal
                candidate = _place(view, g, rng, margin_mm=3.0)
                c = np.array(candidate.centroid_mm())
                if all(np.hypot(*(c - np.array(p.centroid_mm()))) > _radius(g) + _radius(p.part) + 3.0
                       for p in placed):
                    placed.append(candidate)
                    break
        lighting = _random_lighting(rng, backlight=rng.random() < 0.5)
        optics = _random_optics(rng)
        image = renderer(view, placed, lighting, optics, noise)
        result: LocateResult = _timed(partial(locate, image, catalog, plane), wall["ours"], cpu["ours"])
        base_parts: list[tuple[str | None, float, float, float]] = _timed(
            partial(baseline_locate, image, catalog, scale), wall["base"], cpu["base"])
        for p in placed:
            ident["n"] += 1
            c_table = np.array(p.centroid_mm())
            c_px = view.to_px(c_table[None, :])[0]
            c_img_mm = (c_px + 0.5) * scale
            truth_xy = c_table if use_h else c_img_mm
            a_table = math.degrees(p.axis_angle())
            truth_angle = a_table if use_h else math.degrees(view.angle_to_image(p.axis_angle()))
            order = p.part.symmetry_order()
            period = 360.0 / order if order else 0.0
            if result.parts:
                got = min(result.parts, key=lambda q: math.hypot(q.x_mm - truth_xy[0], q.y_mm - truth_xy[1]))
                d = math.hypot(got.x_mm - truth_xy[0], got.y_mm - truth_xy[1])
                if d < 5.0:
                    ident["found"] += 1
                    ident["ours"] += int(got.part == p.part.name)
                    err["c"].append(d)
                    err["x"].append(got.x_mm - truth_xy[0])
                    err["y"].append(got.y_mm - truth_xy[1])
                    err["a"].append(_angle_error(got.angle_deg, truth_angle, period))
            if base_parts:
                name, bx, by, ba = min(base_parts, key=lambda q: math.hypot(q[1] - c_img_mm[0], q[2] - c_img_mm[1]))
                d = math.hypot(bx - c_img_mm[0], by - c_img_mm[1])
                if d < 5.0:
                    ident["base_found"] += 1
                    ident["base"] += int(name == p.part.name)
                    err["bc"].append(d)
                    err["bx"].append(bx - c_img_mm[0])
                    err["by"].append(by - c_img_mm[1])
                    # Moments give the axis only modulo a half turn, and none for a round part.
                    if p.part.spec is not None and not p.part.spec.isotropic:
                        image_angle = math.degrees(view.angle_to_image(p.axis_angle()))
                        err["ba"].append(_angle_error(ba, image_angle, 180.0))

    render_ms, render_cpu = _render_time(CameraView.flange(300, 0, 0.4, FLANGE_WORKING_HEIGHT_MM), catalog, noise,
                                         3, renderer)

    def block(c: str, x: str, y: str, a: str, key: str, found: str, angle_note: str) -> dict[str, Any]:
        return {"centroid_mm": _stats(err[c]),
                "centroid_axis_mean_abs_mm": [_stats(err[x])["mean_abs"], _stats(err[y])["mean_abs"]],
                "angle_deg": _stats(err[a]), "angle_defined": angle_note,
                "parts_found": ident[found], "identity_accuracy": round(ident[key] / ident[found], 4)
                if ident[found] else None,
                "median_ms": _median_ms(wall[key]), "median_cpu_ms": _median_ms(cpu[key])}

    return {"frames": frames, "parts": ident["n"], "image_px": list(CameraView.flange(0, 0, 0, 1).size),
            "mm_per_px_about": round(CameraView.flange(0, 0, 0, FLANGE_WORKING_HEIGHT_MM).mm_per_px, 4),
            "homography_frames": homography_frames,
            "ours": block("c", "x", "y", "a", "ours", "found", "over the full turn (modulo the part's symmetry)"),
            "baseline": block("bc", "bx", "by", "ba", "base", "base_found",
                              "modulo 180 deg (moments alone), round parts not counted"),
            "render_median_ms": render_ms, "render_median_cpu_ms": render_cpu}


def _met(model: dict[str, Any]) -> dict[str, bool | None]:
    m, loc = model["measure"]["ours"], model["locate"]["ours"]

    def le(value: float | None, limit: float) -> bool | None:
        return None if value is None else value <= limit

    ident = model["measure"]["identified_by_part"]
    return {
        "every_part_identified": all(v["identified"] == v["n"] for v in ident.values()),
        "hole_diameter": le(m["hole_diameter_mm"]["mean_abs"], TARGETS["hole_diameter_mean_abs_error_mm"]),
        "width": le(m["width_mm"]["mean_abs"], TARGETS["width_height_mean_abs_error_mm"]),
        "height": le(m["height_mm"]["mean_abs"], TARGETS["width_height_mean_abs_error_mm"]),
        "verdicts_outside_band": None if m["verdict_accuracy_outside_band"] is None
        else m["verdict_accuracy_outside_band"] >= TARGETS["verdict_accuracy_outside_band"],
        "locate_centroid": le(loc["centroid_mm"]["mean_abs"], TARGETS["locate_centroid_mean_error_mm"]),
        "locate_angle": le(loc["angle_deg"]["mean_abs"], TARGETS["locate_angle_mean_error_deg"]),
        "locate_worst_centroid": le(loc["centroid_mm"]["max_abs"], TARGETS["locate_centroid_worst_mm"]),
        "locate_worst_angle": le(loc["angle_deg"]["max_abs"], TARGETS["locate_angle_worst_deg"]),
        "locate_every_part_found": loc["parts_found"] == model["locate"]["parts"]
        and loc["identity_accuracy"] == 1.0,
        "measure_ms": le(m["median_cpu_ms"], TARGETS["measure_median_ms"]),
        "locate_ms": le(loc["median_cpu_ms"], TARGETS["locate_median_ms"]),
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="a smoke run with few frames")
    parser.add_argument("--seed", type=int, default=4, help="seed of the scenes (default 4)")
    parser.add_argument("--measure-frames", type=int, default=None)
    parser.add_argument("--locate-frames", type=int, default=None)
    parser.add_argument("--models", default=",".join(IMAGE_MODELS),
                        help=f"comma-separated image models, from {', '.join(IMAGE_MODELS)} (default: both)")
    args = parser.parse_args(argv)
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    for name in models:
        if name not in IMAGE_MODELS:
            parser.error(f"unknown image model {name!r} (known: {', '.join(IMAGE_MODELS)})")
    cv2.setNumThreads(1)
    catalog = Catalog.from_text(CATALOG.read_text(encoding="utf-8") + EXTRA_PARTS, CATALOG)
    n_measure = args.measure_frames or (30 if args.quick else 600)
    n_locate = args.locate_frames or (20 if args.quick else 300)
    started = time.perf_counter()
    by_model: dict[str, Any] = {}
    for name in models:
        # The same seeds for every model: the same parts, poses and lights, each model's own pixels.
        renderer = IMAGE_MODELS[name]
        block: dict[str, Any] = {
            "measure": bench_measure(catalog, n_measure, np.random.default_rng(args.seed), renderer,
                                     np.random.default_rng(args.seed + 1)),
            "locate": bench_locate(catalog, n_locate, np.random.default_rng(args.seed + 2), renderer,
                                   np.random.default_rng(args.seed + 3)),
        }
        block["targets_met"] = _met(block)
        by_model[name] = block
    result: dict[str, Any] = {
        "bench": "vision_accuracy",
        "seed": args.seed,
        "threads": 1,
        "catalog": str(CATALOG.relative_to(ROOT)) + " + l_unequal (issue 19)",
        "image_models": by_model,
        "paper": PAPER,
        "targets": TARGETS,
        "targets_met": {name: block["targets_met"] for name, block in by_model.items()},
    }
    result["elapsed_s"] = round(time.perf_counter() - started, 1)
    # Timings on a shared machine: the load says how much to trust them (CPU time suffers less).
    result["load_average_1min"] = round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None
    result["cpu_count"] = os.cpu_count()
    if args.json:
        print(json.dumps(result))
        return 0
    for name, block in by_model.items():
        m, loc = block["measure"], block["locate"]
        print(f"[{name} image model]")
        print(f"measure: {m['frames']} frames {m['image_px']} at {m['mm_per_px']} mm/px")
        for key in ("ours", "baseline"):
            r = m[key]
            print(f"  {key:8s} width {r['width_mm']['mean_abs']} (max {r['width_mm']['max_abs']})  "
                  f"height {r['height_mm']['mean_abs']}  hole d {r['hole_diameter_mm']['mean_abs']} "
                  f"(max {r['hole_diameter_mm']['max_abs']}) mm  verdicts {r['verdict_accuracy_outside_band']} "
                  f"reasons {r['reason_codes_right_outside_band']}  {r['median_ms']} ms (cpu {r['median_cpu_ms']})")
        print(f"  identified {m['identified_by_part']}")
        print(f"locate: {loc['frames']} frames, {loc['parts']} parts, ~{loc['mm_per_px_about']} mm/px")
        for key in ("ours", "baseline"):
            r = loc[key]
            print(f"  {key:8s} centroid {r['centroid_mm']['mean_abs']} (max {r['centroid_mm']['max_abs']}) mm "
                  f"x/y {r['centroid_axis_mean_abs_mm']}  angle {r['angle_deg']['mean_abs']} deg "
                  f"(max {r['angle_deg']['max_abs']})  identity {r['identity_accuracy']}  {r['median_ms']} ms "
                  f"(cpu {r['median_cpu_ms']})")
        print(f"targets met: {block['targets_met']}")
    print(f"paper: hole d {PAPER['hole_diameter_mean_abs_error_mm_with_backlight']} (backlight), "
          f"{PAPER['hole_diameter_mean_abs_error_mm_without_backlight']} (without); SCARA study "
          f"{PAPER['scara_locate_mean_error_mm_xy']} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
