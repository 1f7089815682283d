"""``cell daemon LINE``: a line file's stations under the daemon, each its own PackML state machine.

The line is built the way ``cell run LINE`` builds it (one clock, one simulated world, the wires:
`cell.station.line.Line`) and its records and recordings kept by the run session, but on the wall
clock at the line's rate, with a `LineController` over one `StationController` per station: a
command from the control API goes to every station (refused, naming the station, before any moves
when one cannot take it), SIGTERM/SIGINT start every station's Stop-then-exit sequence and the
daemon exits once every station would have. ``/api/status`` gives the line's state (the one every
station is in, else each station's) and each station's own snapshot under ``stations``. The line
file has no ``[daemon]`` table: the defaults and the command line's options apply. A line has no
hot reload yet (a changed file needs a restart).
"""

from __future__ import annotations

import logging
import os
import signal
import time
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from cell.daemon.http_api import ControlAPI
from cell.daemon.requests import RequestQueue
from cell.daemon.settings import DaemonSettings
from cell.daemon.tick_loop import FixedRateLoop
from cell.daemon.token import default_token_path, load_or_create_token
from cell.lifecycle import StateChange

if TYPE_CHECKING:
    from cell.daemon.line_controller import LineController
    from cell.daemon.runner import DaemonOptions
    from cell.station.line import Line

log = logging.getLogger("cell.daemon")


class LineDaemon:
    """A line under the daemon; `run()` returns the exit code. The control API's backend."""

    def __init__(self, options: DaemonOptions, path: Path) -> None:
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

    def run(self) -> int:
        from cell.clock import WallClock
        from cell.daemon.line_controller import LineController
        from cell.run.session import RecordingRequest, RunSession, RunSettings
        from cell.station.line import Line, LineOptions, load_line_config
        from cell.tree.registry import NodeRegistry

        opts = self.options
        config = load_line_config(self.path)
        self.line_name = config.name
        if opts.cell is not None:   # one cell of a line of cells (cell line LINE: cell.line.supervisor)
            from cell.line.cells import cell_line_config

            config = cell_line_config(config, opts.cell)
        token_path = opts.token_file or default_token_path()
        token, created = load_or_create_token(token_path)
        self.token_hint = f"the token is in {token_path} on the daemon's computer"
        api = ControlAPI(self, token, self.settings.host, self.settings.port)
        session = RunSession(RunSettings(
            sim=opts.sim, seed=opts.seed, report_recovered=False, recording=RecordingRequest.from_args(opts.recording),
            run_info=lambda key: {"daemon": True, "pid": os.getpid(), "seed": opts.seed, "line": key}))
        clock = WallClock(1.0 / config.tick_hz)
        self.line = line = Line(config, NodeRegistry.default(), LineOptions(
            sim=opts.sim, seed=opts.seed, records=session.records_for, clock=clock))
        session.attach(line)
        try:
            line.build()
            line.connect(opts.connect_timeout_s)
            session.start(tick_results=False)
            self.controller = LineController(line.stations, session.records, self._on_state, clock.now)
            self.plant = self._plant(token_path, session.records)
            if self.plant is not None:
                self.plant.start()
            self.loop = FixedRateLoop(config.tick_hz, late_after_s=self.settings.late_tick_s)
            self._install_signals()
            api.start()
            self.url = api.url
            log.info("line %s%s: %d stations (%s), %g Hz", config.name, " (simulated)" if opts.sim else "",
                     len(line.stations), ", ".join(line.stations), config.tick_hz)
            log.info("token file %s%s", token_path, " (new)" if created else "")
            log.info("listening on %s", self.url)
            self._autostart = "reset" if self.settings.autostart else None
            self.loop.run(self._tick)
        finally:
            api.close()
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
        log.info("exit %d", self.exit_code)
        return self.exit_code

    def _tick(self) -> None:
        line, controller, loop = self.line, self.controller, self.loop
        assert line is not None and controller is not None and loop is not None
        for request in self.requests.drain():
            controller.apply(request)
        if line.world is not None:
            line.world.step(line.clock.now())   # once per tick, before any station (cell.station.line)
        line.ticks += 1
        controller.tick()
        if self.plant is not None:
            self.plant.after_tick()
        if self._autostart is not None:
            self._autostart_step(controller)
        code = controller.exit_code()
        if code is not None:
            self.exit_code = code
            loop.stop()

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

    def _on_state(self, change: StateChange) -> None:
        log.info("line: %s -> %s", change.old.name, change.new.name)

    # -- signals: every station's shutdown sequence hears them ---------------------------------------
    def _install_signals(self) -> None:
        for signum in (signal.SIGTERM, signal.SIGINT):
            self._previous[signum] = signal.signal(signum, self._on_signal)

    def _restore_signals(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self.controller is not None:
            self.controller.shutdown.request(signal.Signals(signum).name)   # only noted: the tick acts on it

    # -- the Backend the HTTP API serves (HTTP threads) ---------------------------------------------
    def status(self) -> dict[str, Any]:
        controller, line = self.controller, self.line
        if controller is None or line is None:
            return {"state": None, "starting": True}
        stations = {one.key: {**one.controller.snapshot(), "station": one.station.config.name}
                    for one in controller.stations}
        return {"line": line.config.name, "sim": self.sim, "pid": os.getpid(), "url": self.url,
                "started_wall": self.started_wall, "state": controller.state_name(),
                "stations": stations, "alarms": self._alarms(active_only=True),
                "ticks": self.loop.stats.summary() if self.loop is not None else None,
                "plant": self.plant.status() if self.plant is not None else None}

    def alarms(self) -> dict[str, Any]:
        return {"active": self._alarms(active_only=True), "history": self._alarms(active_only=False)}

    def _alarms(self, *, active_only: bool) -> list[dict[str, Any]]:
        if self.controller is None:
            return []
        found = []
        for one in self.controller.stations:
            for alarm in one.station.alarms.all():
                if alarm.active or not active_only:
                    found.append({**alarm.to_json(), "station": one.key, "text": f"{one.key}: {alarm}"})
        return found

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        result: dict[str, Any] = self.requests.ask(kind, origin, self.settings.command_timeout_s, **args)
        return result

    def camera_jpeg(self, camera: str) -> bytes | None:
        return None        # the operator page's camera view is a station daemon's (a line has no one camera)

    def reload_check(self) -> dict[str, Any]:
        return {"checked": False, "reason": "a line has no hot reload yet: restart the daemon"}
