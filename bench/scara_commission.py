"""Commissioning the simulated SCARA cell's camera, and how close the result is to the simulated truth.

    python bench/scara_commission.py [--json] [--write DIR] [--views N] [--seed N] [--station NAME]

What a person does on the real cell (seed 001, section III), done on the simulated one with the
project's own calibration code:

1. ``--views`` checkerboard shots (9 x 6 inner corners, 21.70 mm squares: the paper's square size)
   at random tilts in front of the station's camera (`worlds.imaging.calibration_boards`, rendered through the
   camera's true lens), then `algo.calibration.intrinsics.calibrate_camera` (what
   ``cell calibrate camera`` runs): the camera file;
2. the same board lying flat on a plate of the plate's thickness, so its corners are in the plane of
   the plate's top face (section IV: "the detected object is in the same plane of the calibration
   checkboard"), at six places over the view, its origin touched with the robot: the corners are
   found (`algo.calibration.board.find_board`), undistorted with the new camera file and paired
   with their robot X/Y (the board's x axis along the robot's -x, as eq. 1 of the paper has it),
   then `algo.calibration.homography.fit_plane_homography` (``cell calibrate homography --camera``):
   the plane file.

``--write DIR`` saves ``camera.json`` and ``plane.json`` there (the station's [calibration] names
them). The JSON report gives the calibration's own residuals and its errors against the truth the
calibration cannot see: robot points on the plate's top plane and on the cylinders' top plane
(22 mm higher) projected through the true camera, then mapped back through the files
(`skills.station_camera.StationCamera`), mm.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from algo.calibration import files
from algo.calibration.board import Checkerboard, find_board
from algo.calibration.homography import fit_plane_homography
from algo.calibration.intrinsics import calibrate_camera
from algo.calibration.undistort import Undistorter
from cell.clock import SimClock
from cell.station.config import load_station_config
from devices.factory import WorldContext
from skills.station_camera import StationCamera
from worlds.imaging.calibration_boards import BoardRenderer, BoardTruth, CameraTruth, calibration_set
from worlds.imaging.calibration_boards import Optics as BoardOptics
from worlds.scara.world import ScaraCellWorld

BOARD = BoardTruth(9, 6, 21.7)          # seed 001, section III: 21.70 mm squares
CHECKERBOARD = Checkerboard(9, 6, 21.7)
OPTICS = BoardOptics(blur_px=1.0, noise=2.0)
# Board origins on the plate's top plane (robot mm): inner corners from x0 - 173.6 to x0 and from
# y0 to y0 + 108.5, the outer squares still in view.
PLACES = [(362.0, -80.0), (362.0, -54.0), (362.0, -29.0), (418.0, -80.0), (418.0, -54.0), (418.0, -29.0)]


def world_of(station: str, seed: int) -> ScaraCellWorld:
    config = load_station_config(station)
    return ScaraCellWorld(WorldContext(config.sim.params, SimClock(0.02), seed, config.directory))


def flat_board_pairs(world: ScaraCellWorld, undistorter: Undistorter, rng: np.random.Generator
                     ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(undistorted px, robot mm, notes) of the board corners over all `PLACES`."""
    model = world.camera.model
    truth = CameraTruth(model.camera_matrix, model.dist_coeffs, model.size)
    renderer = BoardRenderer(truth, BOARD, OPTICS)
    z = world.layout.plate_top_z
    obj = BOARD.object_points()
    image_pts, robot_pts, notes = [], [], []
    for x0, y0 in PLACES:
        x_dir, y_dir = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        rvec, tvec = model.pose_of((x0, y0, z), x_dir, y_dir)
        view = renderer.render(rvec, tvec, rng)
        found = find_board(view.image, CHECKERBOARD)
        if not found.found or found.corners is None:
            notes.append(f"board at ({x0:g}, {y0:g}) mm: {found.note}")
            continue
        corners = found.corners
        assert view.corners is not None
        # Which corner is the origin is known on the real board (it is marked, and the robot touched
        # it); the truth settles the detector's half-turn reading the same way.
        if np.linalg.norm(corners[0] - view.corners[0]) > np.linalg.norm(corners[-1] - view.corners[0]):
            corners = corners[::-1]
        robot = np.array([x0, y0]) + obj[:, :1] * x_dir[:2] + obj[:, 1:2] * y_dir[:2]
        image_pts.append(undistorter.points(corners))
        robot_pts.append(robot)
    if not image_pts:
        raise SystemExit("error: the flat board was found nowhere: " + "; ".join(notes))
    return np.vstack(image_pts), np.vstack(robot_pts), notes


