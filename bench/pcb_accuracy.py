"""PCB repair station accuracy and speed, side by side with the paper's tables (issue 11).

    python bench/pcb_accuracy.py --json          # default run, about 1-2 minutes on one core
    python bench/pcb_accuracy.py --quick --json  # smoke run

Over the simulated PCB world (`worlds.pcb.world`), on one core (`cv2.setNumThreads(1)`):

- **X/Y by visual servoing** at the paper's fixed depths 230, 280 and 350 mm (its Table 4): the
  station moves the camera above a component's nominal position (the board lies several mm off),
  finds the body, tracks it and servos until it is centred; the simulated robot executes each
  commanded displacement with a 1 % gain error and 0.02 mm noise per axis. The estimate is the
  tracked point back-projected from the robot's reported pose, compared with the simulated truth.
  Each tracker (template matching, CSRT as in the paper, KCF) runs the same trials.
- **Depth by laser triangulation** at the paper's Table 5 depths (200-400 mm), after calibrating on
  a plain panel: with a spot fully on solder mask, on a pad (exposed copper), on silkscreen, and
  anywhere on the board (spots straddling edges, on parts), for our physical model (each spot
  affine in 1/Z) and for the paper's straight line fitted to the same calibration images.
- **Depth on the second image model** (`worlds.imaging.camera_model`, issue 19): its own board,
  lasers that are not mirror images, a rolled camera, speckle, defocus and MJPEG; calibrated and
  measured the same way, with and without the lasers-off frame, and the spot centres against the
  beams' true image points (the estimator's bias), next to the same for the own model.
- **Speed**: milliseconds per laser-depth call and per IBVS iteration (tracker + control law) on a
  720p frame; rendering the frame is simulation cost and is reported apart.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from algo.geometry import Pose
from algo.vision import ibvs, laser, smd, tracking
from catalog.boards import BoardLayout
from cell.clock import SimClock
from worlds.imaging.camera_model import board_art, laser_image
from worlds.pcb.demo import demo_board
from worlds.pcb.render import MATERIAL_INDEX, plain_panel
from worlds.pcb.world import PcbWorld, PcbWorldConfig

# Paper, Table 4 (visual servoing, five placements per depth): (Rx, Ry, Ex, Ey, Et) per row.
PAPER_TABLE4 = {
    230: [(270, 370, 270, 360, 13.05), (115, 290, 110, 275, 9.19), (285, 180, 280, 170, 13.11),
          (210, 280, 215, 265, 9.90), (285, 335, 290, 325, 9.96)],
    280: [(250, 330, 245, 325, 11.25), (120, 300, 120, 295, 6.82), (95, 190, 95, 200, 8.32),
          (280, 345, 275, 345, 14.78), (150, 325, 140, 318, 7.90)],
    350: [(165, 370, 160, 360, 10.98), (210, 310, 225, 300, 7.40), (270, 125, 260, 120, 12.16),
          (110, 335, 110, 330, 5.04), (155, 345, 155, 335, 9.41)],
}
# The paper's text (3.1) states these mean absolute errors; for 230 mm X its table gives 4.0 mm.
PAPER_XY_STATED = {230: (3.0, 12.0), 280: (4.0, 5.4), 350: (6.0, 8.0)}
# Paper, Table 5 (laser triangulation): actual depth -> estimated depth, mm.
PAPER_TABLE5 = [(200, 199), (210, 210), (220, 221), (230, 230), (240, 241), (250, 252), (320, 322),
                (340, 341), (360, 358), (380, 383), (400, 401)]

XY_DEPTHS = (230, 280, 350)
SURFACES = ("mask", "pad", "silkscreen", "anywhere")
BOARD_SURFACES = ("mask", "pad", "silkscreen")
TARGETS = {"xy_err_mm_max": 0.2, "depth_err_mm_mean": 0.2, "depth_err_mm_max": 0.5,
           "laser_depth_ms": 5.0, "ibvs_iteration_ms": 15.0}
FRAME_PERIOD_S = 1.0 / 30.0          # the C270 at 720p
DEPTH_EXPOSURE = 0.5                 # depth frames are short: white silkscreen stays unsaturated
ROBOT_SPEED_MM_S, ROBOT_ACCEL_MM_S2 = 200.0, 2000.0


def _move_time_s(distance_mm: float) -> float:
    """Trapezoidal move time (the controller's accel/decel ramps, paper 2.5)."""
    v, a = ROBOT_SPEED_MM_S, ROBOT_ACCEL_MM_S2
    ramp = v * v / a
    if distance_mm <= ramp:
        return 2.0 * math.sqrt(distance_mm / a)
    return 2.0 * v / a + (distance_mm - ramp) / v


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"n": 0, "mean": None, "max": None}
    return {"n": len(values), "mean": round(float(np.mean(values)), 4), "max": round(float(np.max(values)), 4)}


