"""Accuracy and speed of the camera calibration on synthetic boards with known truth, next to plain OpenCV.

    python bench/calibration.py [--json] [--sets N] [--views N] [--seed N] [--quick]

What is simulated (``worlds/imaging/calibration_boards.py``): a 1288 x 964 camera (the SCARA study's Chameleon3,
seed 001) with f = 1400 px, an off-centre principal point and a machine-vision lens (k1 = -0.12,
k2 = 0.08, p1 = 6e-4, p2 = -9e-4, k3 = 0); a 9 x 6 board of 21.7 mm squares (seed 001's square size)
at 300-550 mm, tilted up to 40 degrees; exact area-coverage rendering, a Gaussian PSF of 1.5 px and
sensor noise of 4 grey levels on a 180-level contrast. A commissioning set is `--views` good views
plus what an operator also brings back: 2 views in which the board moved 3 mm during the rolling-
shutter readout, 2 cluttered frames and 1 dark high-gain frame without a board.

Sections:

- ``synthetic_points``: no rendering; true corners plus Gaussian noise of 0.2 px per axis (the
  issue's case). ``reprojection_vs_truth_px`` is the RMS distance between the corners reprojected
  with the recovered camera and poses and the noise-free ones (target <= 0.1 px); ``residual_rms_px``
  is what calibrateCamera reports (it cannot go below the noise).
- ``rendered_clean`` and ``rendered_commissioning``: `--sets` independent sets; plain OpenCV
  (findChessboardCorners, cornerSubPix 11 x 11 with the tutorial's criteria, calibrateCamera with
  default flags: k1, k2, p1, p2, k3) against ours (`algo.calibration.intrinsics.calibrate_camera`)
  on the same images. Errors are RMS over the sets: focal length (mean of fx, fy, %), principal point
  (px), distortion field (the lens displacement over the whole image, px: see
  `CameraTruth.distortion_field_error_px`), pixel-to-ray map (px), corner position (px).
- ``rendered_clean_independent_model``: as ``rendered_clean``, on views formed by the second image
  model (``worlds/imaging/camera_model/checkerboard_image.py``: squares projected forward through the
  lens and covered by scanlines, defocus, cos^4 vignetting, Poisson noise), issue 19.
- ``wide_lens``: one set with a strong lens (k1 = -0.33, k3 = -0.03) whose k3 matters only where the
  board never was (the image corners): the views cannot decide, the model choice drops k3 and says
  so in a warning; ``ours_with_model_k1k2p1p2k3`` is what following the warning gives.
- ``timing``: one commissioning run of ``--views`` + 5 images on 2 worker threads, ours and plain,
  and the per-frame time to reject frames without a board.

The issue's figures for plain OpenCV on rendered boards: focal length to about 0.04 %, distortion field
to about 0.2 px; the target is half of both.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from algo.calibration.board import BoardDetection, BoardSearch, Checkerboard, find_board
from algo.calibration.intrinsics import CalibrationOptions, calibrate_camera, calibrate_corners
from worlds.imaging.calibration_boards import (
    BoardRenderer,
    BoardTruth,
    CameraTruth,
    Optics,
    RenderedView,
    calibration_set,
    point_set,
)
from worlds.imaging.camera_model import checkerboard_image

ISSUE = {
    "plain_opencv_focal_error_pct": 0.04,
    "plain_opencv_distortion_field_px": 0.2,
    "target": "half of plain OpenCV's focal and distortion-field errors",
    "target_reprojection_px_at_0.2px_noise": 0.1,
    "seed_001_reprojection_rms_px": 0.05,
    "commissioning_run": "20-40 images well under a minute on 2 cores",
}
STD_LENS = (-0.12, 0.08, 0.0006, -0.0009, 0.0)
WIDE_LENS = (-0.33, 0.13, 0.0006, -0.0009, -0.03)
BOARD = BoardTruth(9, 6, 21.7)
CHECKERBOARD = Checkerboard(9, 6, 21.7)
DISTANCE_MM = (300.0, 550.0)
OPTICS = Optics(blur_px=1.5, noise=4.0)
# OpenCV's calibration tutorial: 11 x 11 window, 30 iterations or 0.001 px.
PLAIN_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)


def camera(lens: Sequence[float] = STD_LENS) -> CameraTruth:
    return CameraTruth.pinhole(1288, 964, 1400.0, dist=lens, principal=(650.3, 478.9))


def rms(values: Sequence[float]) -> float:
    v = np.asarray(values, dtype=np.float64)
    return float(np.sqrt(np.mean(v ** 2))) if v.size else float("nan")


def matched(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Detected corners in the truth's order (a detector may read the grid from the other end)."""
    f = found.reshape(-1, 2)
    if np.linalg.norm(f[0] - truth[0]) > np.linalg.norm(f[0] - truth[-1]):
        f = f[::-1]
    return f