def truth_check(world: ScaraCellWorld, camera: StationCamera) -> dict[str, Any]:
    """Errors of the calibrated mapping on the working plane and 22 mm above it, against the truth."""
    model = world.camera.model
    lay = world.layout
    out: dict[str, Any] = {}
    xs = np.linspace(lay.region_a.x[0], lay.region_b.x[1], 15)
    ys = np.linspace(min(lay.region_a.y[0], lay.region_b.y[0]), max(lay.region_a.y[1], lay.region_b.y[1]), 11)
    grid = np.array([(x, y) for x in xs for y in ys])
    for name, z in (("plate_top_plane", lay.plate_top_z), ("cylinder_top_plane", lay.cylinder_top_z)):
        raw = model.project(np.column_stack((grid, np.full(len(grid), z))))
        undistorted = camera.undistorter.points(raw) if camera.undistorter is not None else raw
        back = camera.to_robot(undistorted, z - lay.plate_top_z)
        err = np.linalg.norm(back - grid, axis=1)
        out[name] = {"rms_mm": round(float(np.sqrt(np.mean(err ** 2))), 4), "max_mm": round(float(err.max()), 4)}
    centre = camera.centre_mm
    if centre is not None:
        true_c = np.array([*model.at_mm[:2], model.at_mm[2] - lay.plate_top_z])
        out["optical_centre_error_mm"] = [round(float(v), 3) for v in centre - true_c]
    return out


def commission(station: str, seed: int, views: int, out_dir: Path) -> dict[str, Any]:
    world = world_of(station, seed)
    model = world.camera.model
    truth = CameraTruth(model.camera_matrix, model.dist_coeffs, model.size)
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    shots = calibration_set(truth, BOARD, views, rng, distance_mm=(260.0, 480.0), optics=OPTICS)
    cam = calibrate_camera([(f"shot{i:02d}.png", v.image) for i, v in enumerate(shots)], CHECKERBOARD)
    undistorter = Undistorter.from_calibration(cam)
    image_pts, robot_pts, notes = flat_board_pairs(world, undistorter, rng)
    plane = fit_plane_homography(image_pts, robot_pts, ransac_mm=1.0, image_size=model.size, undistorted=True)
    seconds = time.perf_counter() - started
    out_dir.mkdir(parents=True, exist_ok=True)
    files.save(cam, out_dir / "camera.json")
    files.save(plane, out_dir / "plane.json", camera_file="camera.json")
    station_camera = StationCamera.from_files(out_dir / "plane.json", out_dir / "camera.json")
    field_rms, field_max = truth.distortion_field_error_px(cam.dist_coeffs)
    return {
        "station": station,
        "seed": seed,
        "camera": {"views": views, "used": len(cam.used_views()), "rms_px": round(float(cam.rms_px), 4),
                   "model": cam.model, "focal_error_pct": round(truth.focal_error_pct(cam.camera_matrix), 4),
                   "principal_error_px": round(truth.principal_error_px(cam.camera_matrix), 3),
                   "distortion_field_error_px": {"rms": round(field_rms, 4), "max": round(field_max, 4)}},
        "plane": {"pairs": len(image_pts), "rms_mm": round(plane.rms_mm, 4), "max_mm": round(plane.max_mm, 4),
                  "warnings": plane.warnings, "notes": notes},
        "against_truth": truth_check(world, station_camera),
        "paper_reprojection_rms_px": 0.05,
        "seconds": round(seconds, 1),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the report as one JSON object")
    parser.add_argument("--write", type=Path, default=None, metavar="DIR",
                        help="write camera.json and plane.json to DIR (default: a temporary folder)")
    parser.add_argument("--views", type=int, default=20, help="checkerboard shots for the intrinsics")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--station", default="scara_pick_place")
    args = parser.parse_args(argv)
    if args.write is not None:
        report = commission(args.station, args.seed, args.views, args.write)
        report["written"] = str(args.write)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            report = commission(args.station, args.seed, args.views, Path(tmp))
    if args.json:
        print(json.dumps(report))
    else:
        json.dump(report, sys.stdout, indent=2)
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
