#!/usr/bin/env python3
"""Simulation speed of the QC station: simulated seconds per wall second, and what a tick costs.

The shipped ``qc_station`` on its simulated cell (``qc_cell``), as ``cell run qc_station --sim --parts
N`` runs it (part records in SQLite, telemetry on), for N parts (default 200), in one process:

- ``no_recording``: no rerun recorder;
- ``recording``: the rerun recorder on (``cell.recording``, the station's [recording] options, a file
  sink in a temporary folder), camera frames included; ``null`` when the recorder is not installed.

Same seed in both modes, so both simulate the same run tick for tick. Reported per mode: simulated
seconds, wall seconds and process CPU seconds (this machine is shared: CPU time shows what the run
itself costs when other jobs compete for the cores), ticks, and per-tick microseconds of the whole
station tick, of the tree alone and of the world's step (median, p99, mean). A breakdown says where
the time of the no-recording run goes: camera rendering, image processing, the UR5 model's motion
checks (straight-line path and reach, `devices.ur.kinematics`), the part records.

Target (issue 4): >= 100x real time without recording.

    python bench/station_sim.py --json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cell.clock import SimClock
from cell.records import PartRecords
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions

TARGET_SPEEDUP = 100.0


class Stopwatch:
    """Accumulated time of the functions it wraps (module attributes or methods), by label."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._undo: list[Callable[[], None]] = []

    def wrap(self, owner: Any, name: str, label: str) -> None:
        original = getattr(owner, name)
        perf = time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = perf()
            try:
                return original(*args, **kwargs)
            finally:
                self.seconds[label] = self.seconds.get(label, 0.0) + perf() - t0
                self.calls[label] = self.calls.get(label, 0) + 1

        setattr(owner, name, timed)
        self._undo.append(lambda: setattr(owner, name, original))

    def restore(self) -> None:
        for undo in reversed(self._undo):
            undo()
        self._undo.clear()


@contextmanager
def breakdown() -> Iterator[Stopwatch]:
    import skills.quality.locate_part as locate_part
    import skills.quality.measure_part as measure_part
    import worlds.qc.cameras as cameras
    from devices.ur.kinematics import URKinematics

    watch = Stopwatch()
    watch.wrap(cameras, "render", "camera_render")
    watch.wrap(locate_part, "locate", "vision_locate")
    watch.wrap(measure_part, "measure", "vision_measure")
    watch.wrap(URKinematics, "linear_path_error", "ur5_line_checks")
    watch.wrap(URKinematics, "reach_error", "ur5_reach_checks")
    for method in ("begin", "step", "finish"):
        watch.wrap(PartRecords, method, "part_records")
    try:
        yield watch
    finally:
        watch.restore()


def stats_us(values: list[float]) -> dict[str, float]:
    ordered = sorted(values)
    if not ordered:
        return {"median": 0.0, "p99": 0.0, "mean": 0.0}
    return {"median": round(statistics.median(ordered) * 1e6, 1),
            "p99": round(ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))] * 1e6, 1),
            "mean": round(statistics.fmean(ordered) * 1e6, 1)}