# -- plain OpenCV -------------------------------------------------------------------------------
def plain_detect(image: np.ndarray) -> np.ndarray | None:
    ok, corners = cv2.findChessboardCorners(image, CHECKERBOARD.pattern_size)
    if not ok:
        return None
    return cv2.cornerSubPix(image, corners, (11, 11), (-1, -1), PLAIN_CRITERIA).reshape(-1, 2).astype(np.float64)


def plain_calibrate(corners: list[np.ndarray], size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, float]:
    obj = CHECKERBOARD.object_points()
    rms_px, k, d, _, _ = cv2.calibrateCamera([obj] * len(corners), [c.astype(np.float32) for c in corners], size,
                                              None, None)
    return k, d.ravel(), float(rms_px)


# -- sections -----------------------------------------------------------------------------------
def synthetic_points(seed: int, sets: int, views: int) -> dict[str, Any]:
    cam = camera()
    obj = CHECKERBOARD.object_points()
    rows: dict[str, dict[str, list[float]]] = {"plain": {}, "ours": {}}
    for s in range(sets):
        rng = np.random.default_rng(seed + 1000 + s)
        # 0.2 px per axis: the issue's corner noise.
        true, noisy, _ = point_set(cam, BOARD, views, rng, distance_mm=DISTANCE_MM, noise_px=0.2)
        names = [f"v{i}" for i in range(views)]
        for name in ("plain", "ours"):
            if name == "plain":
                rms_px, k, d, rvecs, tvecs = cv2.calibrateCamera([obj] * views, [c.astype(np.float32) for c in noisy],
                                                                  cam.image_size, None, None)
            else:
                cal = calibrate_corners(names, [BoardDetection(True, c) for c in noisy], cam.image_size, CHECKERBOARD,
                                        CalibrationOptions())
                rms_px, k, d, rvecs, tvecs = cal.rms_px, cal.camera_matrix, cal.dist_coeffs, cal.rvecs, cal.tvecs
            err = []
            for t, rv, tv in zip(true, rvecs, tvecs):
                p, _ = cv2.projectPoints(obj, rv, tv, k, d)
                err.append(np.linalg.norm(p.reshape(-1, 2) - t, axis=1))
            r = rows[name]
            r.setdefault("reprojection_vs_truth_px", []).append(rms(np.concatenate(err)))
            r.setdefault("residual_rms_px", []).append(float(rms_px))
            r.setdefault("focal_error_pct", []).append(cam.focal_error_pct(k))
            r.setdefault("distortion_field_rms_px", []).append(cam.distortion_field_error_px(d)[0])
    return {"corner_noise_px_per_axis": 0.2, "sets": sets, "views": views,
            **{name: {k: rms(v) for k, v in r.items()} for name, r in rows.items()}}


def render_set(cam: CameraTruth, seed: int, views: int, *, bad: bool) -> list[RenderedView]:
    rng = np.random.default_rng(seed)
    return calibration_set(cam, BOARD, views, rng, distance_mm=DISTANCE_MM, optics=OPTICS,
                           moving=2 if bad else 0, empty=2 if bad else 0, noise_frames=1 if bad else 0)


def score(cam: CameraTruth, k: np.ndarray, d: np.ndarray) -> dict[str, float]:
    field_rms, field_max = cam.distortion_field_error_px(d)
    return {"focal_error_pct": cam.focal_error_pct(k), "principal_point_error_px": cam.principal_error_px(k),
            "distortion_field_rms_px": field_rms, "distortion_field_max_px": field_max,
            "ray_map_rms_px": cam.ray_map_error_px(k, d)}