def _percentile(values: list[float], q: float) -> float | None:
    return round(float(np.percentile(values, q)), 3) if values else None


# -- X/Y ------------------------------------------------------------------------------------------

def _servo_settings(tracker: str) -> ibvs.ServoSettings:
    if tracker == "template":
        return ibvs.ServoSettings()
    # Whole-pixel trackers: a half-pixel goal, and small steps inside their capture range.
    return ibvs.ServoSettings(converged_px=0.5, max_step_px=8.0, max_iterations=60)


def align_once(world: PcbWorld, ref: str, depth: float, yaw: float, tracker_name: str,
               rng: np.random.Generator, timings: dict[str, list[float]]) -> dict[str, Any]:
    """One IBVS alignment over a component in the closed loop; the trial's outcome."""
    cam = world.config.camera
    k = ibvs.CameraIntrinsics.from_diagonal_fov(cam.width, cam.height, cam.dfov_deg)
    comp = world.layout.get(ref)
    nx, ny = world.nominal_component_xy(ref)
    pose = Pose(nx, ny, world.config.board_z_mm + depth, 0.0, 0.0, yaw)
    rot = ibvs.looking_down_rotation(yaw)
    t = time.perf_counter()
    image = world.render(pose)
    timings["render_ms"].append((time.perf_counter() - t) * 1e3)
    expected = ibvs.project((nx, ny, world.config.board_z_mm), k, pose.position(), rot)
    f = k.fx / depth
    tx, ty = world.sim_component_xy(ref)
    trial: dict[str, Any] = {"ref": ref, "depth_mm": depth, "initial_offset_mm": round(math.hypot(nx - tx, ny - ty), 3)}
    try:
        body = smd.locate_smd_body(image, expected, (comp.size_x_mm * f, comp.size_y_mm * f), 10.0 * f)
    except smd.SmdNotFound as exc:
        return {**trial, "status": "failed", "code": "not_found", "reason": exc.reason}
    align = ibvs.IbvsAlignment(tracking.make_tracker(tracker_name), ibvs.PointServo(k, _servo_settings(tracker_name)))
    align.start(image, body.roi, body.xy)
    moved_s = 0.0
    while True:
        t = time.perf_counter()
        cmd = align.step(image, depth, rot)
        timings[f"{tracker_name}_iteration_ms"].append((time.perf_counter() - t) * 1e3)
        if cmd.done:
            break
        d = cmd.displacement_mm
        executed = d * (1.0 + rng.normal(0.0, 0.01, 3)) + rng.normal(0.0, 0.02, 3) * np.array([1.0, 1.0, 0.0])
        moved_s += _move_time_s(float(np.linalg.norm(executed)))
        pose = Pose(pose.x + executed[0], pose.y + executed[1], pose.z, 0.0, 0.0, yaw)
        t = time.perf_counter()
        image = world.render(pose)
        timings["render_ms"].append((time.perf_counter() - t) * 1e3)
    trial.update(status=cmd.status, iterations=cmd.iteration,
                 align_time_s=round(cmd.iteration * FRAME_PERIOD_S + moved_s, 3))
    if cmd.status != "converged" or cmd.feature_px is None:
        return {**trial, "code": cmd.code, "reason": cmd.reason}
    est = ibvs.back_project(cmd.feature_px, depth, k, pose.position(), rot)
    trial.update(dx_mm=round(float(est[0] - tx), 4), dy_mm=round(float(est[1] - ty), 4),
                 err_mm=round(float(math.hypot(est[0] - tx, est[1] - ty)), 4))
    return trial


