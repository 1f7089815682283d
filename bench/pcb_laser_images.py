"""Calibration images of a station's simulated laser end-effector, for ``cell vision laser-calibrate``.

    python bench/pcb_laser_images.py --out /tmp/cal            # the pcb_repair station
    cell vision laser-calibrate /tmp/cal/*.png --depths 200 225 250 275 300 325 350 375 400 \\
        -o trees/pcb_repair/laser.json
    python bench/pcb_laser_images.py --check trees/pcb_repair/laser.json --json

The station's ``[sim]`` world (with its fixed laser mounting, ``[sim.lasers] mount_seed``) is put
over a plain solder-mask panel and photographed from each depth, the camera looking straight down at
the panel's middle: what a person does on a real cell with a flat board and a height gauge (paper
3.3; docs/laser-calibration.md). ``--check CAL.json`` measures a calibration file against fresh
views of the demo board at the paper's Table 5 depths (the spots on whatever they fall on, with a
lasers-off frame subtracted, as the station measures) and prints the errors as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from algo.geometry import Pose
from algo.vision import laser
from catalog.boards import BoardLayout
from cell.clock import SimClock
from cell.station.config import load_station_config
from cell.station.devices import build_world
from worlds.pcb.render import plain_panel
from worlds.pcb.world import PcbWorld

DEPTHS = (200.0, 225.0, 250.0, 275.0, 300.0, 325.0, 350.0, 375.0, 400.0)
PAPER_TABLE5_DEPTHS = (200, 210, 220, 230, 240, 250, 320, 340, 360, 380, 400)


def station_world(station: str) -> PcbWorld:
    config = load_station_config(station)
    world = build_world(config, SimClock(1.0 / config.tick_hz))
    if not isinstance(world, PcbWorld):
        raise SystemExit(f"{station}: its [sim] world is not the PCB world")
    return world


def camera_over(world: PcbWorld, x: float, y: float, depth: float, yaw: float = 0.0) -> Pose:
    """The tool pose that puts the camera's optical centre `depth` mm straight above (x, y)."""
    off = np.asarray(world.config.camera.offset_mm, float)
    c, s = np.cos(yaw), np.sin(yaw)
    dx, dy = c * off[0] - s * off[1], s * off[0] + c * off[1]
    return Pose(x - dx, y - dy, world.config.board_z_mm + depth - off[2], 0.0, 0.0, yaw)


def panel_images(world: PcbWorld, depths: tuple[float, ...]) -> list[np.ndarray]:
    panel = PcbWorld(BoardLayout(()), world.config, rng=np.random.default_rng(0), clock=SimClock(),
                     features=plain_panel(160.0, 100.0), laser_rays=world.laser_rays)
    x, y = panel.board_to_world(80.0, 50.0)
    images = []
    for depth in depths:
        pose = camera_over(panel, x, y, depth)
        assert abs(panel.camera_depth_mm(pose) - depth) < 1e-6
        images.append(panel.render(pose))
    return images


def check(world: PcbWorld, cal: laser.LaserCalibration, seed: int) -> dict[str, object]:
    """Depth errors over the demo board: each depth, spots wherever they fall near a component."""
    rng = np.random.default_rng(seed)
    refs = [c.ref for c in world.layout.to_remove()]
    rows = []
    for depth in PAPER_TABLE5_DEPTHS:
        errors, failures = [], []
        for ref in refs:
            x, y = world.sim_component_xy(ref)
            pose = camera_over(world, x, y, float(depth), float(rng.uniform(-np.pi, np.pi)))
            world.set_lasers(False)
            background = world.render(pose)
            world.set_lasers(True)
            try:
                reading = laser.measure_depth(world.render(pose), cal, background=background)
                errors.append(abs(reading.depth_mm - world.camera_depth_mm(pose)))
            except laser.LaserDepthError as exc:
                failures.append(exc.code)
        rows.append({"depth_mm": depth, "n": len(errors), "mean_mm": round(float(np.mean(errors)), 4) if errors
                     else None, "max_mm": round(float(np.max(errors)), 4) if errors else None, "failures": failures})
    every = [r["max_mm"] for r in rows if r["max_mm"] is not None]
    return {"per_depth": rows, "max_mm": max(every) if every else None, "fit": cal.fit}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--station", default="pcb_repair", help="station name or path (default pcb_repair)")
    parser.add_argument("--out", metavar="DIR", help="write z200.png ... z400.png here")
    parser.add_argument("--check", metavar="CAL.json", help="measure this calibration on the demo board")
    parser.add_argument("--seed", type=int, default=1, help="poses of --check")
    parser.add_argument("--json", action="store_true", help="print JSON")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    world = station_world(args.station)
    out: dict[str, object] = {"station": args.station, "depths_mm": list(DEPTHS)}
    if args.out:
        folder = Path(args.out)
        folder.mkdir(parents=True, exist_ok=True)
        names = []
        for depth, image in zip(DEPTHS, panel_images(world, DEPTHS)):
            name = folder / f"z{depth:03.0f}.png"
            cv2.imwrite(str(name), image)
            names.append(str(name))
        out["images"] = names
        out["command"] = ("cell vision laser-calibrate " + " ".join(names) + " --depths "
                          + " ".join(f"{d:g}" for d in DEPTHS) + " -o CAL.json")
    if args.check:
        out["check"] = check(world, laser.load_calibration(args.check), args.seed)
    print(json.dumps(out, indent=None if args.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