def run(parts: int, seed: int, workdir: Path, *, record: bool, timed: Stopwatch | None = None) -> dict[str, Any]:
    clock = SimClock(1.0 / load_station_config("qc_station").tick_hz)
    records = PartRecords(workdir / f"parts-{record}-{parts}.sqlite", "qc_station", clock=clock, sim=True)
    station = Station.open("qc_station", options=StationOptions(sim=True, seed=seed, clock=clock, records=records,
                                                                sim_overrides={"parts": parts}))
    station.connect()
    recorder = None
    if record:
        from cell.recording import Recorder, RecordingOptions, SinkOptions

        options = RecordingOptions.from_table(station.config.table("recording"),
                                              SinkOptions(record=workdir / "station.rrd"))
        recorder = Recorder.attach(station, options)
    world = station.world
    assert world is not None
    step = world.step
    perf = time.perf_counter
    world_times: list[float] = []

    def timed_step(now: float) -> None:
        t0 = perf()
        step(now)
        world_times.append(perf() - t0)

    world.step = timed_step  # type: ignore[method-assign]
    tick_times: list[float] = []
    finished = getattr(world, "finished")  # noqa: B009
    wall0, cpu0 = perf(), time.process_time()
    try:
        while True:
            t0 = perf()
            station.tick()
            tick_times.append(perf() - t0)
            if finished() and not records.parts(run_id=records.run_id, status="in_progress"):
                break
            if station.clock.now() > parts * 60.0:
                raise RuntimeError(f"{parts} parts not done after {station.clock.now():.0f} s of station time")
            station.advance()
    finally:
        station.close()
        close0 = perf()
        if recorder is not None:
            recorder.close()
        close_s = perf() - close0
    wall = perf() - wall0
    cpu = time.process_time() - cpu0
    done = records.parts(run_id=records.run_id, status="done")
    cycle = sorted(p.finished_station - p.started_station for p in done if p.finished_station is not None)
    audit = world.audit(records.parts(run_id=records.run_id))  # type: ignore[attr-defined]
    records.close()
    sim = station.clock.now()
    tree_times = [t - w for t, w in zip(tick_times, world_times)]
    out: dict[str, Any] = {
        "sim_time_s": round(sim, 2), "wall_time_s": round(wall, 2), "cpu_time_s": round(cpu, 2),
        "speedup": round(sim / wall, 1), "speedup_cpu": round(sim / cpu, 1), "ticks": len(tick_times),
        "parts_done": len(done), "lost": audit["lost"], "disagreements": len(audit["disagreements"]),
        "cycle_time_s_median": round(statistics.median(cycle), 3) if cycle else None,
        "tick_us": stats_us(tick_times), "tree_tick_us": stats_us(tree_times), "world_step_us": stats_us(world_times),
    }
    if recorder is not None:
        out["recorder_close_s"] = round(close_s, 2)
        out["recording"] = recorder.stats.to_json()
    if timed is not None:
        out["breakdown_s"] = {k: round(v, 3) for k, v in sorted(timed.seconds.items())}
        out["breakdown_calls"] = dict(sorted(timed.calls.items()))
        out["breakdown_s"]["everything_else"] = round(cpu - sum(timed.seconds.values()), 3)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", type=int, default=200, help="parts per run (default 200)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    try:
        import cell.recording  # noqa: F401
        have_recorder = True
    except ImportError:
        have_recorder = False
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        run(2, args.seed, work, record=False)                  # imports, caches, first-call costs
        load_before = os.getloadavg()[0]
        plain = run(args.parts, args.seed, work, record=False)
        recorded = run(args.parts, args.seed, work, record=True) if have_recorder else None
        with breakdown() as watch:                              # a third run with the stopwatches in
            timed = run(max(10, args.parts // 10), args.seed, work, record=False, timed=watch)
        load_after = os.getloadavg()[0]
    result = {
        "station": "qc_station", "world": "qc_cell", "parts": args.parts, "seed": args.seed,
        "target_speedup_no_recording": TARGET_SPEEDUP,
        "speedup_no_recording": plain["speedup"],
        "speedup_recording": recorded["speedup"] if recorded is not None else None,
        "speedup_no_recording_cpu": plain["speedup_cpu"],
        "speedup_recording_cpu": recorded["speedup_cpu"] if recorded is not None else None,
        "no_recording": plain,
        "recording": recorded,
        "breakdown_run": {"parts": max(10, args.parts // 10),
                          **{k: timed[k] for k in ("cpu_time_s", "sim_time_s", "breakdown_s", "breakdown_calls")}},
        "load_average_1min": [round(load_before, 2), round(load_after, 2)],
        "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))
    ok = plain["lost"] == 0 and plain["disagreements"] == 0
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
