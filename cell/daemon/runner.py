"""`cell daemon`: build one station, then tick it under the lifecycle until a signal stops it.

Start-up does everything that can fail before anything moves, in this order: read and check the
station file (``[daemon]``, ``[lifecycle]``, ``[alarms]`` included), the token, bind the control port
(a port in use fails here, before any device is touched), open the part records, build the world, the
devices and every tree, connect the devices, report what an earlier run left unfinished, then serve
and tick. The station always starts in Stopped.

The main thread is the tick thread (signal handlers run there too, and only queue requests); the reload
watcher has a thread; the HTTP server runs in a process of its own (`cell.daemon.http_process`).
`Daemon` is also the `Backend` the HTTP API serves: its methods run on the threads that answer that
process and only read snapshots or queue requests.
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.daemon.counters import PartCounters
from cell.daemon.failing_ticks import FailingTicks
from cell.daemon.http_api import is_loopback
from cell.daemon.last_frames import LastFrames
from cell.daemon.oee import ProductionFigures, read_production_plan
from cell.daemon.recovery import StatePersistence, close_at_exit, report_interrupted
from cell.daemon.reload import ReloadWatcher
from cell.daemon.requests import BadRequest
from cell.daemon.served import ServedDaemon
from cell.daemon.settings import DaemonSettings, read_daemon_settings
from cell.daemon.shutdown import ShutdownSequence
from cell.daemon.signal_names import read_signal_names
from cell.daemon.station_parts import alarms_body, station_parts
from cell.daemon.systemd import SystemdNotifier
from cell.daemon.tick_loop import FixedRateLoop
from cell.daemon.token import ENGINEER_TOKEN_FILE, default_token_path, load_or_create_token
from cell.daemon.unit_modes import read_mode_commands
from cell.errors import CellError
from cell.lifecycle import PackMLState, StateChange
from cell.station.config import load_station_config

log = logging.getLogger("cell.daemon")
S = PackMLState
RELOAD_WAIT_S = 10.0


@dataclass
class DaemonOptions:
    station: str
    sim: bool = False
    seed: int | None = None
    host: str | None = None
    port: int | None = None
    db: Path | None = None
    stop_timeout_s: float | None = None
    autostart: bool | None = None
    token_file: Path | None = None
    connect_timeout_s: float = 10.0
    recording: argparse.Namespace | None = None   # the --record... arguments (cell.recording.cli)
    opcua: str | None = None     # --opcua: "" for the station's [plant] endpoint, None: no OPC UA server
    mqtt: str | None = None      # --mqtt: "" for the station's [plant] broker, None: no MQTT
    cell: str | None = None      # --cell: one cell of a line file's [cells] (cell.line.cells)
    sim_speed: float = 1.0       # --sim-speed: a simulated line's station clock K times the wall's


class Daemon(ServedDaemon):
    """One station under the daemon; `run()` returns the exit code."""

    def __init__(self, options: DaemonOptions) -> None:
        super().__init__()
        self.options = options
        self.sim = options.sim
        self.token_hint = ""
        self.settings = DaemonSettings()
        self.controller: StationController | None = None
        self.counters: PartCounters | None = None
        self.watcher: ReloadWatcher | None = None
        self.loop: FixedRateLoop | None = None
        self.shutdown: ShutdownSequence | None = None
        self.notifier = SystemdNotifier()
        self.url = ""
        self.started_wall = time.time()
        self._last_tick = time.monotonic()
        self.failing_ticks: FailingTicks | None = None
        self._autostart: str | None = None
        self._reported = False   # the operator has been told what an earlier run left unfinished
        self.exit_code = 0
        self.plant: Any = None       # cell.plant.unit.PlantUnit with --opcua / --mqtt
        self.wall_origin = time.time()
        self.signal_names: dict[str, dict[str, str]] = {}
        self.frames: LastFrames | None = None

    # -- running --------------------------------------------------------------------------------------
    def run(self) -> int:
        from cell.clock import WallClock
        from cell.records import default_db_path
        from cell.run.session import RecordingRequest, RunSession, RunSettings
        from cell.station.runtime import Station, StationOptions
        from cell.tree.document import load_document
        from cell.tree.registry import NodeRegistry

        opts = self.options
        from cell.station.line import find_line

        line_path = find_line(opts.station)
        if line_path is not None:   # a line file: each station its own state machine (cell.daemon.line_daemon)
            from cell.daemon.line_daemon import LineDaemon

            return LineDaemon(opts, line_path).run()
        if opts.cell is not None:
            raise CellError(f"--cell {opts.cell}: {opts.station} is a station file; --cell picks a cell of a line file")
        if opts.sim_speed != 1.0:
            raise CellError(f"--sim-speed: {opts.station} is a station file; a faster clock is a simulated line's")
        config = load_station_config(opts.station)
        self.settings = settings = read_daemon_settings(config).overridden(
            host=opts.host, port=opts.port, stop_timeout_s=opts.stop_timeout_s, autostart=opts.autostart)
        policy = read_alarm_policy(config)
        for warning in policy.warnings:
            log.warning("%s", warning)
        acting_ids = read_acting_trees(config, load_document(config.tree_path))
        modes = read_mode_commands(config)
        plan = read_production_plan(config)
        token_path = opts.token_file or default_token_path()
        token, created = load_or_create_token(token_path)
        # The engineer's token (modes, breakpoints, reload) sits next to the operator's, in its own file.
        engineer_path = token_path.with_name(ENGINEER_TOKEN_FILE)
        engineer_token, _ = load_or_create_token(engineer_path)
        self.token_hint = (f"the operator token is in {token_path}, the engineer token in {engineer_path}, on "
                           "the daemon's computer")
        api = self._open_api(token, settings.host, settings.port, engineer_token)
        cleanup: list[tuple[str, Any]] = [("the control API", api.close)]
        try:
            clock = WallClock(1.0 / config.tick_hz)
            db_path = Path(opts.db) if opts.db else default_db_path(config.name, sim=opts.sim)
            # The run's records and recording, as every run keeps them (cell.run.session); the parts an
            # earlier run left unfinished are reported the daemon's way, with its state line, below.
            session = RunSession(RunSettings(
                sim=opts.sim, seed=opts.seed, db=db_path, report_recovered=False,
                recording=RecordingRequest.from_args(opts.recording),
                run_info=lambda _key: {"daemon": True, "pid": os.getpid(), "seed": opts.seed}))
            records = session.open_records(config.name, config, clock)
            cleanup.append(("the part records", session.close_records))
            persistence = StatePersistence(records)
            station = Station(config, NodeRegistry.default(), StationOptions(
                sim=opts.sim, seed=opts.seed, clock=clock, records=records))
            cleanup.append(("the station", lambda: self._close_station(station, records, persistence)))
            station.build()
            self.frames = LastFrames(station.telemetry)
            # Station time 0 as a time of day: the page shows times of day, the station keeps its own clock.
            self.wall_origin = time.time() - clock.now()
            production = ProductionFigures(plan, self.wall_origin, clock.now())
            self.controller = controller = StationController(station, acting_ids=acting_ids, policy=policy,
                                                             sim_hooks=opts.sim,
                                                             connect_timeout_s=opts.connect_timeout_s,
                                                             modes=modes, production=production)
            self.failing_ticks = FailingTicks(controller._report_unexpected)
            self.signal_names = read_signal_names(config, controller.io_roles)
            station.connect(opts.connect_timeout_s)
            session.add_station(config.name, station, tick_results=False)
            recorder = session.recorders.get(config.name)
            if recorder is not None:
                cleanup.insert(1, ("the recording", session.close_recorders))
            station.tick_listeners.append(persistence.heartbeat)
            controller.guard_tick_listeners()
            controller.lifecycle.subscribe(lambda change: self._on_state_change(change, persistence, recorder))
            recovered = report_interrupted(records, persistence.previous, station.alarms,
                                           policy.codes["interrupted_part"])
            self._reported = True
            persistence.save(S.Stopped.name)
            self.counters = PartCounters(db_path, records.run_id, config.name,
                                         recovered=sum(1 for a in recovered if a.code == "interrupted_part"))
            cleanup.append(("the counters", self.counters.close))
            self.watcher = controller.reload = ReloadWatcher(station, check_s=settings.reload_check_s).start()
            cleanup.append(("the reload watcher", self.watcher.close))
            # After the counters and the watcher: the first status served already has them.
            self._watch_status(controller)
            self.plant = self._plant(config, controller, records, db_path, token_path)
            if self.plant is not None:
                cleanup.append(("the plant interfaces", self.plant.close))
                self.plant.start()
            self.loop = FixedRateLoop(config.tick_hz, late_after_s=settings.late_tick_s)
            self.shutdown = ShutdownSequence(controller.requests, stop_timeout_s=settings.stop_timeout_s,
                                             abort_timeout_s=settings.abort_timeout_s,
                                             on_reload=self._reload_in_background)
            self.shutdown.install()
            cleanup.append(("the signal handlers", self.shutdown.restore))
            api.start()
            # Closed first on the way out: no request may reach a half-closed daemon.
            cleanup.append(cleanup.pop(0))
            self.url = api.url
            cleanup.append(("the runtime file", self._announce_runtime(config.name, token_path)))
            self._announce(config.name, db_path, token_path, created)
            self._autostart = "reset" if settings.autostart else None
            self.notifier.ready(f"{config.name}: Stopped")
            self._last_tick = time.monotonic()
            self.loop.run(self._tick)
        finally:
            self.notifier.stopping()
            for what, close in reversed(cleanup):
                try:
                    close()
                except Exception as exc:
                    log.error("closing %s failed: %s: %s", what, type(exc).__name__, exc)
            self.notifier.close()
        log.info("exit %d", self.exit_code)
        return self.exit_code

    def _tick(self) -> None:
        controller, loop, shutdown = self.controller, self.loop, self.shutdown
        assert controller is not None and loop is not None and shutdown is not None
        failing = self.failing_ticks
        assert failing is not None
        if not failing.tick(controller.tick):
            self.exit_code = 1
            loop.stop()
            return
        if self.plant is not None:
            failing.guarded("the plant interfaces", self.plant.after_tick)
        self._watch_api(controller.station.alarms, controller.station.events, "the station runs on")
        now = time.monotonic()
        self._last_tick = now
        self.notifier.watchdog(now)
        if self._autostart is not None:
            self._autostart_step(controller)
        code = shutdown.check(controller.lifecycle.state, now)
        if code is not None:
            self.exit_code = code
            loop.stop()

    def _autostart_step(self, controller: StationController) -> None:
        state = controller.lifecycle.state
        if self._autostart == "reset":
            causes = controller.causes()
            if state is not S.Stopped:
                log.warning("autostart skipped: the station is %s", state.name)
                self._autostart = None
            elif causes:
                log.warning("autostart skipped: %s", "; ".join(causes))
                self._autostart = None
            else:
                controller.requests.post("command", "autostart", command="reset")
                self._autostart = "start"
        elif self._autostart == "start":
            if state is S.Idle:
                controller.requests.post("command", "autostart", command="start")
                self._autostart = None
            elif state is not S.Resetting and state is not S.Stopped:
                log.warning("autostart stopped: the station went to %s", state.name)
                self._autostart = None

    def _on_state_change(self, change: StateChange, persistence: StatePersistence, recorder: Any) -> None:
        persistence.save(change.new.name)
        if recorder is not None:
            recorder.record_state(change.new.name, change.new.value, change.command)
        self.notifier.status(f"{change.new.name} ({change.new.value})")

    def _plant(self, config: Any, controller: StationController, records: Any, db_path: Path,
               token_path: Path) -> Any:
        """The OPC UA server and MQTT publisher that --opcua / --mqtt (or [plant]) ask for, or None."""
        from cell.plant.settings import read_plant_settings

        opts = self.options
        settings, endpoint, broker = read_plant_settings(config)
        settings = settings.overridden(opcua=(opts.opcua or endpoint) if opts.opcua is not None else None,
                                       mqtt=(opts.mqtt or broker) if opts.mqtt is not None else None)
        if settings.opcua is None and settings.mqtt is None:
            return None
        from cell.plant.settings import check_broker_url, check_endpoint
        from cell.plant.unit import PlantUnit

        if settings.opcua is not None:
            check_endpoint(settings.opcua)
        if settings.mqtt is not None:
            check_broker_url(settings.mqtt)
        return PlantUnit(settings, controller, records, db_path, self.ask, token_path)

    def _close_station(self, station: Any, records: Any, persistence: StatePersistence) -> None:
        state = self.controller.lifecycle.state.name if self.controller is not None else S.Stopped.name
        open_parts = close_at_exit(station, records, self.controller.reconnector if self.controller else None)
        if not self._reported:
            # The start failed before the operator was told what an earlier run left unfinished (opening
            # the records marked those parts interrupted already): keep it all for the next start.
            previous = persistence.previous or {}
            kept = [*previous.get("open_parts", []), *(p.id for p in records.recovered), *open_parts]
            persistence.save(str(previous.get("state") or state), clean_exit=bool(previous.get("clean_exit", True)),
                             open_parts=list(dict.fromkeys(kept)), wall=previous.get("wall"))
            return
        if open_parts:
            log.warning("parts left unfinished: %s (reported again at the next start)", ", ".join(open_parts))
        persistence.save(state, clean_exit=True, open_parts=open_parts)

    def _announce(self, name: str, db_path: Path, token_path: Path, created: bool) -> None:
        settings = self.settings
        if not is_loopback(settings.host):
            log.warning("the control API listens on %s, not only on this computer: anyone on the network can "
                        "read the status, and commands cross the network unencrypted (the token too)",
                        settings.host)
        log.info("station %s%s: %s Hz; part records %s", name, " (simulated)" if self.sim else "",
                 f"{1.0 / self.loop.period_s:g}" if self.loop else "?", db_path)
        log.info("token file %s%s", token_path, " (new)" if created else "")
        log.info("listening on %s", self.url)

    def _announce_runtime(self, station: str, token_path: Path) -> Any:
        """Write the file `cell ctl` finds this daemon by; returns what removes it."""
        from cell.daemon.runtime_file import remove_runtime_file, write_runtime_file

        try:
            path = write_runtime_file(station, self.url, token_path)
        except OSError as exc:
            log.warning("cell ctl will need --url: cannot write the runtime file: %s", exc.strerror or exc)
            return lambda: None
        return lambda: remove_runtime_file(path)

    def _reload_in_background(self) -> None:
        if self.watcher is not None:
            self.watcher.check_soon()   # from a signal handler: wake the watcher, never wait or lock

    # -- the status: one snapshot of one tick boundary ----------------------------------------------------------
    def _watch_status(self, controller: StationController) -> None:
        """Publish the alarm lists, counters, OEE and camera overlays with the controller's snapshot, so
        that one status read is one instant: never an alarm from a tick whose state change is not in it."""
        self.controller = controller
        self._serve_status(controller.snapshot, self._status_of)
        controller.add_snapshot_part(self._tick_parts)

    def _tick_parts(self) -> dict[str, Any]:
        """The parts of the status the tick changes besides the controller's own (on the tick thread)."""
        assert self.controller is not None
        return station_parts(self.controller, self.counters, self.wall_origin, frames=self.frames)

    def _status_of(self, snapshot: dict[str, Any]) -> dict[str, Any]:
        """The status of one snapshot, with what is the daemon's own rather than the tick's."""
        return {
            "station": self.controller.station.config.name if self.controller is not None else None,
            "sim": self.sim,
            "pid": os.getpid(),
            "url": self.url,
            "started_wall": self.started_wall,
            **snapshot,
            "wall_origin": self.wall_origin,
            "signal_names": self.signal_names,
            "ticks": self.loop.stats.summary() if self.loop is not None else None,
            "tick_age_s": round(time.monotonic() - self._last_tick, 3),
            "reload": self.watcher.status() if self.watcher is not None else None,
            "shutdown": self.shutdown.status() if self.shutdown is not None else None,
            "plant": self.plant.status() if self.plant is not None else None,
            "control_api": self.api_status(),
        }

    # -- the Backend the HTTP API serves (HTTP threads; status and status_body: ServedDaemon) ---------------
    def alarms(self) -> dict[str, Any]:
        controller = self.controller
        if controller is None:
            return {"active": [], "history": []}
        return alarms_body([(None, controller)], self.wall_origin)

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        assert self.controller is not None
        self._only_this_station(args.pop("station", None))
        result: dict[str, Any] = self.controller.requests.ask(kind, origin, self.settings.command_timeout_s,
                                                              **args)
        return result

    def camera_jpeg(self, camera: str) -> bytes | None:
        return self.frames.jpeg(camera) if self.frames is not None else None

    def _only_this_station(self, station: str | None) -> None:
        """A request naming a station (as a line daemon takes) must name this one."""
        assert self.controller is not None
        name = self.controller.station.config.name
        if station is not None and station != name:
            raise BadRequest(f"this daemon runs station {name} alone, not {station!r}")

    def reload_check(self, station: str | None = None) -> dict[str, Any]:
        assert self.watcher is not None
        self._only_this_station(station)
        return self.watcher.request_check(timeout_s=RELOAD_WAIT_S)

