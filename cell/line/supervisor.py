"""``cell line LINE.toml``: the line supervisor over cells that run as separate processes.

It spawns the ``spawn = true`` cells (`CellProcess`, each its own ``cell daemon --cell`` with an OPC
UA endpoint on a free loopback port), reaches every cell as an OPC UA client (`CellLink`), Resets and
Starts them in ``[cells] start_order`` (default: downstream first), then polls their PackTags and keeps
the line file's rules (`cell.line.cells`):

- a cell with a cause in its ``hold_upstream_on`` (blocked, starved, held, unreachable) holds the cells
  that feed it; once the cause is gone the supervisor unholds what it held;
- a cause in a cell's ``stop_line_on`` (stopped, aborted, unreachable) stops the whole line;
- a spawned cell whose process died is started again; a cell that comes back (a restarted process,
  a link restored) in Stopped or Idle while the line runs is Reset and Started on its own, the others
  untouched.

It shows the line on one API (`ControlAPI`: ``GET /api/status`` with every cell and the line's OEE;
``POST /api/command`` with the token fans a command out to the cells) and as a PackML unit of its own
over OPC UA (`PackMLServer` of cell.plant, fed with the line's `UnitTags`). SIGTERM/SIGINT stop every
cell (upstream first), end the spawned processes and exit 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cell.daemon.systemd import SystemdNotifier
from cell.errors import CellError
from cell.lifecycle import CommandRefused, PackMLState
from cell.line.cell_link import CellCommandRefused, CellLink
from cell.line.cell_process import CellProcess
from cell.line.cells import CellSpec, LineCells
from cell.line.oee import UnitTimes, line_oee
from cell.ports import free_loopback_port
from cell.station.line import LineConfig

log = logging.getLogger("cell.line")
S = PackMLState
# The line's state is its least advanced cell's, in this order (a line is Execute only when every cell is).
_PRECEDENCE = (S.Aborting, S.Aborted, S.Stopping, S.Stopped, S.Clearing, S.Holding, S.Held, S.Unholding,
               S.Suspending, S.Suspended, S.Unsuspending, S.Resetting, S.Idle, S.Starting, S.Execute,
               S.Completing, S.Complete)
RETRY_S = 5.0          # a refused bring-up of a cell that came back is tried again this often
COMMANDS = {"reset": "Reset", "start": "Start", "stop": "Stop", "hold": "Hold", "unhold": "Unhold",
            "suspend": "Suspend", "unsuspend": "Unsuspend", "abort": "Abort", "clear": "Clear"}


@dataclass
class SupervisorOptions:
    sim: bool = False
    seed: int | None = None
    data_dir: Path | None = None         # default: <CELL data dir>/line/<line>
    port: int = 0                        # the line's control API (0: a free one)
    opcua: str | None = None             # the line's own PackML unit; None: a free loopback port
    start: bool = True                   # Reset and Start the line once every cell is reachable
    parts: int | None = None             # exit once the output cell has processed this many parts
    poll_s: float = 0.25
    connect_timeout_s: float = 120.0     # every cell reachable within this, else the start fails
    command_timeout_s: float = 30.0      # a cell reaching the state a command asks for
    stop_timeout_s: float = 60.0
    max_run_s: float | None = None       # a bound on the whole run (tests, benchmarks)
    token_file: Path | None = None
    mqtt: str | None = None              # every spawned cell publishes to this broker (cell/<line>/<cell>/...)
    sim_speed: float = 1.0               # --sim: the cells' station clocks this many times the wall's


@dataclass
class CellWatch:
    """The supervisor's view of one cell."""

    spec: CellSpec
    link: CellLink
    process: CellProcess | None
    held_by: str | None = None           # the cell whose cause made the supervisor hold this one
    restarts: int = 0
    recover: bool = False                # came back after a loss: bring it to Execute on its own
    recover_after: float = 0.0           # (monotonic) the next try, after a refusal
    waiting_for: str | None = None       # why the cell cannot be brought back yet (an operator's ack)
    events: list[str] = field(default_factory=list)

    def causes(self) -> set[str]:
        if not self.link.reachable or self.link.tags is None:
            return {"unreachable"}
        t = self.link.tags
        out = set()
        if t.blocked:
            out.add("blocked")
        if t.starved:
            out.add("starved")
        if t.state in (S.Held, S.Holding):
            out.add("held")
        if t.state in (S.Stopped, S.Stopping):
            out.add("stopped")
        if t.state in (S.Aborted, S.Aborting):
            out.add("aborted")
        return out