def run_xy(seed: int, trials_per_depth: int, trackers: list[str], timings: dict[str, list[float]]) -> dict[str, Any]:
    layout = demo_board()
    refs = [c.ref for c in layout.to_remove()]
    worlds: dict[int, PcbWorld] = {}       # alignment leaves a world as it was: share it across trackers
    out: dict[str, Any] = {}
    for name in trackers:
        per_depth: dict[str, Any] = {}
        all_err: list[float] = []
        failures: list[dict[str, Any]] = []
        for di, depth in enumerate(XY_DEPTHS):
            rows = []
            for i in range(trials_per_depth):
                # A new board placement every few trials, the same sequence for every tracker.
                world_seed = seed * 1000 + di * 100 + i // 4
                if world_seed not in worlds:
                    worlds[world_seed] = PcbWorld(layout, rng=np.random.default_rng(world_seed), clock=SimClock())
                world = worlds[world_seed]
                rng = np.random.default_rng(world_seed * 7 + i)
                ref = refs[(i + 3 * di) % len(refs)]
                yaw = float(rng.uniform(-math.pi, math.pi))
                rows.append(align_once(world, ref, float(depth), yaw, name, rng, timings))
            ok = [r for r in rows if r["status"] == "converged"]
            failures += [r for r in rows if r["status"] != "converged"]
            errs = [r["err_mm"] for r in ok]
            all_err += errs
            per_depth[str(depth)] = {
                "trials": len(rows), "converged": len(ok),
                "mean_abs_dx_mm": _stats([abs(r["dx_mm"]) for r in ok])["mean"],
                "mean_abs_dy_mm": _stats([abs(r["dy_mm"]) for r in ok])["mean"],
                "err_mm": _stats(errs),
                "initial_offset_mm": _stats([r["initial_offset_mm"] for r in rows]),
                "iterations_mean": _stats([float(r["iterations"]) for r in ok])["mean"],
                "align_time_s_mean": _stats([r["align_time_s"] for r in ok])["mean"],
            }
        times = timings[f"{name}_iteration_ms"]
        out[name] = {"per_depth": per_depth, "err_mm": _stats(all_err),
                     "iteration_ms_median": _percentile(times, 50), "iteration_ms_p95": _percentile(times, 95),
                     "failures": [{k: f[k] for k in ("ref", "depth_mm", "code", "reason") if k in f}
                                  for f in failures]}
    paper = {}
    for depth, rows in PAPER_TABLE4.items():
        paper[str(depth)] = {
            "mean_abs_dx_mm_table": round(statistics.mean(abs(r[0] - r[2]) for r in rows), 2),
            "mean_abs_dy_mm_table": round(statistics.mean(abs(r[1] - r[3]) for r in rows), 2),
            "mean_abs_dx_mm_text": PAPER_XY_STATED[depth][0], "mean_abs_dy_mm_text": PAPER_XY_STATED[depth][1],
            "move_time_s_range": [min(r[4] for r in rows), max(r[4] for r in rows)],
        }
    return {"ours": out, "paper": paper}


# -- depth ----------------------------------------------------------------------------------------

