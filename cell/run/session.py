"""One run of a cell (a station on its own, or a line's stations): what a run owns besides the stations.

A `RunSession` opens each station's part records (and reports the parts an earlier run left
unfinished as alarms), records each station when asked, follows each station's cycles
(`cell.run.cycles`) to tell an honest end from a world that merely counted its last part
(`cell.run.job_end`), and builds the one summary ``cell run`` prints: the world's truth, the records'
counts and cycle times, the world's grading of the records, and, when a tree failed, the root cause.
A station is a cell of one (`cell.station.line.station_cell`), so a station and a line run through
the same code; only the summary's shape differs (a line's adds up its stations, and lists each).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cell.records import PartRecords, default_db_path
from cell.run.cycles import CycleWatch, TreeFailure
from cell.run.job_end import JobEnd
from cell.station.config import StationConfig
from cell.station.line import Line
from cell.station.runtime import Station
from cell.tree.status import FAILURE, RUNNING, TickResult, status_name

# After the stations rest, a part record a station has not closed yet gets this much station time.
RECORD_GRACE_S = 30.0


@dataclass
class RecordingRequest:
    """Where to record each station (``--record PATH`` and friends); a line records PATH-KEY per station."""

    record: Path | None = None
    connect: str | None = None
    spawn: bool = False
    segment_mb: float | None = None
    segment_s: float | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace | None) -> RecordingRequest | None:
        if args is None or not (args.record or args.rerun_connect or args.rerun_spawn):
            return None
        return cls(Path(args.record) if args.record else None, args.rerun_connect, bool(args.rerun_spawn),
                   args.record_segment_mb, args.record_segment_s)


@dataclass
class RunSettings:
    sim: bool = False
    seed: int | None = None
    parts: int | None = None
    # Where each station's part records go: one path for a station alone (``--db``), or a function of
    # the station's key and config; by default the station's database under the data directory.
    db: Path | Callable[[str, StationConfig], Path] | None = None
    recording: RecordingRequest | None = None
    # What the run's row in each database says of it (by station key); by default the seed, the parts
    # and, in a line, the station's key.
    run_info: Callable[[str], dict[str, Any]] | None = None
    # Parts an earlier run left unfinished become "interrupted" alarms (the daemon reports them its own
    # way, with its state line: `cell.daemon.recovery`).
    report_recovered: bool = True


class RunSession:
    """What one run owns: records, recorders, recovered-part alarms, the end, the summary."""

    def __init__(self, settings: RunSettings) -> None:
        self.settings = settings
        self.cell: Line | None = None
        self.stations: dict[str, Station] = {}
        self.records: dict[str, PartRecords] = {}
        self.interrupted: dict[str, list[Any]] = {}
        self.recorders: dict[str, Any] = {}
        self._closed_recorders: set[str] = set()
        self.watches: dict[str, CycleWatch] = {}
        self.end: JobEnd | None = None
        self._rested_at: float | None = None
        self._wall_start = time.monotonic()

    # -- building (LineOptions.records calls `records_for` for each station it builds) ----------------
    def records_for(self, key: str, config: StationConfig) -> PartRecords:
        """The part records a station of the cell gets from the run (`Services.records`)."""
        assert self.cell is not None, "attach the cell first"
        return self.open_records(key, config, self.cell.clock, in_line=not self.cell.config.single)

    def open_records(self, key: str, config: StationConfig, clock: Any, *, in_line: bool = False) -> PartRecords:
        s = self.settings
        if callable(s.db):
            path = s.db(key, config)
        else:
            path = s.db if s.db is not None and not in_line else default_db_path(config.name, sim=s.sim)
        if s.run_info is not None:
            info = s.run_info(key)
        else:
            info = {"seed": s.seed, "parts": s.parts, **({"line": key} if in_line else {})}
        self.records[key] = PartRecords(path, config.name, clock=clock, sim=s.sim, run_info=info)
        return self.records[key]

    def attach(self, cell: Line) -> None:
        """Run `cell` (built later by the caller; `records_for` opens its stations' records meanwhile)."""
        self.cell = cell
        self.end = JobEnd(lambda: cell.world, lambda: self.watches, lambda: cell.clock.now())

    def start(self, *, tick_results: bool = True) -> None:
        """After the cell is built and connected: recovered parts as alarms, cycle watches, recorders."""
        cell = self.cell
        assert cell is not None
        for key, station in cell.stations.items():
            self.add_station(key, station, in_line=not cell.config.single, tick_results=tick_results)

    def add_station(self, key: str, station: Station, *, in_line: bool = False,
                    tick_results: bool = True) -> None:
        """Follow a built station: its recovered parts, its main tree's cycles, its recording.
        `tick_results`: the station's tick results are its main tree's (not under the daemon's lifecycle,
        where acting trees tick too)."""
        self.stations[key] = station
        if self.settings.report_recovered and key in self.records:
            if self.records[key].found_empty:
                station.alarms.raise_alarm("records", self.records[key].empty_file_message, code="empty_database",
                                           alarm_class="info")
            for part in self.records[key].recovered:
                station.alarms.raise_alarm("records", f"part {part.id} was interrupted at step '{part.last_step}' "
                                           f"(last known place: {part.location})", code="interrupted",
                                           alarm_class="info")
        self.watch_tree(key, station)
        if tick_results:
            station.tick_listeners.append(_tick_result_to(self, key))
        if self.end is None:
            self.end = JobEnd(lambda: station.world, lambda: self.watches, station.clock.now)
        recorder = self._recorder(key, station, in_line=in_line)
        if recorder is not None:
            self.recorders[key] = recorder
            self._closed_recorders.discard(key)

    def watch_tree(self, key: str, station: Station) -> CycleWatch:
        """Follow the station's main tree (again, after a reload or a restart built a new one)."""
        assert station.tree is not None
        watch = self.watches[key] = CycleWatch(station.tree, station.alarms)
        return watch

    def _recorder(self, key: str, station: Station, *, in_line: bool) -> Any:
        request = self.settings.recording
        if request is None:
            return None
        from cell.recording.options import RecordingOptions, SinkOptions
        from cell.recording.recorder import Recorder  # the rerun SDK is imported only when recording

        record = request.record
        if record is not None and in_line:
            # A line records each station on its own (PATH-KEY-0001.rrd, ...).
            record = record.with_name(f"{record.stem}-{key}{record.suffix or '.rrd'}")
        sinks = SinkOptions(record=record, connect=request.connect, spawn=request.spawn)
        options = RecordingOptions.from_table(station.config.table("recording"), sinks,
                                              segment_mb=request.segment_mb, segment_s=request.segment_s)
        return Recorder.attach(station, options)

    def close_recorders(self) -> None:
        """Close every recording once; their stats stay for the summary."""
        for key, recorder in self.recorders.items():
            if key not in self._closed_recorders:
                self._closed_recorders.add(key)
                recorder.close()

    # -- the end --------------------------------------------------------------------------------------
    def until(self, cell: Line) -> bool:
        """Stop ticking: the world's job is done and every station rests (and has closed its part
        records, or had `RECORD_GRACE_S` to), or the world said done and a station stays stuck."""
        end = self.end
        assert end is not None
        end.update()
        if end.stuck:
            return True
        if not end.done:
            self._rested_at = None
            return False
        now = cell.clock.now()
        if self._rested_at is None:
            self._rested_at = now
        if now - self._rested_at >= RECORD_GRACE_S:
            return True
        return not any(r.parts(run_id=r.run_id, status="in_progress") for r in self.records.values())

    def outcome(self, results: dict[str, TickResult]) -> str:
        """``done``: the world's job is done and the stations rest; ``stuck``: the world said done and a
        station did not come between cycles; ``time_limit``: the limit came first; else how a tree
        ended (``SUCCESS``, ``FAILURE``)."""
        ended = [r for r in results.values() if r is not RUNNING]
        if ended:
            return "FAILURE" if FAILURE in ended else status_name(ended[0])
        assert self.end is not None
        if self.end.done:
            return "done"
        return "stuck" if self.end.stuck else "time_limit"

    def failures(self) -> dict[str, TreeFailure]:
        return {key: w.failure for key, w in self.watches.items() if w.failure is not None}

    def close(self) -> None:
        """Halt and close the cell, close the recorders, mark unfinished parts interrupted."""
        try:
            if self.cell is not None:
                self.cell.close()
        finally:
            self.close_recorders()
            self.interrupted = {key: r.interrupt_open() for key, r in self.records.items()}

    def close_records(self) -> None:
        for records in self.records.values():
            records.close()
        self.records = {}

    # -- the summary ------------------------------------------------------------------------------------
    def summary(self, results: dict[str, TickResult]) -> dict[str, Any]:
        cell = self.cell
        assert cell is not None and self.end is not None
        outcome = self.outcome(results)
        single = cell.config.single
        # A line says SUCCESS for its job done and RUNNING for a limit reached (its words before it
        # shared this runtime, kept for the scripts that read them); its stations say "done".
        shown = outcome if single else {"done": "SUCCESS", "time_limit": "RUNNING"}.get(outcome, outcome)
        head: dict[str, Any] = {"station" if single else "line": cell.config.name, "result": shown,
                                "sim": self.settings.sim}
        failures = self.failures()
        if outcome == "FAILURE":
            head["failure"] = "; ".join(str(f) if single else f"{k}: {f}" for k, f in failures.items()) or \
                "the main tree failed (no node gave a reason)"
        if self.end.finished_at is not None and outcome != "done":
            # Both facts: the world counted its job done, and the stations had not finished theirs.
            head["world_done_at_s"] = round(self.end.finished_at, 3)
            head["mid_cycle"] = self.end.mid_cycle() or "the tree ended before its cycle came round"
        run_parts: list[Any] = []
        per_station: dict[str, dict[str, Any]] = {}
        for key, station in cell.stations.items():
            records = self.records[key]
            parts = records.parts(run_id=records.run_id)
            run_parts.extend(parts)
            own = record_counts(parts, self.interrupted.get(key, []))
            per_station[key] = {"station": station.config.name, **own,
                                "alarms": [str(a) for a in station.alarms.active()]}
            if results.get(key, RUNNING) is not RUNNING:
                per_station[key]["result"] = status_name(results[key])
            else:
                # A station in a line cycles until the line stops it: "done" when the line's job is.
                per_station[key]["result"] = "done" if outcome == "done" else "RUNNING"
        if single:
            (key, station), = cell.stations.items()
            summary = {**head, **station.summary()}
            summary.update({k: v for k, v in per_station[key].items() if k not in ("station", "result", "alarms")})
            summary.update(cycle_times(self.records[key], run_parts))
        else:
            summary = {**head, **cell.summary()}
            for key, own in per_station.items():
                summary["stations"][key].update(own)
            for name in ("accepted", "rejected", "records", "records_interrupted"):
                summary[name] = sum(own[name] for own in per_station.values())
        if cell.world is not None:
            summary.update(cell.world.score_records([p.to_json() for p in run_parts]))
        alarms = [f"{key}: {a}" if not single else str(a) for key, s in cell.stations.items()
                  for a in s.alarms.active()]
        summary.update({"sim_time_s": round(cell.clock.now(), 3),
                        "wall_time_s": round(time.monotonic() - self._wall_start, 3),
                        "ticks": cell.ticks, "alarms": alarms})
        if self.recorders:
            stats = {cell.stations[k].config.name: r.stats.to_json() for k, r in self.recorders.items()}
            summary["recording"] = next(iter(stats.values())) if single else stats
        return summary

    def exit_code(self, summary: dict[str, Any]) -> int:
        """1 when the run did not end as designed (a tree failed, a station stuck), or when alarms are
        still active on real devices; a simulated run's alarms are part of what it shows."""
        if summary["result"] in ("FAILURE", "stuck"):
            return 1
        return 0 if not summary["alarms"] or self.settings.sim else 1


def _tick_result_to(session: RunSession, key: str) -> Any:
    def listener(station: Station) -> None:
        watch = session.watches.get(key)
        if watch is not None:
            watch.after_tick(station.last_result or RUNNING)
    return listener


def record_counts(parts: list[Any], interrupted: list[Any]) -> dict[str, Any]:
    """Counts of a run's part records (the truth a person can query later)."""
    done = [p for p in parts if p.status == "done"]
    return {"accepted": sum(1 for p in done if p.verdict == "accept"),
            "rejected": sum(1 for p in done if p.verdict == "reject"),
            "records": len(parts), "records_done": len(done), "records_interrupted": len(interrupted)}


def cycle_times(records: PartRecords, parts: list[Any]) -> dict[str, Any]:
    done = [p for p in parts if p.status == "done"]
    cycle = sorted(p.finished_station - p.started_station for p in done if p.finished_station is not None)

    def pct(q: float) -> float | None:
        if not cycle:
            return None
        return round(cycle[min(len(cycle) - 1, round(q * (len(cycle) - 1)))], 3)

    return {"cycle_time_s": {"median": pct(0.5), "p95": pct(0.95)}, "db": str(records.path)}


def open_cell(settings: RunSettings, config: Any, registry: Any, *, blackboard: dict[str, dict[str, Any]],
              sim_overrides: dict[str, Any]) -> tuple[Line, RunSession]:
    """A cell (a `LineConfig`, or a station's as a cell of one) and its session, not built yet."""
    from cell.station.line import LineOptions

    session = RunSession(settings)
    cell = Line(config, registry, LineOptions(sim=settings.sim, seed=settings.seed, sim_overrides=sim_overrides,
                                             records=session.records_for, blackboard=blackboard))
    session.attach(cell)
    return cell, session