def run_set(cam: CameraTruth, frames: list[RenderedView]) -> dict[str, dict[str, Any]]:
    images = [(f"frame{i:02d}", v.image) for i, v in enumerate(frames)]
    good = [v for v in frames if v.has_board and not v.meta.get("moving")]
    out: dict[str, dict[str, Any]] = {}
    # Plain OpenCV: every frame in which the board is found goes into the calibration.
    plain_corners, plain_err = [], []
    for v in frames:
        c = plain_detect(v.image)
        if c is None:
            continue
        plain_corners.append(c)
        if any(v is g for g in good) and v.corners is not None:
            plain_err.append(matched(c, v.corners) - v.corners)
    k, d, rms_px = plain_calibrate(plain_corners, cam.image_size)
    out["plain"] = {**score(cam, k, d), "rms_px": rms_px, "views_used": len(plain_corners),
                    "corner_rms_px": rms(np.linalg.norm(np.vstack(plain_err), axis=1))}
    cal = calibrate_camera(images, CHECKERBOARD, CalibrationOptions())
    ours_err = []
    for v, det in zip(frames, cal.detections):
        if any(v is g for g in good) and det.corners is not None and v.corners is not None:
            ours_err.append(matched(det.corners, v.corners) - v.corners)
    out["ours"] = {**score(cam, cal.camera_matrix, cal.dist_coeffs), "rms_px": cal.rms_px,
                   "views_used": len(cal.used_views()), "model": cal.model,
                   "corner_rms_px": rms(np.linalg.norm(np.vstack(ours_err), axis=1))}
    return out