def calibrate(board: PcbWorld, seed: int, depths: list[float]) -> laser.LaserCalibration:
    """Calibrate the end-effector's lasers on a plain panel at known depths (paper 3.3)."""
    card = PcbWorld(BoardLayout(()), rng=np.random.default_rng(seed + 1), clock=SimClock(),
                    features=plain_panel(160.0, 100.0), laser_rays=board.laser_rays)
    cx, cy = card.board_to_world(80.0, 50.0)
    card.set_exposure(DEPTH_EXPOSURE)
    images = [card.render(Pose(cx, cy, card.config.board_z_mm + d, 0.0, 0.0, 0.3)) for d in depths]
    return laser.calibrate_from_images(images, depths)


def _spot_offsets(world: PcbWorld, depth: float, yaw: float) -> list[np.ndarray | None]:
    """Where each spot falls relative to the camera's x, y (flat board: depends on depth and yaw only)."""
    pose = Pose(0.0, 0.0, world.config.board_z_mm + depth, 0.0, 0.0, yaw)
    return [None if s is None else s.point_mm[:2].copy() for s in world.sim_spots(pose)]


def _pose_for_surface(world: PcbWorld, surface: str, depth: float, rng: np.random.Generator,
                      tries: int = 400) -> Pose | None:
    """A camera pose whose spot 0 or 1 lies wholly on `surface`, the other spot on the board."""
    mat = world.texture.material
    f = world.features
    for _ in range(tries):
        yaw = float(rng.uniform(-math.pi, math.pi))
        offsets = _spot_offsets(world, depth, yaw)
        if any(o is None for o in offsets):
            continue
        if surface == "anywhere":
            bx, by = rng.uniform(0.0, f.width_mm), rng.uniform(0.0, f.height_mm)
            tx, ty = world.board_to_world(bx, by)
            pose = Pose(tx, ty, world.config.board_z_mm + depth, 0.0, 0.0, yaw)
        else:
            which = int(rng.integers(2))
            rows, cols = np.nonzero(mat == MATERIAL_INDEX[surface])
            if not len(rows):
                return None
            j = int(rng.integers(len(rows)))
            bx = (cols[j] + 0.5) / world.texture.px_per_mm
            by = f.height_mm - (rows[j] + 0.5) / world.texture.px_per_mm
            tx, ty = world.board_to_world(bx, by)
            off = offsets[which]
            assert off is not None
            pose = Pose(tx - off[0], ty - off[1], world.config.board_z_mm + depth, 0.0, 0.0, yaw)
        surfaces = world.sim_spot_surfaces(pose)
        if any(s.get("table", 0.0) > 0.0 or s.get("hole", 0.0) > 0.0 for s in surfaces):
            continue
        if surface == "anywhere":
            return pose
        # Both spots wholly on board surfaces (one of them `surface`); a spot astride an edge or on
        # a part is the "anywhere" case.
        if (all(any(s.get(m, 0.0) >= 0.999 for m in BOARD_SURFACES) for s in surfaces)
                and any(s.get(surface, 0.0) >= 0.999 for s in surfaces)):
            return pose
    return None