class LineSupervisor:
    """The supervisor of one line of cells; `run()` returns the exit code. The control API's backend."""

    sim = False            # the control API's test-only sim hook does not exist here

    def __init__(self, config: LineConfig, cells: LineCells, options: SupervisorOptions) -> None:
        from cell.records import default_data_dir

        self.config = config
        self.cells = cells
        self.options = options
        self.data_dir = options.data_dir or default_data_dir() / "line" / config.name
        self.watches: dict[str, CellWatch] = {}
        self.running = False                 # the line is meant to produce (started, not stopped)
        self.stopped_by: str | None = None
        self.token_hint = ""
        self.url = ""
        self.opcua_endpoint = ""
        self.exit_code = 0
        self.started_wall = time.time()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._lock = asyncio.Lock()
        self._state_s: dict[int, float] = {}   # seconds in each line state (the line unit's times)
        self._state_since = time.monotonic()
        self._state = S.Stopped
        self._unit: Any = None
        self.polls = 0
        self.notifier = SystemdNotifier()   # the unit's main process under systemd; its cells are not

    # -- setup -----------------------------------------------------------------------------------------
    def _make_watches(self) -> None:
        for spec in self.cells.cells.values():
            unit = self.config.stations[spec.stations[0]].name
            if spec.spawn:
                endpoint = f"opc.tcp://127.0.0.1:{spec.port or free_loopback_port()}"
                process = CellProcess(spec.name, self.config.path, endpoint, self.data_dir / spec.name,
                                      sim=self.options.sim, seed=self.options.seed, mqtt=self.options.mqtt,
                                      sim_speed=self.options.sim_speed)
                link = CellLink(spec.name, endpoint, unit, None)
            else:
                assert spec.endpoint is not None
                process = None
                link = CellLink(spec.name, spec.endpoint, unit, _endpoint_password(self.data_dir, spec))
            self.watches[spec.name] = CellWatch(spec, link, process)

    def run(self) -> int:
        from cell.daemon.http_api import ControlAPI
        from cell.daemon.token import default_token_path, load_or_create_token

        self.data_dir.mkdir(parents=True, exist_ok=True)
        token_path = self.options.token_file or default_token_path()
        token, _created = load_or_create_token(token_path)
        self.token_hint = f"the token is in {token_path}"
        self._make_watches()
        api = ControlAPI(self, token, "127.0.0.1", self.options.port)
        try:
            for w in self.watches.values():
                if w.process is not None:
                    w.process.start()
            api.start()
            self.url = api.url
            self._start_unit(token_path)
            log.info("line %s: %d cells (%s); status on %sapi/status; PackML unit on %s", self.config.name,
                     len(self.watches), ", ".join(self.watches), self.url, self.opcua_endpoint)
            asyncio.run(self._main())
        finally:
            api.close()
            if self._unit is not None:
                self._unit.close()
            for name in reversed(self.cells.start_order):
                process = self.watches[name].process if name in self.watches else None
                if process is not None:
                    process.stop(self.options.stop_timeout_s)
                    process.close()
            self.notifier.close()
        log.info("exit %d", self.exit_code)
        return self.exit_code

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        for signum in (signal.SIGTERM, signal.SIGINT):
            self._loop.add_signal_handler(signum, self._on_signal, signum)
        watchdog = asyncio.create_task(self._ping_watchdog())
        try:
            await self._reach_all()
            if self.options.start and not self._stop.is_set():
                await self.start_line()
            # Ready once every cell answers (and the line was started when asked): `systemctl start`
            # returns with the line up, as it does for one station.
            self.notifier.ready(f"{self.config.name}: {self.line_state().name}")
            deadline = None if self.options.max_run_s is None else time.monotonic() + self.options.max_run_s
            while not self._stop.is_set():
                await self._poll_once()
                if self._parts_done():
                    log.info("line %s: %d parts out", self.config.name, self._output_count())
                    break
                if deadline is not None and time.monotonic() > deadline:
                    log.warning("line %s: --max-run-s reached", self.config.name)
                    self.exit_code = 1
                    break
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(self._stop.wait(), self.options.poll_s)
            self.notifier.stopping()   # as the stop begins: systemd's TimeoutStopSec covers the cells' Stop
            await self.stop_line("the supervisor is stopping")
        finally:
            watchdog.cancel()
            for signum in (signal.SIGTERM, signal.SIGINT):
                self._loop.remove_signal_handler(signum)
            for w in self.watches.values():
                await w.link.close()

    async def _ping_watchdog(self) -> None:
        """systemd's watchdog from the supervisor's event loop: a loop that hangs stops the pings."""
        if self.notifier.watchdog_s is None:
            return
        while True:
            self.notifier.watchdog(time.monotonic())
            await asyncio.sleep(min(1.0, self.notifier.watchdog_s / 2.0))

    def _on_signal(self, signum: int) -> None:
        log.info("line %s: %s: stopping every cell", self.config.name, signal.Signals(signum).name)
        assert self._stop is not None
        self._stop.set()

    async def _reach_all(self) -> None:
        """Every cell reachable (its password read when spawned), bounded by connect_timeout_s."""
        deadline = time.monotonic() + self.options.connect_timeout_s
        assert self._stop is not None
        while not self._stop.is_set():
            waiting = []
            for w in self.watches.values():
                if w.link.reachable:
                    continue
                if w.process is not None:
                    if not w.process.alive():
                        raise CellError(f"cell {w.spec.name} exited with {w.process.exit_code()} before it was "
                                        f"reachable: {w.process.last_log_line()} (log: {w.process.log_path})")
                    w.link.password = w.link.password or w.process.password()
                    if w.link.password is None:
                        waiting.append(w.spec.name)
                        continue
                if await w.link.poll() is None:
                    waiting.append(w.spec.name)
            if not waiting:
                return
            if time.monotonic() > deadline:
                names = ", ".join(f"{n} ({self.watches[n].link.last_error})" for n in waiting)
                raise CellError(f"line {self.config.name}: cells not reachable within "
                                f"{self.options.connect_timeout_s:g} s: {names}")
            with contextlib.suppress(asyncio.TimeoutError):
                await asyncio.wait_for(self._stop.wait(), 0.5)

    # -- commands ----------------------------------------------------------------------------------------
    async def _command(self, w: CellWatch, name: str, want: tuple[PackMLState, ...]) -> None:
        """One command to one cell, then its state until it is in `want` (bounded)."""
        await w.link.command(name)
        deadline = time.monotonic() + self.options.command_timeout_s
        while True:
            tags = await w.link.poll()
            if tags is not None and tags.state in want:
                return
            if time.monotonic() > deadline:
                state = tags.state.name if tags is not None else "unreachable"
                raise CellCommandRefused(f"cell {w.spec.name}: {name} did not reach {want[0].name} within "
                                         f"{self.options.command_timeout_s:g} s (it is {state})")
            await asyncio.sleep(0.05)

    async def _bring_up(self, w: CellWatch) -> None:
        """Reset (from Stopped) and Start (from Idle) one cell."""
        tags = w.link.tags or await w.link.poll()
        if tags is None:
            raise CellCommandRefused(f"cell {w.spec.name} is unreachable ({w.link.last_error})")
        if tags.state in (S.Stopped, S.Complete):
            await self._command(w, "Reset", (S.Idle,))
            tags = w.link.tags
        if tags is not None and tags.state == S.Idle:
            await self._command(w, "Start", (S.Execute,))

    async def start_line(self) -> None:
        async with self._lock:
            self.stopped_by = None
            for name in self.cells.start_order:
                w = self.watches[name]
                try:
                    await self._bring_up(w)
                except CellCommandRefused as exc:   # the poll tries again (as for a cell that came back)
                    log.warning("line %s: %s (tried again every %g s)", self.config.name, exc, RETRY_S)
                    w.events.append(f"waiting: {exc}")
                    w.waiting_for = str(exc)
                    w.recover, w.recover_after = True, time.monotonic() + RETRY_S
            self.running = True
            log.info("line %s: started (%s)", self.config.name, " -> ".join(self.cells.start_order))

    async def stop_line(self, why: str) -> None:
        """Stop every reachable cell, upstream first (the reverse of the start order)."""
        async with self._lock:
            self.running = False
            for name in reversed(self.cells.start_order):
                w = self.watches[name]
                if w.link.reachable and w.link.tags is not None and w.link.tags.state not in (
                        S.Stopped, S.Aborted, S.Aborting, S.Stopping):
                    try:
                        await self._command(w, "Stop", (S.Stopped,))
                    except CellCommandRefused as exc:
                        log.warning("line %s: %s", self.config.name, exc)
                w.held_by = None
            log.info("line %s: stopped (%s)", self.config.name, why)

    async def fan_out(self, command: str) -> dict[str, str]:
        """A command to every reachable cell in the start order (Stop and Hold upstream first)."""
        name = COMMANDS[command]
        order = list(self.cells.start_order)
        if command in ("stop", "hold", "suspend", "abort"):
            order.reverse()
        replies: dict[str, str] = {}
        async with self._lock:
            calls = [self.watches[n].link.command(name) for n in order if self.watches[n].link.reachable]
            results = await asyncio.gather(*calls, return_exceptions=True)
        for n, r in zip([n for n in order if self.watches[n].link.reachable], results, strict=True):
            replies[n] = str(r)
        return replies

    # -- the poll: tags, processes, rules ----------------------------------------------------------------
    async def _poll_once(self) -> None:
        self.polls += 1
        for w in self.watches.values():
            was = w.link.reachable
            if w.process is not None and not w.process.alive() and not self._stop_requested():
                code = w.process.exit_code()
                log.warning("cell %s: process exited (%s): started again", w.spec.name, code)
                w.events.append(f"exited {code}, restarted")
                w.restarts += 1
                w.link.password = None
                await w.link._lost(RuntimeError(f"process exited {code}"))
                w.process.start()
            if w.process is not None and w.link.password is None:
                w.link.password = w.process.password()
                if w.link.password is None:
                    continue
            await w.link.poll()
            if not was and w.link.reachable and self.polls > 1:
                w.recover = True
                w.events.append("reachable again")
        self._track_state()
        if self.running:
            await self._apply_rules()
        self._push_unit()

    def _stop_requested(self) -> bool:
        return self._stop is not None and self._stop.is_set()

    async def _apply_rules(self) -> None:
        for w in self.watches.values():
            causes = w.causes()
            stop = causes & set(w.spec.stop_line_on)
            if stop:
                self.stopped_by = f"{w.spec.name}: {', '.join(sorted(stop))}"
                log.warning("line %s: cell %s is %s: stopping the line", self.config.name, w.spec.name,
                            ", ".join(sorted(stop)))
                await self.stop_line(self.stopped_by)
                return
        for w in self.watches.values():
            holding = w.causes() & set(w.spec.hold_upstream_on)
            for up in self.cells.upstream_of(w.spec.name):
                u = self.watches[up]
                tags = u.link.tags
                if holding and u.link.reachable and tags is not None and tags.state == S.Execute:
                    why = f"{w.spec.name} {', '.join(sorted(holding))}"
                    try:
                        await self._command(u, "Hold", (S.Held,))
                        u.held_by = w.spec.name
                        u.events.append(f"held: {why}")
                        log.info("line %s: held %s (%s)", self.config.name, up, why)
                    except CellCommandRefused as exc:
                        log.warning("line %s: %s", self.config.name, exc)
                elif not holding and u.held_by == w.spec.name and u.link.reachable and tags is not None \
                        and tags.state == S.Held:
                    try:
                        await self._command(u, "Unhold", (S.Execute,))
                        u.held_by = None
                        u.events.append(f"unheld: {w.spec.name} recovered")
                        log.info("line %s: unheld %s (%s recovered)", self.config.name, up, w.spec.name)
                    except CellCommandRefused as exc:
                        log.warning("line %s: %s", self.config.name, exc)
        now = time.monotonic()
        for w in self.watches.values():
            tags = w.link.tags
            if w.recover and w.link.reachable and tags is not None and now >= w.recover_after:
                if tags.state in (S.Stopped, S.Idle):
                    try:
                        await self._bring_up(w)
                    except CellCommandRefused as exc:
                        # A restarted cell may refuse Reset until an operator acknowledges what the
                        # crash left (an interrupted part): the supervisor never acknowledges for them.
                        if str(exc) != w.waiting_for:
                            log.warning("line %s: %s (tried again every %g s)", self.config.name, exc, RETRY_S)
                            w.events.append(f"waiting: {exc}")
                        w.waiting_for = str(exc)
                        w.recover_after = now + RETRY_S
                        continue
                    w.events.append("started again")
                    log.info("line %s: cell %s back in Execute", self.config.name, w.spec.name)
                w.recover = False
                w.waiting_for = None

    def _parts_done(self) -> bool:
        return self.options.parts is not None and self._output_count() >= self.options.parts

    def _output_count(self) -> int:
        tags = self.watches[self.cells.output].link.tags
        return tags.processed if tags is not None else 0

    # -- the line's state and its own PackML unit ----------------------------------------------------------
    def line_state(self) -> PackMLState:
        states = [w.link.tags.state for w in self.watches.values() if w.link.reachable and w.link.tags is not None]
        if not states:
            return S.Stopped
        return min(states, key=_PRECEDENCE.index)

    def _track_state(self) -> None:
        now = time.monotonic()
        self._state_s[self._state.value] = self._state_s.get(self._state.value, 0.0) + now - self._state_since
        self._state_since = now
        state = self.line_state()
        if state != self._state:
            log.info("line %s: %s -> %s", self.config.name, self._state.name, state.name)
            self._state = state
            self.notifier.status(f"{state.name} ({state.value})")

    def unit_tags(self) -> Any:
        from cell.lifecycle import UnitMode
        from cell.plant.packtags import STATE_SLOTS, UnitTags

        out = self.watches[self.cells.output].link.tags
        reach = [w.link.tags for w in self.watches.values() if w.link.tags is not None]
        production = UnitMode.Production.value
        cumulative = [[0] * STATE_SLOTS for _ in range(4)]
        current = [[0] * STATE_SLOTS for _ in range(4)]
        for number, seconds in self._state_s.items():
            cumulative[production][number] = int(seconds)
        current[production][self._state.value] = int(time.monotonic() - self._state_since)
        total = int(sum(self._state_s.values()))
        speeds = [t.design_speed for t in reach if t.design_speed > 0]
        return UnitTags(
            station=self.config.name, state=self._state.value, state_name=self._state.name, mode=production,
            mach_speed=min(speeds) if speeds else 0.0, cur_mach_speed=out.cur_mach_speed if out else 0.0,
            blocked=any(t.blocked for t in reach), starved=any(t.starved for t in reach),
            processed=out.processed if out else 0, processed_acc=out.processed if out else 0,
            defective=out.defective if out else 0, defective_acc=out.defective if out else 0,
            stop_reason=None, acc_time_s=total, state_current_s=tuple(map(tuple, current)),
            state_cumulative_s=tuple(map(tuple, cumulative)), mode_current_s=(0, total, 0, 0),
            mode_cumulative_s=(0, total, 0, 0), design_speed=min(speeds) if speeds else 0.0)

    def _start_unit(self, token_path: Path) -> None:
        from cell.plant.opcua import PackMLServer

        self.opcua_endpoint = self.options.opcua or f"opc.tcp://127.0.0.1:{free_loopback_port()}"
        self._unit = PackMLServer(self.opcua_endpoint, _LineSpeed(self.config.name),  # type: ignore[arg-type]
                                  self.ask, token_path)   # (the two members of a tracker it uses)
        self._unit.start(self.unit_tags())

    def _push_unit(self) -> None:
        if self._unit is not None:
            self._unit.push(self.unit_tags())

    # -- the Backend the control API serves (HTTP and OPC UA threads) --------------------------------------
    def status(self) -> dict[str, Any]:
        cells = {}
        units = {}
        for name, w in self.watches.items():
            tags = w.link.tags
            cells[name] = {
                "stations": list(w.spec.stations), "endpoint": w.link.endpoint, "reachable": w.link.reachable,
                "error": w.link.last_error or None, "lost": w.link.lost, "restarts": w.restarts,
                "pid": w.process.pid if w.process is not None else None, "spawned": w.process is not None,
                "held_by": w.held_by, "waiting_for": w.waiting_for, "causes": sorted(w.causes()), "next": w.spec.next,
                "tags": tags.to_json() if tags is not None else None, "events": w.events[-10:]}
            if tags is not None:
                units[name] = UnitTimes.from_tags(tags.state_cumulative_s, tags.processed, tags.defective,
                                                  tags.design_speed)
        state = self.line_state()
        return {"line": self.config.name, "state": state.name, "state_number": state.value,
                "running": self.running, "stopped_by": self.stopped_by, "pid": os.getpid(), "url": self.url,
                "opcua": self.opcua_endpoint, "start_order": list(self.cells.start_order),
                "output": self.cells.output, "processed": self._output_count(), "cells": cells,
                "oee": line_oee(units, self.cells.output), "started_wall": self.started_wall}

    def alarms(self) -> dict[str, Any]:
        return {"active": [{"cell": n, "causes": sorted(w.causes())} for n, w in self.watches.items()
                           if w.causes() - {"held"}], "history": []}

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        if kind != "command":
            raise CommandRefused(kind, None, COMMANDS, f"the line supervisor takes commands only, not {kind}")
        command = str(args.get("command", "")).lower()
        if command not in COMMANDS:
            raise CommandRefused(command, None, COMMANDS, f"unknown command {command!r} (commands: "
                                                          f"{', '.join(COMMANDS)})")
        loop = self._loop
        if loop is None:
            raise CommandRefused(command, None, (), "the line supervisor is still starting")
        log.info("line %s: %s from %s", self.config.name, command, origin)
        if command == "start":
            coro: Any = self.start_line()
        elif command == "stop":
            coro = self.stop_line(f"stop from {origin}")
        else:
            coro = self.fan_out(command)
        future = asyncio.run_coroutine_threadsafe(coro, loop)
        try:
            replies = future.result(self.options.command_timeout_s * max(1, len(self.watches)))
        except CellCommandRefused as exc:
            raise CommandRefused(command, self.line_state(), (), str(exc)) from None
        state = self.line_state()
        return {"command": command, "state": state.name, "state_number": state.value, "entered": state.name,
                "cells": replies if isinstance(replies, dict) else None}

    def camera_jpeg(self, camera: str) -> bytes | None:
        return None        # the cells' daemons serve their own cameras; the supervisor has none

    def reload_check(self, station: str | None = None) -> dict[str, Any]:
        return {"checked": False, "reason": "the line supervisor has no reload: restart it"}


class _LineSpeed:
    """What `PackMLServer` asks of a tracker: the unit's name and the speed setpoint."""

    def __init__(self, name: str) -> None:
        self.station_name = name
        self._lock = threading.Lock()
        self.mach_speed = 0.0

    def set_mach_speed(self, value: float) -> None:
        if not value >= 0:
            raise ValueError(f"MachSpeed {value}: a speed is a number >= 0")
        with self._lock:
            self.mach_speed = value


def _endpoint_password(data_dir: Path, spec: CellSpec) -> str | None:
    """The operator password of a cell elsewhere: ``<data dir>/<cell>/opcua.password`` when present."""
    path = data_dir / spec.name / "opcua.password"
    try:
        return path.read_text().strip() or None
    except OSError:
        return None
