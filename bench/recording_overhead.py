#!/usr/bin/env python3
"""Recording overhead: what the rerun recorder adds to a station tick, and how much it writes.

One run, the same seeded simulated station in each mode, tick for tick (the simulation is
deterministic, so tick i does the same work in every mode and the per-tick difference is the
recorder's cost):

- ``off``: no recorder;
- ``no_images``: recorder on, camera frames not recorded;
- ``images``: recorder on, every published frame JPEG-compressed on the worker thread.

A camera publishes a 1292 x 964 frame (the QC station's fixed camera) with overlays every
`--frame-every` ticks in every mode (pre-rendered, so publishing costs the same everywhere).
Then a one-hour simulated run with recording on (no images) gives bytes per hour and the
process's RSS over the hour (memory must stay bounded).

Targets (issue 6): <= 150 us added per tick without images; image logging never delays a tick
(the frame hand-off is a queue put; compare the p99 of ``images`` with ``no_images``); <= 50 MB
per hour without images. For scale: one ``rr.log`` of a scalar costs about 40 us on this machine
and a 1292 x 964 JPEG about 3.5 ms, so logging each node each tick could not meet the target.

    python bench/recording_overhead.py --json
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cell.recording import Recorder, RecordingOptions, SinkOptions
from cell.station.config import shipped_trees_dir
from cell.station.runtime import Station, StationOptions
from cell.telemetry import Overlay

FRAME_SIZE = (1292, 964)


def station_file(workdir: Path) -> tuple[Path, str]:
    """The QC station when it is there, else the starter station `cell new` writes."""
    qc = shipped_trees_dir() / "qc_station.toml"
    if qc.is_file():
        return qc, "qc_station"
    from cell.cli.main import main

    with contextlib.redirect_stdout(io.StringIO()):  # `cell new` says what it wrote; --json prints one line
        main(["new", "bench_demo", "--dir", str(workdir)])
    return workdir / "bench_demo.toml", "starter (cell new; the QC station is not in trees/ yet)"


def frames() -> list[tuple[np.ndarray, list[Overlay]]]:
    """A few pre-rendered backlit frames of a plate with holes, with the overlays a measurement draws."""
    out = []
    rng = np.random.default_rng(4)
    width, height = FRAME_SIZE
    for k in range(4):
        image = np.full((height, width), 235, np.uint8)
        x0, y0 = 400 + 30 * k, 300
        corners = np.array([[x0, y0], [x0 + 500, y0], [x0 + 500, y0 + 330], [x0, y0 + 330]], float)
        cv2.fillConvexPoly(image, corners.astype(np.int32), 25)
        holes = [(x0 + 125.0, y0 + 165.0, 50.0), (x0 + 375.0, y0 + 165.0, 30.0)]
        for cx, cy, r in holes:
            cv2.circle(image, (int(cx), int(cy)), int(r), 235, -1)
        image = cv2.add(image, rng.integers(0, 12, image.shape, dtype=np.uint8))
        overlays = [Overlay("contour", points=corners.tolist(), label="bracket")]
        overlays += [Overlay("circle", center=(cx, cy), radius=r, label=f"d={2 * r / 10:.2f} mm")
                     for cx, cy, r in holes]
        overlays += [Overlay("arrow", points=[[x0 + 250, y0 + 165], [x0 + 450, y0 + 165]], colour=(255, 0, 0)),
                     Overlay("arrow", points=[[x0 + 250, y0 + 165], [x0 + 250, y0 + 40]], colour=(0, 255, 0)),
                     Overlay("point", center=(x0 + 250.0, y0 + 165.0), label="centroid"),
                     Overlay("text", center=(x0, y0 - 20.0), label="60.02 x 40.01 mm: accept")]
        out.append((image, overlays))
    return out


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def run(toml: Path, ticks: int, *, record: Path | None, images: bool, frame_every: int,
        pictures: list[tuple[np.ndarray, list[Overlay]]], sample: Callable[[Station, int], None] | None = None,
        paced_hz: float = 0.0, segment_s: float = 3600.0) -> dict[str, Any]:
    station = Station.open(toml, options=StationOptions(sim=True, seed=3))
    station.connect()
    recorder = None
    if record is not None:
        recorder = Recorder.attach(station, RecordingOptions(sinks=SinkOptions(record=record), images=images,
                                                             segment_s=segment_s))
    times: list[float] = []
    publish: list[float] = []
    perf = time.perf_counter
    next_tick = perf()
    try:
        for i in range(ticks):
            if paced_hz:
                # As the daemon ticks: at a fixed rate on the wall clock, the worker busy in between.
                next_tick += 1.0 / paced_hz
                time.sleep(max(0.0, next_tick - perf()))
            start = perf()
            station.tick()
            times.append(perf() - start)
            if frame_every and i % frame_every == 0:
                image, overlays = pictures[(i // frame_every) % len(pictures)]
                # Published between ticks here so its hand-off is timed on its own; a skill publishes
                # inside its tick, where the same put_nowait is all the tick pays.
                t0 = perf()
                station.telemetry.publish("frame", camera="fixed_camera", image=image, timestamp=0.0, seq=i,
                                          overlays=overlays)
                publish.append(perf() - t0)
            if sample is not None:
                sample(station, i)
            station.advance()
    finally:
        station.close()
        t0 = perf()
        if recorder is not None:
            recorder.close()
        close_s = perf() - t0
    segments = [Path(p) for p in recorder.stats.segments] if recorder is not None else []
    return {"times": times, "publish": publish, "close_s": close_s, "sim_s": ticks / station.config.tick_hz,
            "bytes": sum(p.stat().st_size for p in segments), "segments": len(segments),
            "stats": recorder.stats.to_json() if recorder is not None else None}


def us(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return round(ordered[min(len(ordered) - 1, int(q * len(ordered)))] * 1e6, 1) if ordered else 0.0


def added(base: list[float], other: list[float]) -> dict[str, float]:
    diff = [b - a for a, b in zip(base, other)]
    return {"median": round(statistics.median(diff) * 1e6, 1), "mean": round(statistics.fmean(diff) * 1e6, 1)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=3000, help="ticks per mode (default 3000 = 60 s at 50 Hz)")
    parser.add_argument("--frame-every", type=int, default=10, help="a camera frame every N ticks (default 10)")
    parser.add_argument("--paced-ticks", type=int, default=750,
                        help="ticks of the real-time (50 Hz wall clock) runs with and without images (default 750)")
    parser.add_argument("--hour-s", type=float, default=3600.0, help="length of the long run in station seconds")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        toml, which = station_file(work)
        pictures = frames()
        common = {"frame_every": args.frame_every, "pictures": pictures}
        run(toml, 200, record=work / "warm.rrd", images=True, **common)  # imports, first-call costs
        off = run(toml, args.ticks, record=None, images=False, **common)
        no_img = run(toml, args.ticks, record=work / "noimg.rrd", images=False, **common)
        img = run(toml, args.ticks, record=work / "img.rrd", images=True, **common)

        paced = {"ticks": args.paced_ticks, "frame_every": args.frame_every, "pictures": pictures,
                 "paced_hz": 50.0}
        paced_no_img = run(toml, record=work / "p-noimg.rrd", images=False, **paced)
        paced_img = run(toml, record=work / "p-img.rrd", images=True, **paced)

        hz = 50.0
        hour_ticks = int(args.hour_s * hz)
        hours: dict[str, dict[str, Any]] = {}
        for mode, record in (("off", None), ("no_images", work / "hour.rrd")):
            rss: list[tuple[float, float]] = []

            def sample(station: Station, i: int, rss: list[tuple[float, float]] = rss) -> None:
                if i % int(300 * hz) == 0 or i == hour_ticks - 1:  # every 5 simulated minutes, and the end
                    rss.append((round(station.clock.now() / 60, 1), round(rss_mb(), 1)))

            wall = time.perf_counter()
            # 15-minute segments: the file sink keeps a manifest entry per chunk until a segment's
            # footer is written, so rotation is what bounds the SDK's memory on a long run.
            result = run(toml, hour_ticks, record=record, images=False, frame_every=0, pictures=pictures,
                         sample=sample, segment_s=900.0)
            result["wall_s"] = time.perf_counter() - wall
            result["rss"] = rss
            hours[mode] = result

    per_hour = 3600.0 / no_img["sim_s"]
    result = {
        "station": which,
        "ticks_per_mode": args.ticks,
        "frame_every_ticks": args.frame_every,
        "frame_px": list(FRAME_SIZE),
        "tick_us": {
            "off": {"median": us(off["times"], 0.5), "p99": us(off["times"], 0.99)},
            "no_images": {"median": us(no_img["times"], 0.5), "p99": us(no_img["times"], 0.99)},
            "images": {"median": us(img["times"], 0.5), "p99": us(img["times"], 0.99)},
        },
        "added_us_per_tick_no_images": added(off["times"], no_img["times"])["median"],
        "added_us_per_tick_no_images_mean": added(off["times"], no_img["times"])["mean"],
        "added_us_per_tick_images": added(off["times"], img["times"])["median"],
        "added_us_per_tick_images_mean": added(off["times"], img["times"])["mean"],
        "frame_handoff_us": {"median": us(img["publish"], 0.5), "max": us(img["publish"], 1.0)},
        "frames": {"written": img["stats"]["frames_written"], "dropped": img["stats"]["frames_dropped"]},
        "realtime_50hz": {
            "ticks": args.paced_ticks,
            "tick_us_no_images": {"median": us(paced_no_img["times"], 0.5), "p99": us(paced_no_img["times"], 0.99),
                                  "max": us(paced_no_img["times"], 1.0)},
            "tick_us_images": {"median": us(paced_img["times"], 0.5), "p99": us(paced_img["times"], 0.99),
                               "max": us(paced_img["times"], 1.0)},
            "frame_handoff_us": {"median": us(paced_img["publish"], 0.5), "max": us(paced_img["publish"], 1.0)},
            "frames": {"written": paced_img["stats"]["frames_written"],
                       "dropped": paced_img["stats"]["frames_dropped"]},
        },
        "bytes_per_minute_no_images": round(no_img["bytes"] * 60.0 / no_img["sim_s"]),
        "bytes_per_hour_no_images_extrapolated": round(no_img["bytes"] * per_hour),
        "bytes_per_minute_images": round(img["bytes"] * 60.0 / img["sim_s"]),
        "bytes_per_hour_images": round(img["bytes"] * 3600.0 / img["sim_s"]),
        "long_run": {
            "station_s": hours["no_images"]["sim_s"], "segments": hours["no_images"]["segments"],
            "bytes": hours["no_images"]["bytes"],
            "wall_s": {mode: round(h["wall_s"], 1) for mode, h in hours.items()},
            # RSS every 5 simulated minutes, with the recorder and without (the simulated world itself
            # keeps every part it made, so some growth is the world's).
            "rss_mb_by_minute": {mode: h["rss"] for mode, h in hours.items()},
            "rss_growth_mb": {mode: round(h["rss"][-1][1] - h["rss"][0][1], 1) for mode, h in hours.items()},
        },
        "bytes_per_hour_no_images": round(hours["no_images"]["bytes"] * 3600.0 / hours["no_images"]["sim_s"]),
        "close_s": round(img["close_s"], 3),
        "targets": {"added_us_per_tick_no_images": 150, "bytes_per_hour_no_images": 50_000_000},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