def run_depth(seed: int, trials: int, timings: dict[str, list[float]]) -> dict[str, Any]:
    board = PcbWorld(demo_board(), rng=np.random.default_rng(seed), clock=SimClock())
    cal_depths = [float(d) for d in range(200, 401, 20)]
    cal = calibrate(board, seed, cal_depths)
    rng = np.random.default_rng(seed + 17)
    board.set_exposure(DEPTH_EXPOSURE)
    per_depth = []
    phys: dict[str, list[float]] = {s: [] for s in SURFACES}
    lin: dict[str, list[float]] = {s: [] for s in SURFACES}
    failures: list[dict[str, Any]] = []
    centres: list[tuple[float, float]] = []
    for actual, paper_est in PAPER_TABLE5:
        row: dict[str, Any] = {"depth_mm": actual, "paper_error_mm": abs(paper_est - actual)}
        for surface in SURFACES:
            pe, le = [], []
            for _ in range(trials):
                pose = _pose_for_surface(board, surface, float(actual), rng)
                if pose is None:
                    continue
                image = board.render(pose)
                t = time.perf_counter()
                try:
                    reading = laser.measure_depth(image, cal)
                except laser.LaserDepthError as exc:
                    failures.append({"depth_mm": actual, "surface": surface, "code": exc.code, "reason": exc.reason})
                    continue
                finally:
                    timings["laser_depth_ms"].append((time.perf_counter() - t) * 1e3)
                truth = board.camera_depth_mm(pose)
                pe.append(abs(reading.depth_mm - truth))
                le.append(abs(reading.depth_linear_mm - truth))
                _centre_errors(reading.spots_px, [sp.pixel for sp in board.sim_spots(pose) if sp is not None],
                               centres)
            phys[surface] += pe
            lin[surface] += le
            row[surface] = {"physical": _stats(pe), "linear": _stats(le)}
        per_depth.append(row)
    graded = [e for s in ("mask", "pad", "silkscreen") for e in phys[s]]
    graded_lin = [e for s in ("mask", "pad", "silkscreen") for e in lin[s]]
    per_depth_max = [max([row[s]["physical"]["max"] or 0.0 for s in ("mask", "pad", "silkscreen")])
                     for row in per_depth]
    paper_errors = [abs(e - a) for a, e in PAPER_TABLE5]
    return {
        "calibration": {"depths_mm": cal_depths, **{k: round(v, 4) for k, v in cal.fit.items()}},
        "per_depth": per_depth,
        "overall": {
            "physical_mask_pad_silkscreen": _stats(graded),
            "linear_mask_pad_silkscreen": _stats(graded_lin),
            "physical_by_surface": {s: _stats(phys[s]) for s in SURFACES},
            "linear_by_surface": {s: _stats(lin[s]) for s in SURFACES},
            "physical_worst_depth_max_mm": round(max(per_depth_max), 4),
            "spot_centres_without_background": _centre_stats(centres),
            "paper": {"mean": round(statistics.mean(paper_errors), 3), "max": max(paper_errors)},
        },
        "failures": failures,
    }