def aggregate(per_set: list[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("plain", "ours"):
        keys = [k for k, v in per_set[0][name].items() if isinstance(v, float)]
        out[name] = {k: rms([s[name][k] for s in per_set]) for k in keys}
        out[name]["per_set_focal_error_pct"] = [round(s[name]["focal_error_pct"], 5) for s in per_set]
        out[name]["per_set_distortion_field_rms_px"] = [round(s[name]["distortion_field_rms_px"], 4) for s in per_set]
        if name == "ours":
            out[name]["models"] = [s[name]["model"] for s in per_set]
    out["ratio_ours_to_plain"] = {k: out["ours"][k] / out["plain"][k]
                                  for k in ("focal_error_pct", "distortion_field_rms_px", "ray_map_rms_px",
                                            "principal_point_error_px", "corner_rms_px")}
    return out


def timing(seed: int, views: int) -> dict[str, Any]:
    cam = camera()
    frames = render_set(cam, seed + 5000, views, bad=True)
    images = [(f"frame{i:02d}", v.image) for i, v in enumerate(frames)]
    t0, c0 = time.perf_counter(), time.process_time()
    calibrate_camera(images, CHECKERBOARD, CalibrationOptions(workers=2))
    ours_s, ours_cpu = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    corners = [c for c in (plain_detect(v.image) for v in frames) if c is not None]
    plain_calibrate(corners, cam.image_size)
    plain_s, plain_cpu = time.perf_counter() - t0, time.process_time() - c0
    rng = np.random.default_rng(seed + 6000)
    renderer = BoardRenderer(cam, BOARD, OPTICS)
    empty = {"clutter": [renderer.render_empty(rng).image for _ in range(2)],
             "sensor_noise": [renderer.render_empty(rng, kind="sensor_noise").image for _ in range(2)]}
    rejection: dict[str, Any] = {}
    for kind, imgs in empty.items():
        t0, c0 = time.perf_counter(), time.process_time()
        plain_found = [cv2.findChessboardCorners(img, CHECKERBOARD.pattern_size)[0] for img in imgs]
        plain_each, plain_each_cpu = (time.perf_counter() - t0) / len(imgs), (time.process_time() - c0) / len(imgs)
        t0, c0 = time.perf_counter(), time.process_time()
        ours_found = [find_board(img, CHECKERBOARD, BoardSearch()).found for img in imgs]
        ours_each, ours_each_cpu = (time.perf_counter() - t0) / len(imgs), (time.process_time() - c0) / len(imgs)
        rejection[kind] = {"plain_s_per_frame": plain_each, "ours_s_per_frame": ours_each,
                           "plain_cpu_s_per_frame": plain_each_cpu, "ours_cpu_s_per_frame": ours_each_cpu,
                           "plain_false_finds": int(sum(plain_found)), "ours_false_finds": int(sum(ours_found))}
    return {"images": len(images), "workers": 2, "cpus": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0], "ours_run_s": ours_s, "ours_run_cpu_s": ours_cpu,
            "plain_run_s": plain_s, "plain_run_cpu_s": plain_cpu, "empty_frame_rejection": rejection}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--sets", type=int, default=4, help="independent rendered sets (default 4)")
    ap.add_argument("--views", type=int, default=30, help="good views per set (default 30)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="2 sets of 20 views, no wide lens")
    args = ap.parse_args(argv)
    sets, views = (2, 20) if args.quick else (args.sets, args.views)
    cam = camera()
    clean, commissioning = [], []
    for s in range(sets):
        frames = render_set(cam, args.seed + s, views, bad=True)
        good = [v for v in frames if v.has_board and not v.meta.get("moving")]
        clean.append(run_set(cam, good))
        commissioning.append(run_set(cam, frames))
    # The same sets' kind of views on the second image model (worlds/imaging/camera_model, issue 19).
    independent = [run_set(cam, checkerboard_image.calibration_views(cam, BOARD, views,
                                                                     np.random.default_rng(args.seed + 300 + s),
                                                                     distance_mm=DISTANCE_MM))
                   for s in range(sets)]
    result: dict[str, Any] = {
        "issue": ISSUE,
        "setup": {"image_size": list(cam.image_size), "focal_px": 1400.0, "lens": list(STD_LENS),
                  "board": "9x6 inner corners, 21.7 mm", "distance_mm": list(DISTANCE_MM),
                  "blur_px": OPTICS.blur_px, "noise_grey_levels": OPTICS.noise, "sets": sets, "views": views,
                  "commissioning_extras": "2 moving-board views, 2 cluttered and 1 dark noisy frame"},
        "synthetic_points": synthetic_points(args.seed, 20 if not args.quick else 5, views),
        "rendered_clean": aggregate(clean),
        "rendered_commissioning": aggregate(commissioning),
        "rendered_clean_independent_model": aggregate(independent),
    }
    if not args.quick:
        wide = camera(WIDE_LENS)
        frames = render_set(wide, args.seed + 900, views, bad=False)
        w = run_set(wide, frames)
        auto = calibrate_camera([(f"frame{i:02d}", v.image) for i, v in enumerate(frames)], CHECKERBOARD)
        forced = calibrate_camera([(f"frame{i:02d}", v.image) for i, v in enumerate(frames)], CHECKERBOARD,
                                  CalibrationOptions(model="k1k2p1p2k3"))
        result["wide_lens"] = {"lens": list(WIDE_LENS), **w, "ours_warnings": auto.warnings,
                               "ours_with_model_k1k2p1p2k3": score(wide, forced.camera_matrix, forced.dist_coeffs)}
    result["timing"] = timing(args.seed, views)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    for section in ("rendered_clean", "rendered_commissioning", "rendered_clean_independent_model"):
        r = result[section]
        print(f"{section}:")
        for k in ("focal_error_pct", "principal_point_error_px", "distortion_field_rms_px", "ray_map_rms_px",
                  "corner_rms_px"):
            print(f"  {k:28s} plain {r['plain'][k]:9.5f}   ours {r['ours'][k]:9.5f}   ratio "
                  f"{r['ratio_ours_to_plain'][k]:.2f}")
    sp = result["synthetic_points"]
    print(f"synthetic points (0.2 px): reprojection vs truth plain {sp['plain']['reprojection_vs_truth_px']:.4f} px, "
          f"ours {sp['ours']['reprojection_vs_truth_px']:.4f} px (target <= 0.1)")
    t = result["timing"]
    print(f"timing: {t['images']} images, ours {t['ours_run_s']:.1f} s, plain {t['plain_run_s']:.1f} s; empty frames "
          + ", ".join(f"{k}: plain {v['plain_s_per_frame']:.2f} s ours {v['ours_s_per_frame']:.3f} s"
                      for k, v in t["empty_frame_rejection"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
