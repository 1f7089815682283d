"""``cell daemon LINE``: a line file's stations under the daemon, each its own PackML state machine.

The line is built the way ``cell run LINE`` builds it (one clock, one simulated world, the wires:
`cell.station.line.Line`) and its records and recordings kept by the run session, but on the wall
clock at the line's rate, with a `LineController` over one `StationController` per station: a
command from the control API goes to every station (refused, naming the station, before any moves
when one cannot take it), SIGTERM/SIGINT start every station's Stop-then-exit sequence and the
daemon exits once every station would have. A command that names a station (``{"command": "hold",
"station": "ur5"}``, ``cell ctl hold --station ur5``) goes to that station alone and the others run
on. ``/api/status`` gives the line's state and figures and each station's own under ``stations``
(`cell.daemon.line_status`); the operator page shows them all. The control API, its process and its
supervision, and the status as one versioned snapshot of a tick boundary are the station daemon's
(`cell.daemon.served`): the line's snapshot is taken once every station has ticked, and a command is
answered after it. The ``api_down`` alarm is the line's first station's (its PackML unit's, as for
``--opcua``).

Hot reload as for one station (`cell.daemon.reload`): each station has its own watcher, and a valid new
version of its files is installed when *that* station rests (Stopped, Idle, Held, Aborted) while the
others run on; ``POST /api/reload`` (``{"station": NAME}`` for one, else every station) and SIGHUP
force a check. A change of the line file itself (stations, wires, ``[sim]``) needs a restart and is
reported as such. The line file has no ``[daemon]`` table: the defaults and the command line's
options apply (``--db`` is refused: each station keeps its own database). systemd's notifications
(`cell.daemon.systemd`) as for one station, with the line's state.
"""

from __future__ import annotations

import hashlib
import logging
import os
import signal
import time
from functools import partial
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from cell.daemon.failing_ticks import FailingTicks
from cell.daemon.line_status import LineSnapshot, station_part
from cell.daemon.requests import BadRequest, RequestQueue
from cell.daemon.served import ServedDaemon
from cell.daemon.settings import DaemonSettings
from cell.daemon.station_parts import alarms_body
from cell.daemon.systemd import SystemdNotifier
from cell.daemon.tick_loop import FixedRateLoop
from cell.daemon.token import ENGINEER_TOKEN_FILE, default_token_path, load_or_create_token
from cell.errors import CellError
from cell.lifecycle import StateChange

if TYPE_CHECKING:
    from cell.daemon.counters import PartCounters
    from cell.daemon.line_controller import LineController
    from cell.daemon.runner import DaemonOptions
    from cell.station.line import Line

log = logging.getLogger("cell.daemon")
RELOAD_WAIT_S = 10.0