def run_depth_independent(seed: int, trials: int, timings: dict[str, list[float]]) -> dict[str, Any]:
    """Laser depth on the second image model (worlds/imaging/camera_model): its own board, rig and optics.

    Calibrated the station's way (a plain panel at 200-400 mm every 20 mm), then measured over a
    textured board at the paper's Table 5 depths (trials in turn with a spot on mask, on a pad, on
    silkscreen, anywhere), the board a little tilted, with a lasers-off frame
    subtracted (as `LaserDepth` does) and without one. Spot centres are compared with where each
    beam's axis meets the board, so the centre estimator's bias is measured too.
    """
    rng = np.random.default_rng(seed + 101)
    rig = laser_image.LaserRig.build(rng)
    panel = board_art.draw_board(240.0, 180.0, rng, plain=True)
    board = board_art.draw_board(240.0, 180.0, rng)
    cal_depths = [float(d) for d in range(200, 401, 20)]
    images = [laser_image.render(rig, panel, laser_image.BoardView((120.0, 90.0), d, 0.3), rng) for d in cal_depths]
    cal = laser.calibrate_from_images(images, cal_depths)
    err: dict[str, list[float]] = {"background": [], "no_background": []}
    by_surface: dict[str, list[float]] = {}
    centre_err: list[float] = []
    centre_bias: list[tuple[float, float]] = []
    centres_without: list[tuple[float, float]] = []
    failures: list[dict[str, Any]] = []
    per_depth = []
    names = [m[0] for m in board_art.MATERIALS]
    for actual, _ in PAPER_TABLE5:
        row: list[float] = []
        for trial in range(trials):
            surface = ("mask", "pad", "silkscreen", "anywhere")[trial % 4]
            view = _view_with_spot_on(rig, board, surface, float(actual), rng)
            off = laser_image.render(rig, board, view, rng, lasers=False)
            on = laser_image.render(rig, board, view, rng)
            truth = [t for t in laser_image.spot_truth(rig, view) if t is not None]
            for key, background in (("background", off), ("no_background", None)):
                t = time.perf_counter()
                try:
                    reading = laser.measure_depth(on, cal, background=background)
                except laser.LaserDepthError as exc:
                    failures.append({"depth_mm": actual, "background": key == "background", "code": exc.code,
                                     "reason": exc.reason})
                    continue
                finally:
                    timings["independent_laser_depth_ms"].append((time.perf_counter() - t) * 1e3)
                e = abs(reading.depth_mm - view.depth_mm)
                err[key].append(e)
                if key == "no_background":
                    _centre_errors(reading.spots_px, [tr.pixel for tr in truth], centres_without)
                if key == "background":
                    row.append(e)
                    for spot in reading.spots_px:
                        near = min(truth, key=lambda tr: math.hypot(spot[0] - tr.pixel[0], spot[1] - tr.pixel[1]))
                        dx, dy = spot[0] - near.pixel[0], spot[1] - near.pixel[1]
                        centre_err.append(math.hypot(dx, dy))
                        centre_bias.append((dx, dy))
                    for tr in truth:
                        surface = names[board.material_at(*tr.board_mm)]
                        by_surface.setdefault(surface, []).append(e)
        per_depth.append({"depth_mm": actual, "background": _stats(row)})
    bias = np.mean(centre_bias, axis=0) if centre_bias else np.zeros(2)
    return {
        "model": "independent (worlds/imaging/camera_model: own board, rig with unequal lasers, rolled camera, "
                 "speckle, JPEG)",
        "calibration": {"depths_mm": cal_depths, **{k: round(v, 4) for k, v in cal.fit.items()}},
        "per_depth": per_depth,
        "overall": {
            "physical_with_background": _stats(err["background"]),
            "physical_without_background": _stats(err["no_background"]),
            "by_surface_with_background": {k: _stats(v) for k, v in sorted(by_surface.items())},
            "physical_worst_depth_max_mm": max((r["background"]["max"] or 0.0) for r in per_depth),
            "spot_centre_error_px": _stats(centre_err),
            "spot_centre_bias_px": [round(float(bias[0]), 4), round(float(bias[1]), 4)],
            "spot_centres_without_background": _centre_stats(centres_without),
        },
        "failures": failures,
    }


def _centre_errors(found: Any, truth: list[Any], out: list[tuple[float, float]]) -> None:
    """Append each found spot centre minus the nearest beam's true image point (px)."""
    for spot in found:
        near = min(truth, key=lambda t: math.hypot(spot[0] - t[0], spot[1] - t[1]))
        out.append((float(spot[0] - near[0]), float(spot[1] - near[1])))


def _centre_stats(offsets: list[tuple[float, float]]) -> dict[str, Any]:
    """Centre error (distance) statistics and the mean offset per axis: the estimator's bias."""
    mean = np.mean(offsets, axis=0) if offsets else np.zeros(2)
    return {"spot_centre_error_px": _stats([math.hypot(dx, dy) for dx, dy in offsets]),
            "spot_centre_bias_px": [round(float(mean[0]), 4), round(float(mean[1]), 4)]}


