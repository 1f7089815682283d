#!/usr/bin/env python3
"""Tick-time jitter of the daemon's fixed-rate loop, next to a bare `time.sleep` loop, in one run.

For each rate (default 50 and 200 Hz) it runs, for --seconds each:

- ours: the daemon's `FixedRateLoop` ticking the daemon's `StationController` with the station's tree
  in Execute on its simulated world in real time (the QC station when `trees/qc_station` exists, else the
  starter station `cell new` writes), with rerun recording to a file when `cell.recording` is there;
- baseline: the same schedule (tick k due at start + k * period) with nothing but `time.sleep` and no
  work, which is the floor the operating system's scheduler sets on this machine.

Lateness is how long after its slot a tick started; a tick is late past a tenth of the period; a tick
more than a whole period late skips the missed slots. The machine's load average is printed with the
figures: on a busy 2-core machine every number here, ours and the baseline alike, gets worse.

    python bench/tick_loop.py --json [--seconds 10] [--rates 50,200] [--no-recording]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from cell.clock import WallClock
from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.daemon.tick_loop import FixedRateLoop
from cell.errors import CellError
from cell.lifecycle import PackMLState
from cell.records import PartRecords
from cell.station.config import StationConfig, find_station, load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.document import load_document
from cell.tree.registry import NodeRegistry


def station_file(workdir: Path) -> tuple[Path, str]:
    """The QC station if the repository has it, else a starter written into `workdir`."""
    try:
        return find_station("qc_station"), "qc_station"
    except CellError:
        pass
    from cell.cli.main import main

    with contextlib.redirect_stdout(io.StringIO()):
        main(["new", "bench_starter", "--dir", str(workdir)])
    return workdir / "bench_starter.toml", "starter (qc_station not in trees/ yet)"


def _ms(values: np.ndarray, q: float) -> float:
    return round(float(np.percentile(values, q)) * 1000.0, 4)


def baseline(rate_hz: float, seconds: float) -> dict[str, Any]:
    """The bare loop: sleep until each slot, record how late it woke, do nothing else."""
    period = 1.0 / rate_hz
    n = int(seconds * rate_hz)
    lateness = np.zeros(n)
    start = time.monotonic()
    late = skipped = 0
    k = 0
    for i in range(n):
        due = start + k * period
        now = time.monotonic()
        if now < due:
            time.sleep(due - now)
            now = time.monotonic()
        lateness[i] = now - due
        if lateness[i] > period / 10.0:
            late += 1
        missed = int(lateness[i] // period) if lateness[i] >= period else 0
        skipped += missed
        k += missed + 1
    return {"ticks": n, "late": late, "skipped": skipped,
            "lateness_ms": {"p50": _ms(lateness, 50), "p99": _ms(lateness, 99), "max": _ms(lateness, 100)}}


def ours(config_path: Path, rate_hz: float, seconds: float, record_dir: Path | None,
         workdir: Path) -> dict[str, Any]:
    """The daemon's loop and controller on the station's tree in Execute, in real time."""
    config: StationConfig = load_station_config(config_path)
    clock = WallClock(1.0 / rate_hz)
    records = PartRecords(workdir / f"bench-{rate_hz:g}.sqlite", config.name, clock=clock, sim=True)
    station = Station(config, NodeRegistry.default(), StationOptions(sim=True, clock=clock,
                                                                     records=records))
    recorder = None
    try:
        station.build()
        controller = StationController(station, acting_ids=read_acting_trees(config, load_document(config.tree_path)),
                                       policy=read_alarm_policy(config), sim_hooks=False)
        station.connect()
        if record_dir is not None:
            from cell.recording import Recorder, RecordingOptions, SinkOptions

            options = RecordingOptions.from_table(config.table("recording"),
                                                  SinkOptions(record=record_dir / f"bench-{rate_hz:g}.rrd"))
            recorder = Recorder.attach(station, options)
        controller.guard_tick_listeners()
        controller.command("reset", "bench")
        loop = FixedRateLoop(rate_hz)
        deadline = time.monotonic() + seconds
        states: set[str] = set()

        def body() -> None:
            controller.tick()
            state = controller.lifecycle.state
            states.add(state.name)
            if state is PackMLState.Idle:
                controller.command("start", "bench")
            if time.monotonic() >= deadline:
                loop.stop()

        loop.run(body)
        summary = loop.stats.summary()
        return {"ticks": summary["ticks"], "late": summary["late"], "skipped": summary["skipped"],
                "lateness_ms": summary["lateness_ms"], "tick_duration_ms": summary["duration_ms"],
                "states": sorted(states), "station_ticks": station.tick_count,
                "alarms": [str(a) for a in station.alarms.active()],
                "parts": station.summary().get("parts_in")}
    finally:
        if recorder is not None:
            recorder.close()
        station.close()
        records.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds per loop and rate (default 10)")
    parser.add_argument("--rates", default="50,200", help="tick rates in Hz, comma-separated (default 50,200)")
    parser.add_argument("--no-recording", action="store_true", help="do not record even if cell.recording exists")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    rates = [float(r) for r in args.rates.split(",") if r.strip()]
    try:
        import cell.recording  # noqa: F401
        recording = not args.no_recording
    except ImportError:
        recording = False
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        config_path, which = station_file(workdir)
        result: dict[str, Any] = {
            "benchmark": "tick_loop", "station": which, "recording": recording, "seconds_per_run": args.seconds,
            "cpus": os.cpu_count(), "load_average_before": [round(x, 2) for x in os.getloadavg()], "rates": {}}
        for rate in rates:
            mine = ours(config_path, rate, args.seconds, workdir if recording else None, workdir)
            base = baseline(rate, args.seconds)
            result["rates"][f"{rate:g}"] = {
                "period_ms": round(1000.0 / rate, 4), "ours": mine, "baseline_sleep_loop": base,
                "p99_lateness_ratio": round(mine["lateness_ms"]["p99"] / base["lateness_ms"]["p99"], 2)
                if base["lateness_ms"]["p99"] > 0 else None,
            }
        result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(result))
    else:
        for rate, entry in result["rates"].items():
            o, b = entry["ours"], entry["baseline_sleep_loop"]
            print(f"{rate:>5} Hz  ours: p50 {o['lateness_ms']['p50']} p99 {o['lateness_ms']['p99']} max "
                  f"{o['lateness_ms']['max']} ms, late {o['late']}/{o['ticks']}, skipped {o['skipped']}   "
                  f"baseline: p50 {b['lateness_ms']['p50']} p99 {b['lateness_ms']['p99']} max "
                  f"{b['lateness_ms']['max']} ms, late {b['late']}/{b['ticks']}")
        print(f"station {result['station']}, recording {'on' if recording else 'off'}, load average "
              f"{result['load_average_before']} -> {result['load_average_after']}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