class LineDaemon(ServedDaemon):
    """A line under the daemon; `run()` returns the exit code. The control API's backend."""

    def __init__(self, options: DaemonOptions, path: Path) -> None:
        super().__init__()
        self.options = options
        self.path = path
        self.sim = options.sim
        self.token_hint = ""
        self.settings = DaemonSettings().overridden(host=options.host, port=options.port,
                                                    stop_timeout_s=options.stop_timeout_s,
                                                    autostart=options.autostart)
        self.requests = RequestQueue()
        self.line: Line | None = None
        self.controller: LineController | None = None
        self.loop: FixedRateLoop | None = None
        self.url = ""
        self.started_wall = time.time()
        self.exit_code = 0
        self._previous: dict[int, Any] = {}
        self._autostart: str | None = None
        self.plant: Any = None   # cell.plant.unit.PlantUnit with --opcua / --mqtt
        self.line_name = ""
        self.output = ""         # the station whose finished parts are the line's
        self.counters: dict[str, PartCounters] = {}
        self.wall_origin = time.time()
        self._last_tick = time.monotonic()
        self._line_digest = ""
        self.handoff: Any = None   # cell.line.handoff.Handoff of a cell with a next or an upstream cell
        self.snapshot: LineSnapshot | None = None
        self.failing_ticks: FailingTicks | None = None
        self.notifier = SystemdNotifier()   # as for one station: a cell of a line runs under systemd too

    def run(self) -> int:
        from cell.clock import WallClock
        from cell.daemon.line_controller import LineController
        from cell.run.session import RecordingRequest, RunSession, RunSettings
        from cell.station.line import Line, LineOptions, load_line_config
        from cell.tree.registry import NodeRegistry

        opts = self.options
        if opts.db is not None:   # as `cell run LINE` says: never a path silently not used
            raise CellError("--db names one station's database; a line keeps one per station (default places)")
        config = load_line_config(self.path)
        self.line_name = config.name
        plan = None
        if opts.cell is not None:   # one cell of a line of cells (cell line LINE: cell.line.supervisor)
            from cell.line.cells import cell_line_config, read_cells
            from cell.line.handoff import handoff_plan

            plan = handoff_plan(config.name, read_cells(config), opts.cell)
            config = cell_line_config(config, opts.cell)
        token_path = opts.token_file or default_token_path()
        token, created = load_or_create_token(token_path)
        # The engineer's token (reload, test hooks' peers) sits next to the operator's, as for one station.
        engineer_path = token_path.with_name(ENGINEER_TOKEN_FILE)
        engineer_token, _ = load_or_create_token(engineer_path)
        self.token_hint = (f"the operator token is in {token_path}, the engineer token in {engineer_path}, on "
                           "the daemon's computer")
        self._line_digest = self._digest()
        api = self._open_api(token, self.settings.host, self.settings.port, engineer_token)
        remove_runtime_file: Any = None
        session = RunSession(RunSettings(
            sim=opts.sim, seed=opts.seed, report_recovered=False, recording=RecordingRequest.from_args(opts.recording),
            run_info=lambda key: {"daemon": True, "pid": os.getpid(), "seed": opts.seed, "line": key}))
        clock = WallClock(1.0 / config.tick_hz, speed=opts.sim_speed)
        handoff = self._handoff_for(plan, next(iter(config.stations))) if plan is not None and plan.active else None
        self.line = line = Line(config, NodeRegistry.default(), LineOptions(
            sim=opts.sim, seed=opts.seed, records=session.records_for, handoff=handoff, clock=clock))
        session.attach(line)
        try:
            line.build()
            line.connect(opts.connect_timeout_s)
            session.start(tick_results=False)
            # Station time 0 as a time of day (shifts, the page's clock), as for one station.
            self.wall_origin = time.time() - clock.now()
            self.controller = LineController(line.stations, session.records, self._on_state, clock.now,
                                             sim_hooks=opts.sim, wall_origin=self.wall_origin)
            if self.notifier.enabled:   # systemd's STATUS=: the line's state, or each station's while they differ
                for one in self.controller.stations:
                    one.controller.lifecycle.subscribe(self._tell_systemd)
            # A tick that raises is reported and the line ticks on, as one station does (cell.daemon.failing_ticks).
            self.failing_ticks = FailingTicks(self.controller.stations[0].controller._report_unexpected)
            self.output = config.output if config.output in line.stations else list(line.stations)[-1]
            self._watch(session.records)
            self._watch_status(self.controller)
            self.plant = self._plant(token_path, session.records)
            if self.plant is not None:
                self.plant.start()
            self._start_handoff()
            self.loop = FixedRateLoop(config.tick_hz * opts.sim_speed, late_after_s=self.settings.late_tick_s)
            self._install_signals()
            api.start()
            self.url = api.url
            remove_runtime_file = self._announce_runtime(config.name, token_path)
            log.info("line %s%s: %d stations (%s), %g Hz", config.name, " (simulated)" if opts.sim else "",
                     len(line.stations), ", ".join(line.stations), config.tick_hz)
            log.info("token file %s%s", token_path, " (new)" if created else "")
            log.info("listening on %s", self.url)
            self._autostart = "reset" if self.settings.autostart else None
            self.notifier.ready(f"{config.name}: {self.controller.state_name()}")
            self.loop.run(self._tick)
        finally:
            self.notifier.stopping()
            api.close()
            if remove_runtime_file is not None:
                remove_runtime_file()
            self._unwatch()
            if self.handoff is not None:
                self.handoff.close()
            if self.plant is not None:
                self.plant.close()
            self._restore_signals()
            try:
                if self.controller is not None:
                    left = self.controller.exit()
                    if left:
                        log.warning("parts left unfinished: %s (reported again at the next start)", ", ".join(left))
                else:
                    line.close()
            finally:
                session.close_recorders()
                session.close_records()
                self.notifier.close()
        log.info("exit %d", self.exit_code)
        return self.exit_code

    def _tick(self) -> None:
        controller, loop, failing = self.controller, self.loop, self.failing_ticks
        assert controller is not None and loop is not None and failing is not None
        if not failing.tick(self._tick_line):
            self.exit_code = 1
            loop.stop()
            return
        self._last_tick = now = time.monotonic()
        self.notifier.watchdog(now)
        if self.plant is not None:
            failing.guarded("the plant interfaces", self.plant.after_tick)
        if self._autostart is not None:
            self._autostart_step(controller)
        code = controller.exit_code()
        if code is not None:
            self.exit_code = code
            loop.stop()

    def _tick_line(self) -> None:
        """One line tick: the requests, the shared world once, every station, the line's snapshot."""
        line, controller = self.line, self.controller
        assert line is not None and controller is not None
        try:
            for request in self.requests.drain():
                controller.apply(request)
            if line.world is not None:
                if self.handoff is not None:
                    self._handoff_world(line.world, line.clock.now())
                line.world.step(line.clock.now())   # once per tick, before any station (cell.station.line)
            line.ticks += 1
            controller.tick()
            first = controller.stations[0].station
            self._watch_api(first.alarms, first.events, "the line runs on")
            if self.snapshot is not None:
                self.snapshot.publish()
        finally:
            # Answered once the line's snapshot of this tick is out, as for one station: a client that
            # reads the status after the answer to its command sees what the command did.
            controller.answer_requests()

    def _autostart_step(self, controller: LineController) -> None:
        state = controller.state_name()
        try:
            if self._autostart == "reset" and state == "Stopped":
                controller.command("reset", "autostart")
                self._autostart = "start"
            elif self._autostart == "start" and state == "Idle":
                controller.command("start", "autostart")
                self._autostart = None
        except Exception as exc:   # a refused autostart is logged, never fatal
            log.warning("autostart stopped: %s", exc)
            self._autostart = None

    def _plant(self, token_path: Path, records_of: dict[str, Any]) -> Any:
        """--opcua / --mqtt on a line: the line's first station is its PackML unit (its PackTags; a
        command through it goes to every station, as from the control API). Its [plant] table applies."""
        opts, controller = self.options, self.controller
        if (opts.opcua is None and opts.mqtt is None) or controller is None:
            return None
        from cell.plant.settings import read_plant_settings
        from cell.plant.unit import PlantUnit

        first = controller.stations[0]
        settings, endpoint, broker = read_plant_settings(first.station.config)
        settings = settings.overridden(opcua=(opts.opcua or endpoint) if opts.opcua is not None else None,
                                       mqtt=(opts.mqtt or broker) if opts.mqtt is not None else None)
        records = records_of[first.key]
        topic_station = None
        if opts.cell is not None:   # topics cell/<line>/<cell>/...: the line's name, the cell's
            topic_station = opts.cell
            settings = settings.overridden(line=self.line_name)
        return PlantUnit(settings, first.controller, records, Path(records.path), self.ask, token_path,
                         topic_station=topic_station)

    # -- reload and the part counters, per station ----------------------------------------------------
    def _watch(self, records_of: dict[str, Any]) -> None:
        from cell.daemon.counters import PartCounters
        from cell.daemon.reload import ReloadWatcher

        assert self.controller is not None
        for one in self.controller.stations:
            records = records_of[one.key]
            self.counters[one.key] = PartCounters(Path(records.path), records.run_id, one.station.config.name)
            one.controller.reload = ReloadWatcher(one.station, check_s=self.settings.reload_check_s,
                                                 log_name=one.key).start()

    def _unwatch(self) -> None:
        for one in self.controller.stations if self.controller is not None else []:
            if one.controller.reload is not None:
                one.controller.reload.close()
        for counters in self.counters.values():
            counters.close()

    def _digest(self) -> str:
        try:
            return hashlib.sha256(self.path.read_bytes()).hexdigest()
        except OSError:
            return "<missing>"

    def _line_restart_needed(self) -> str | None:
        if self._digest() == self._line_digest:
            return None
        return f"restart needed: the line file {self.path} changed (stations, wires and [sim] are read at start)"

    def _announce_runtime(self, name: str, token_path: Path) -> Any:
        """The file `cell ctl` finds this daemon by (under the line's name, listing its stations)."""
        from cell.daemon.runtime_file import remove_runtime_file, write_runtime_file

        assert self.controller is not None
        stations = [n for one in self.controller.stations for n in (one.key, one.station.config.name)]
        try:
            path = write_runtime_file(name, self.url, token_path, stations=list(dict.fromkeys(stations)))
        except OSError as exc:
            log.warning("cell ctl will need --url: cannot write the runtime file: %s", exc.strerror or exc)
            return None
        return lambda: remove_runtime_file(path)

    # -- the part handoff of a cell of a line (cell.line.handoff) --------------------------------------
    def _handoff_for(self, plan: Any, unit_key: str) -> Any:
        """The cell's unit station (its first: the one whose outbox the MQTT publisher sends) gets the
        handoff service (`Services.handoff`); the others none."""
        from cell.line.handoff import Handoff

        def make(key: str, config: Any, records: Any) -> Handoff | None:
            if key != unit_key or records is None:
                return None
            self.handoff = Handoff(plan, records, config.name)
            return self.handoff
        return make

    def _start_handoff(self) -> None:
        handoff, opts = self.handoff, self.options
        if handoff is None:
            return
        broker = opts.mqtt or (self.plant.settings.mqtt if self.plant is not None else None)
        if not broker:
            log.warning("cell %s hands parts over through the broker, and has none (--mqtt URL): its exit stays "
                        "closed and its entry empty", opts.cell)
            return
        handoff.start(broker)
        if self.plant is not None:
            self.plant.tracker.blocked_by.append(handoff.blocked)
            self.plant.tracker.starved_by.append(handoff.starved)

    def _handoff_world(self, world: Any, now: float) -> None:
        """In --sim: the parts that reached the entry into the world, and whether the exit is open."""
        handoff = self.handoff
        receive = getattr(world, "receive_part", None)
        if receive is not None and handoff.plan.upstream:
            for arrival in handoff.arrivals(now):
                receive(arrival.part, arrival.part_type)
        open_exit = getattr(world, "exit_open", None)
        if open_exit is not None and handoff.plan.exit_to is not None:
            open_exit(handoff.exit_open())

    def _on_state(self, change: StateChange) -> None:
        log.info("line: %s -> %s", change.old.name, change.new.name)

    def _tell_systemd(self, change: StateChange) -> None:
        if self.controller is not None:
            self.notifier.status(str(self.controller.state_name()))

    # -- signals: every station's shutdown sequence hears them ---------------------------------------
    def _install_signals(self) -> None:
        for signum in (signal.SIGTERM, signal.SIGINT):
            self._previous[signum] = signal.signal(signum, self._on_signal)
        self._previous[signal.SIGHUP] = signal.signal(signal.SIGHUP, self._on_hangup)

    def _on_hangup(self, signum: int, frame: FrameType | None) -> None:
        for one in self.controller.stations if self.controller is not None else []:
            if one.controller.reload is not None:
                one.controller.reload.check_soon()   # wakes the watcher; never waits or locks

    def _restore_signals(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.controller is not None:
            self.controller.shutdown.request(signal.Signals(signum).name)   # only noted: the tick acts on it

    # -- the status: one snapshot of one line tick boundary ---------------------------------------------
    def _watch_status(self, controller: LineController) -> None:
        """Each station's alarms, counters, OEE and reload status with its controller's snapshot, and
        the line's snapshot over them (`cell.daemon.line_status.LineSnapshot`)."""
        for one in controller.stations:
            one.controller.add_snapshot_part(partial(station_part, one, self.counters.get(one.key),
                                                     self.wall_origin))
        self.snapshot = snapshot = LineSnapshot(controller.stations, self.output)
        self._serve_status(snapshot.get, self._status_of)

    def _status_of(self, snapshot: dict[str, Any]) -> dict[str, Any]:
        """The status of one line snapshot, with what is the daemon's own rather than the tick's."""
        assert self.line is not None
        return {"line": self.line.config.name, "station": self.line.config.name, "sim": self.sim,
                "pid": os.getpid(), "url": self.url, "started_wall": self.started_wall,
                "wall_origin": self.wall_origin,
                **snapshot,
                "line_file": {"path": str(self.path.resolve()), "restart_needed": self._line_restart_needed()},
                "ticks": self.loop.stats.summary() if self.loop is not None else None,
                "tick_age_s": round(time.monotonic() - self._last_tick, 3),
                "plant": self.plant.status() if self.plant is not None else None,
                "handoff": self.handoff.status() if self.handoff is not None else None,
                "control_api": self.api_status()}

    # -- the Backend the HTTP API serves (HTTP threads; status and status_body: ServedDaemon) ------------
    def alarms(self) -> dict[str, Any]:
        """``GET /api/alarms`` in one station's shape over every station (`station_parts.alarms_body`)."""
        controller = self.controller
        if controller is None:
            return {"active": [], "history": []}
        return alarms_body([(one.key, one.controller) for one in controller.stations], self.wall_origin)

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        if self._names_the_line(args.get("station")):
            args.pop("station")   # the line's own name: every station
        result: dict[str, Any] = self.requests.ask(kind, origin, self.settings.command_timeout_s, **args)
        return result

    def _names_the_line(self, station: Any) -> bool:
        """The line's name, or the cell's (``line.qc`` under ``--cell``, as its runtime file says)."""
        return station is not None and station in (self.line_name, self.line.config.name if self.line else None)

    def camera_jpeg(self, camera: str) -> bytes | None:
        return None        # the operator page's camera view is a station daemon's (a line has no one camera)

    def reload_check(self, station: str | None = None) -> dict[str, Any]:
        """Check one station's files now (or every station's) and wait for the result, as for one station."""
        from cell.daemon.line_status import reload_entry

        controller = self.controller
        if controller is None:
            raise BadRequest("the line is still starting")
        chosen = controller.stations if station is None or self._names_the_line(station) else \
            [controller.find(station)]
        answers: dict[str, Any] = {}
        for one in chosen:
            assert one.controller.reload is not None
            checked = one.controller.reload.request_check(timeout_s=RELOAD_WAIT_S)["checked"]
            answers[one.key] = {**(reload_entry(one) or {}), "checked": checked}
        reply: dict[str, Any] = {"line": self.line_name, "stations": answers,
                                 "restart_needed": self._line_restart_needed(),
                                 "checked": all(a["checked"] for a in answers.values())}
        if self.bodies is not None:
            self.bodies.stale()   # the line file's state is read when a body is built, not in the snapshot
        if len(chosen) == 1:   # one station's reload status, in the single station's shape
            line_restart = reply["restart_needed"]
            reply.update({**answers[chosen[0].key], "station": chosen[0].key})
            reply["restart_needed"] = "; ".join(r for r in (line_restart, reply.get("restart_needed")) if r) or None
        return reply
