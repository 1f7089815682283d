"""`cell run STATION [--sim]`: run a station until its job is done, then print its summary."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from cell.cli.main import CommandSet
from cell.errors import CellError
from cell.station.runtime import Station, StationOptions
from cell.tree.status import RUNNING, status_name


def register(cli: CommandSet) -> None:
    p = cli.command("run", "run a station (--sim: on its simulated world)", cmd_run,
                    description="Run a station: build its devices (real, or simulated with --sim), check its "
                                "tree, and tick it at the station's rate until the job is done (with --parts N "
                                "on a simulated world: N parts), the tree finishes, or --max-sim-s passes. "
                                "Ends with one summary line (JSON with --json).")
    p.add_argument("station", metavar="STATION", help="a name in trees/, or a path to the station's .toml/.xml")
    p.add_argument("--sim", action="store_true", help="simulate every device on the station's [sim] world")
    p.add_argument("--parts", type=int, default=None, metavar="N", help="simulated parts to run (sim only)")
    p.add_argument("--seed", type=int, default=None, help="seed of the simulated world (default: the station's)")
    p.add_argument("--max-sim-s", type=float, default=None, metavar="S",
                   help="stop after S seconds of station time (default: none with --parts, else 600)")
    p.add_argument("--db", default=None, metavar="PATH", help="part record database (default: per station "
                                                                "under the data directory)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="initial blackboard value")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    p.add_argument("--quiet", action="store_true", help="no progress line on a terminal")
    from cell.recording.cli import add_recording_arguments

    add_recording_arguments(p)


def cmd_run(args: argparse.Namespace) -> int:
    from cell.cli.cmd_tree import parse_set
    from cell.station.config import load_station_config
    from cell.tree.registry import NodeRegistry

    if args.parts is not None and args.parts < 1:
        raise CellError("--parts must be at least 1")
    if args.parts is not None and not args.sim:
        raise CellError("--parts counts simulated parts: use it with --sim")
    config = load_station_config(args.station)
    overrides: dict[str, Any] = {}
    if args.parts is not None:
        overrides["parts"] = args.parts
    from cell.records import PartRecords, default_db_path

    db_path = args.db or default_db_path(config.name, sim=args.sim)
    services: dict[str, Any] = {}
    station = Station(config, NodeRegistry.default(), StationOptions(
        sim=args.sim, seed=args.seed, sim_overrides=overrides, services=services,
        blackboard=parse_set(args.set)))
    wall_start = time.monotonic()
    progress = _Progress(enabled=not args.quiet and sys.stderr.isatty(), total=args.parts)
    records = PartRecords(db_path, config.name, clock=station.clock, sim=args.sim,
                          run_info={"seed": args.seed, "parts": args.parts})
    station.context.services["records"] = records
    for part in records.recovered:
        station.alarms.raise_alarm("records", f"part {part.id} was interrupted at step '{part.last_step}' "
                                   f"(last known place: {part.location})", code="interrupted", alarm_class="info")
    recorder = None
    try:
        station.build()
        station.connect()
        from cell.recording.cli import recording_from_args

        recorder = recording_from_args(station, args)
        world = station.world
        finished = getattr(world, "finished", None)
        max_sim = args.max_sim_s if args.max_sim_s is not None else (None if args.parts else 600.0)
        result = station.run(until=(lambda s: bool(finished())) if callable(finished) else None,
                             max_sim_s=max_sim, on_tick=progress.update)
    finally:
        progress.done()
        station.close()
        if recorder is not None:
            recorder.close()
        interrupted = records.interrupt_open()
    wall = time.monotonic() - wall_start
    summary: dict[str, Any] = {"station": config.name, "result": status_name(result) if result is not RUNNING
                               else "RUNNING", "sim": args.sim}
    summary.update(station.summary())
    summary.update(_record_summary(records, interrupted))
    records.close()
    summary.update({"sim_time_s": round(station.clock.now(), 3), "wall_time_s": round(wall, 3),
                    "ticks": station.tick_count,
                    "alarms": [str(a) for a in station.alarms.active()]})
    if recorder is not None:
        summary["recording"] = recorder.stats.to_json()
    if args.json:
        print(json.dumps(summary))
    else:
        print(" ".join(f"{k}={v}" for k, v in summary.items()))
    return 0 if not station.alarms.active() or args.sim else 1


class _Progress:
    """A one-line progress display on a terminal (stderr), at most a few updates per second."""

    def __init__(self, *, enabled: bool, total: int | None) -> None:
        self.enabled = enabled
        self.total = total
        self._last = 0.0

    def update(self, station: Station) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.25:
            return
        self._last = now
        summary = station.summary()
        done = summary.get("parts_done", summary.get("parts_in", 0))
        total = f"/{self.total}" if self.total else ""
        print(f"\r  t={station.clock.now():8.1f} s  parts {done}{total}  ticks {station.tick_count}",
              end="", file=sys.stderr, flush=True)

    def done(self) -> None:
        if self.enabled:
            print(file=sys.stderr)


def _record_summary(records: Any, interrupted: list[Any]) -> dict[str, Any]:
    """Counts and cycle times of this run, from the part records (the truth a person can query later)."""
    parts = records.parts(run_id=records.run_id)
    done = [p for p in parts if p.status == "done"]
    cycle = sorted(p.finished_station - p.started_station for p in done if p.finished_station is not None)

    def pct(q: float) -> float | None:
        if not cycle:
            return None
        return round(cycle[min(len(cycle) - 1, round(q * (len(cycle) - 1)))], 3)

    return {"records": len(parts), "records_done": len(done), "records_interrupted": len(interrupted),
            "cycle_time_s": {"median": pct(0.5), "p95": pct(0.95)}, "db": str(records.path)}
