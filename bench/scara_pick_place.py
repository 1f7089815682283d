"""Positioning error of the vision-guided SCARA pick and place over 50 placements, next to seed 001's figure.

    python bench/scara_pick_place.py [--json] [--placements N] [--frames N] [--seed N]

Sections:

- ``positioning``: the station ``scara_pick_place`` run on its simulated cell (stepped SCARA with
  its seeded 0.02 mm repeatability, the shipped calibration files) until N cylinders have been put
  down; the error of each placement is where the cylinder landed minus the true hole centre, per
  axis. Mean and max of |e_x|, |e_y| next to the paper's mean (0.314, 0.155) mm over its 50
  placements (seed 001, section V.B, eq. 2).
- ``hole_detection``: the hole alone, on `--frames` frames of random plates over region B: the
  error of the detected centre against the truth, for ours (`algo.vision.circles`: undistorted
  image, Canny, round-contour filter, sub-pixel edges, least-squares circle in the plane), for the
  paper's method as it describes it (edges -> holes filled -> filtered by area and solidity -> the
  filled region's centroid, on the undistorted image; section V.A) and for ours on the raw image
  without undistortion (what leaving out section III costs).
- ``timing``: milliseconds per frame of ours (undistortion included) and of the paper-style
  baseline, median and 95th percentile.

The simulation is kinder than the paper's lab (flat lighting, exact shapes, a calibration made from
noise-free boards), so our errors are a lower bound for a real cell, and the baseline run on the
same frames is the fairer comparison of the detection methods.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from algo.vision.circles import canny_edges, find_circles
from cell.clock import SimClock
from cell.services import Services
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry
from devices.factory import WorldContext
from skills.holes import station_camera
from skills.station_camera import StationCamera
from worlds.scara.world import PAPER_MEAN_ERROR_MM, ScaraCellWorld

STATION = "scara_pick_place"
HOLE_MM = 22.0


def positioning(placements: int, seed: int) -> dict[str, Any]:
    config = load_station_config(STATION)
    station = Station(config, NodeRegistry.default(), StationOptions(sim=True, seed=seed,
                                                                     sim_overrides={"parts": placements}))
    started = time.perf_counter()
    try:
        station.build()
        station.connect()
        world = station.world
        assert isinstance(world, ScaraCellWorld)
        station.run(until=lambda s: world.finished(), max_sim_s=60.0 * placements)
        summary = world.summary()
    finally:
        station.close()
    errors = summary["positioning_error_mm"]
    return {"placements": summary["placements"], "in_hole": summary["in_hole"],
            "mean_abs_error_mm": errors.get("mean_abs"), "max_abs_error_mm": errors.get("max_abs"),
            "mean_radial_mm": errors.get("mean_radial"), "max_radial_mm": errors.get("max_radial"),
            "paper_mean_abs_error_mm": list(PAPER_MEAN_ERROR_MM), "robot_repeatability_mm": world.repeatability_mm,
            "sim_time_s": round(station.clock.now(), 1), "wall_s": round(time.perf_counter() - started, 2)}


def paper_style_hole(image: np.ndarray, to_plane: Callable[[np.ndarray], np.ndarray],
                     roi: tuple[int, int, int, int], diameter_px: float) -> tuple[float, float] | None:
    """Seed 001, section V.A as written: an edge image, each closed edge filled, the filled regions
    filtered by area and solidity (and roundness), the centre of the one kept is its centroid (px)."""
    x0, y0, x1, y1 = roi
    edges, _ = canny_edges(image[y0:y1, x0:x1])
    contours, _ = cv2.findContours(edges, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    expected = math.pi * (0.5 * diameter_px) ** 2
    best: tuple[float, float, float] | None = None
    for contour in contours:
        area = cv2.contourArea(contour)
        if not 0.7 * expected <= area <= 1.3 * expected:
            continue
        hull = cv2.contourArea(cv2.convexHull(contour))
        if hull <= 0 or area / hull < 0.95:
            continue
        bx, by, bw, bh = cv2.boundingRect(contour)
        mask = np.zeros((bh + 2, bw + 2), np.uint8)
        cv2.drawContours(mask, [contour - (bx - 1, by - 1)], -1, 255, thickness=cv2.FILLED)
        m = cv2.moments(mask, binaryImage=True)
        if m["m00"] == 0:
            continue
        mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
        common = math.sqrt(((mu20 - mu02) / 2) ** 2 + mu11 ** 2)
        major, minor = (mu20 + mu02) / 2 + common, (mu20 + mu02) / 2 - common
        if minor <= 0 or math.sqrt(1 - minor / major) > 0.4:        # eccentricity: round only
            continue
        cx, cy = x0 + bx - 1 + m["m10"] / m["m00"], y0 + by - 1 + m["m01"] / m["m00"]
        inside = float(image[int(cy), int(cx)])
        if inside > float(np.median(image[y0:y1, x0:x1])) + 40:      # a bright disc, not a hole
            continue
        score = abs(area - expected)
        if best is None or score < best[2]:
            best = (cx, cy, score)
    if best is None:
        return None
    p = to_plane(np.array([[best[0], best[1]]]))[0]
    return (float(p[0]), float(p[1]))


def _stats(errors: list[tuple[float, float]], misses: int) -> dict[str, Any]:
    e = np.abs(np.array(errors, dtype=float).reshape(-1, 2))
    if not len(e):
        return {"found": 0, "missed": misses}
    return {"found": len(e), "missed": misses, "mean_abs_error_mm": [round(float(v), 4) for v in e.mean(axis=0)],
            "max_abs_error_mm": [round(float(v), 4) for v in e.max(axis=0)]}


def _ms(samples: list[float]) -> dict[str, float]:
    a = np.array(samples) * 1000.0
    return {"median": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2)}


def hole_detection(frames: int, seed: int) -> tuple[dict[str, Any], dict[str, Any]]:
    config = load_station_config(STATION)
    world = ScaraCellWorld(WorldContext(config.sim.params, SimClock(0.02), seed, config.directory))
    camera = station_camera(_Holder(config))
    plain = StationCamera(camera.plane, None, camera.centre_mm, camera.source)   # no undistortion
    box = world.layout.region_b
    results: dict[str, list[tuple[float, float]]] = {"ours": [], "paper_style": [], "ours_without_undistortion": []}
    misses = dict.fromkeys(results, 0)
    times: dict[str, list[float]] = {"ours": [], "paper_style": []}
    scale = camera.plane.mm_per_px((640.0, 480.0))
    for _ in range(frames):
        world.plate = world._new_plate()
        truth = world.plate.hole
        assert truth is not None
        raw = world.frame()
        for name, cal in (("ours", camera), ("ours_without_undistortion", plain)):
            started = time.perf_counter()
            image = cal.undistort(raw)
            roi = _roi(cal, box)
            search = find_circles(image, lambda p, c=cal: c.to_robot(p), diameter_mm=HOLE_MM, tolerance_mm=1.0,
                                  polarity="dark", roi_px=roi)
            if name == "ours":
                times["ours"].append(time.perf_counter() - started)
            if search.found:
                c = search.found[0]
                results[name].append((c.x_mm - truth[0], c.y_mm - truth[1]))
            else:
                misses[name] += 1
        started = time.perf_counter()
        image = camera.undistort(raw)
        found = paper_style_hole(image, camera.to_robot, _roi(camera, box), HOLE_MM / scale)
        times["paper_style"].append(time.perf_counter() - started)
        if found is None:
            misses["paper_style"] += 1
        else:
            results["paper_style"].append((found[0] - truth[0], found[1] - truth[1]))
    detection = {name: _stats(errs, misses[name]) for name, errs in results.items()}
    detection["frames"] = frames
    timing = {"ours_ms_per_frame": _ms(times["ours"]), "paper_style_ms_per_frame": _ms(times["paper_style"]),
              "frame_px": list(world.camera.model.size)}
    return detection, timing


def _roi(cal: StationCamera, box: Any) -> tuple[int, int, int, int]:
    px = cal.to_image(box.corners())
    return (int(px[:, 0].min()) - 40, int(px[:, 1].min()) - 40, int(px[:, 0].max()) + 40, int(px[:, 1].max()) + 40)


class _Holder:
    """Enough of a node for `station_camera`: the services with the station config."""

    def __init__(self, config: Any) -> None:
        self.ctx = TreeContext(clock=SimClock(0.02), services=Services(station=config))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--placements", type=int, default=50, help="placements in the station run (paper: 50)")
    parser.add_argument("--frames", type=int, default=50, help="frames for the hole-detection comparison")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    detection, timing = hole_detection(args.frames, args.seed)
    report = {"bench": "scara_pick_place", "seed": args.seed,
              "positioning": positioning(args.placements, args.seed),
              "hole_detection": detection, "timing": timing}
    if args.json:
        print(json.dumps(report))
    else:
        json.dump(report, sys.stdout, indent=2)
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