def _view_with_spot_on(rig: laser_image.LaserRig, board: board_art.BoardArt, surface: str, depth: float,
                       rng: np.random.Generator, tries: int = 60) -> laser_image.BoardView:
    """A board view at `depth` whose first spot falls on `surface` (any view for "anywhere")."""
    names = [m[0] for m in board_art.MATERIALS]
    view = laser_image.BoardView((120.0, 90.0), depth, 0.0)
    for _ in range(tries):
        yaw = float(rng.uniform(-math.pi, math.pi))
        tilt = (float(rng.normal(0, 0.004)), float(rng.normal(0, 0.004)))
        view = laser_image.BoardView((float(rng.uniform(60, 180)), float(rng.uniform(50, 130))), depth, yaw, tilt)
        if surface == "anywhere":
            return view
        rows, cols = np.nonzero(board.material == names.index(surface))
        j = int(rng.integers(len(rows)))
        target = ((cols[j] + 0.5) * board_art.TEXEL_MM, board.height_mm - (rows[j] + 0.5) * board_art.TEXEL_MM)
        spot = laser_image.spot_truth(rig, view)[0]
        if spot is None:
            continue
        # The spot keeps its offset from the axis point when the board slides under the camera.
        centre = (view.centre_mm[0] + target[0] - spot.board_mm[0], view.centre_mm[1] + target[1] - spot.board_mm[1])
        if not (45.0 < centre[0] < board.width_mm - 45.0 and 45.0 < centre[1] < board.height_mm - 45.0):
            continue
        view = laser_image.BoardView(centre, depth, yaw, tilt)
        spot = laser_image.spot_truth(rig, view)[0]
        if spot is not None and names[board.material_at(*spot.board_mm)] == surface:
            return view
    return view


def spot_centre_bias_own(seed: int, trials: int) -> dict[str, Any]:
    """The spot centre estimator on the own model: found centre minus the beam's projected axis."""
    board = PcbWorld(demo_board(), rng=np.random.default_rng(seed + 5), clock=SimClock())
    board.set_exposure(DEPTH_EXPOSURE)
    rng = np.random.default_rng(seed + 6)
    errors: list[float] = []
    bias: list[tuple[float, float]] = []
    for actual, _ in PAPER_TABLE5:
        for _ in range(trials):
            pose = _pose_for_surface(board, "anywhere", float(actual), rng)
            if pose is None:
                continue
            truth = [s for s in board.sim_spots(pose) if s is not None]
            board.set_lasers(False)
            off = board.render(pose)
            board.set_lasers(True)
            for spot in laser.find_spots(board.render(pose), background=off)[:2]:
                near = min(truth, key=lambda tr: math.hypot(spot.x - tr.pixel[0], spot.y - tr.pixel[1]))
                dx, dy = spot.x - float(near.pixel[0]), spot.y - float(near.pixel[1])
                errors.append(math.hypot(dx, dy))
                bias.append((dx, dy))
    mean = np.mean(bias, axis=0) if bias else np.zeros(2)
    return {"spot_centre_error_px": _stats(errors), "spot_centre_bias_px": [round(float(mean[0]), 4),
                                                                             round(float(mean[1]), 4)]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--quick", action="store_true", help="a smoke run: few trials")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--trackers", default=",".join(tracking.TRACKERS),
                        help=f"comma-separated, from {', '.join(tracking.TRACKERS)}")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    trackers = [t.strip() for t in args.trackers.split(",") if t.strip()]
    for t in trackers:
        if t not in tracking.TRACKERS:
            parser.error(f"unknown tracker {t!r}")
    xy_trials, depth_trials = (3, 1) if args.quick else (8, 3)
    timings: dict[str, list[float]] = {"render_ms": [], "laser_depth_ms": [], "independent_laser_depth_ms": []}
    timings.update({f"{t}_iteration_ms": [] for t in trackers})
    started = time.perf_counter()
    xy = run_xy(args.seed, xy_trials, trackers, timings)
    depth = run_depth(args.seed, depth_trials, timings)
    depth["spot_centres_with_background"] = spot_centre_bias_own(args.seed, depth_trials)
    depth_independent = run_depth_independent(args.seed, 2 if args.quick else 4, timings)
    # The better tracker: fewest failed alignments first, then the smaller worst error.
    best_tracker = min(trackers, key=lambda t: (len(xy["ours"][t]["failures"]),
                                                xy["ours"][t]["err_mm"]["max"] or math.inf))
    best = xy["ours"][best_tracker]
    ours_depth = depth["overall"]["physical_mask_pad_silkscreen"]
    speed = {
        "laser_depth_ms_median": _percentile(timings["laser_depth_ms"], 50),
        "laser_depth_ms_p95": _percentile(timings["laser_depth_ms"], 95),
        "independent_laser_depth_ms_median": _percentile(timings["independent_laser_depth_ms"], 50),
        "ibvs_iteration_ms_median": best["iteration_ms_median"],
        "ibvs_iteration_ms_p95": best["iteration_ms_p95"],
        "ibvs_tracker": best_tracker,
        "render_ms_median (simulation, not ours)": _percentile(timings["render_ms"], 50),
        "paper_loop_fps": 16,
        "paper_loop_ms": round(1000 / 16, 1),
    }
    ind = depth_independent["overall"]
    all_converged = all(v["converged"] == v["trials"] for v in best["per_depth"].values())
    checks = {
        "xy_err_mm_max <= 0.2": all_converged and best["err_mm"]["max"] is not None
        and best["err_mm"]["max"] <= TARGETS["xy_err_mm_max"],
        "depth_err_mm_mean <= 0.2": ours_depth["mean"] is not None
        and ours_depth["mean"] <= TARGETS["depth_err_mm_mean"],
        "depth_err_mm_max_every_depth <= 0.5": depth["overall"]["physical_worst_depth_max_mm"]
        <= TARGETS["depth_err_mm_max"],
        "laser_depth_ms <= 5": (speed["laser_depth_ms_median"] or math.inf) <= TARGETS["laser_depth_ms"],
        "independent: depth_err_mm_mean <= 0.2": (ind["physical_with_background"]["mean"] or math.inf)
        <= TARGETS["depth_err_mm_mean"],
        "independent: depth_err_mm_max <= 0.5": (ind["physical_with_background"]["max"] or math.inf)
        <= TARGETS["depth_err_mm_max"],
        "independent, no laser-off frame: depth_err_mm_mean <= 0.2":
        (ind["physical_without_background"]["mean"] or math.inf) <= TARGETS["depth_err_mm_mean"],
        "independent, no laser-off frame: depth_err_mm_max <= 0.5":
        (ind["physical_without_background"]["max"] or math.inf) <= TARGETS["depth_err_mm_max"],
        "independent: laser_depth_ms <= 5": (speed["independent_laser_depth_ms_median"] or math.inf)
        <= TARGETS["laser_depth_ms"],
        "ibvs_iteration_ms <= 15": (speed["ibvs_iteration_ms_median"] or math.inf) <= TARGETS["ibvs_iteration_ms"],
    }
    result = {
        "bench": "pcb_accuracy", "seed": args.seed, "quick": args.quick, "threads": 1,
        "config": _config_summary(),
        "xy": xy, "depth": depth, "depth_independent_model": depth_independent, "speed": speed,
        "targets": TARGETS, "checks": checks,
        "elapsed_s": round(time.perf_counter() - started, 1),
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(json.dumps({"checks": checks, "speed": speed, "xy_best": best["err_mm"],
                          "depth": depth["overall"]["physical_mask_pad_silkscreen"],
                          "depth_independent_model": ind}, indent=1))
    return 0


def _config_summary() -> dict[str, Any]:
    cfg = PcbWorldConfig()
    return {"camera": {**asdict(cfg.camera), "focal_px": round(cfg.camera.focal_px, 2)},
            "lasers": asdict(cfg.lasers),
            "board_placement_error_mm": cfg.placement_error_mm, "board_placement_yaw_deg": cfg.placement_yaw_deg,
            "robot_execution_error": "1 % gain and 0.02 mm noise per axis per move"}


if __name__ == "__main__":
    sys.exit(main())
