"""A station run under the PackML lifecycle: which tree runs when, and what moves the station.

Everything here runs on the tick thread. One call of `tick()`:

1. apply the requests other threads queued (operator commands, acknowledgements, test hooks);
2. apply a validated new version of the station's files if the station rests (Stopped, Idle, Held,
   Aborted);
3. poll every device's health: a new standing fault becomes an alarm with the device, reason and time;
4. tick the tree of the current state: the main tree in Execute, the state's own tree in an acting
   state (``[lifecycle]``), none elsewhere (the simulated world still advances). A tree that finishes
   ends its state (SC); the main tree's SUCCESS is Execute's SC (-> Completing), its FAILURE an alarm;
5. react to the alarms raised during the tick: the most severe moving class (abort > stop > hold)
   whose command the current state allows is applied; info alarms only show.

Leaving a state halts the tree that ran in it (every running skill's ``terminate`` runs: the robot
stops; a held part stays held, skills never release the vacuum on a halt), then the new state's tree
starts. An acting state without a tree completes at once, except that Holding, Suspending and Stopping
complete only once every robot has come to rest (`cell.daemon.coming_to_rest`). Commands that bring the
station back toward production (Clear, Reset, Start, Unhold, Unsuspend) are refused while a cause is
still present: a device still reports a fault, a robot halted mid-move has not come to rest yet, or an
interrupted part has not been acknowledged. Once accepted they acknowledge and clear the alarms (every
cause is gone), so a fault that returns is a new alarm. A
refusal for a lost link also starts a reconnect of that device (`cell.daemon.reconnect`).

A skill that raises never ends the daemon: the station turns the errors it knows into alarms, and this
controller turns any other exception into an ``exception`` alarm too.
"""

from __future__ import annotations

import logging
import re
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cell.alarms import Alarm, Event
from cell.daemon.alarm_policy import REACTIONS, AlarmPolicy
from cell.daemon.coming_to_rest import RestGate
from cell.daemon.consequences import built_on, depth, root_of
from cell.daemon.debugger import FORCEABLE, TreeDebugger
from cell.daemon.health import DeviceHealth, HealthChange
from cell.daemon.logs import station_log
from cell.daemon.oee import NOT_STARTED, ProductionFigures
from cell.daemon.reconnect import LINK_CODES, Reconnector
from cell.daemon.requests import Answers, BadRequest, NotFound, Request, RequestQueue
from cell.daemon.tree_view import tree_live, tree_shape
from cell.daemon.unit_modes import ModeCommands
from cell.errors import CellError
from cell.lifecycle import (
    ACTING_STATES,
    SC_STATES,
    Command,
    CommandRefused,
    PackMLState,
    StateChange,
    StationLifecycle,
    UnitMode,
)
from cell.station.runtime import Station
from cell.tree.status import FAILURE, SKIPPED, SUCCESS, TickResult
from cell.tree.tree import Tree
from devices.interfaces import DigitalIO, Robot

if TYPE_CHECKING:
    from cell.daemon.reload import ReloadWatcher, StationVersion

S = PackMLState

# Where a validated new version of the station's files may replace the running one: nothing runs there.
RESTING_STATES = frozenset({S.Stopped, S.Idle, S.Held, S.Aborted})
# Commands that bring the station back toward production: refused while a cause is still present.
RESUMING_COMMANDS = frozenset({Command.Clear, Command.Reset, Command.Start, Command.Unhold, Command.Unsuspend})
MOVING_CLASSES = frozenset({"abort", "stop", "hold"})
SNAPSHOT_EVERY_S = 0.1
# A snapshot whose only change is its clocks is published (a new version) at most this often.
UNCHANGED_REFRESH_S = 1.0
_CLOCK_KEYS = frozenset({"station_time", "tick", "published_monotonic", "version"})
# Station events logged (and shown on the page) by default; skills' "info" events only with --verbose.
_LOGGED_KINDS = frozenset({"state", "command", "reload", "part", "warning", "device"})


class StationController:
    """One station under the lifecycle. Build it on the thread that will tick it."""

    def __init__(self, station: Station, *, acting_ids: dict[PackMLState, str], policy: AlarmPolicy,
                 sim_hooks: bool = False, connect_timeout_s: float = 10.0, modes: ModeCommands | None = None,
                 production: ProductionFigures | None = None, log_name: str | None = None) -> None:
        """`log_name`: the station's name before each of its log lines (a line daemon's stations share
        one log)."""
        self.station = station
        self.log = station_log(log_name)
        self.policy = policy
        self.modes = modes or ModeCommands()
        self.production = production
        self._stop_reason = NOT_STARTED
        self.sim_hooks = sim_hooks
        self.lifecycle = StationLifecycle(station.clock)
        self.requests = RequestQueue()
        self.health = DeviceHealth(station.devices)
        self.built_on = built_on(station.config.devices)
        self.rest = RestGate(self.health.motion_causes, station.clock.now)
        self.reconnector = Reconnector(station.devices, connect_timeout_s)
        self._io = _digital_io(station)
        self._robots = _robots(station)
        self.debugger = TreeDebugger(station.events, stop_robots=self._stop_moving_robots,
                                     note_part=self._note_part)
        self.acting: dict[PackMLState, Tree] = {state: station.build_tree(tree_id)
                                                for state, tree_id in acting_ids.items()}
        self.reload: ReloadWatcher | None = None
        self._alarm_lock = threading.Lock()
        self._pending: list[Alarm] = []
        self._answers = Answers()
        self._this_tick: list[Alarm] = []
        self._last_warning: Event | None = None
        self._reported_errors: set[str] = set()
        self._events: deque[dict[str, Any]] = deque(maxlen=50)
        self._snapshot_lock = threading.Lock()
        self._snapshot: dict[str, Any] = {}
        self._dirty = True
        self._fresh_state = False
        self._next_snapshot = 0.0
        self._version = 0
        self._versioned_at = 0.0
        # More of the status taken at the same tick boundary as the rest (the daemon's alarm lists,
        # counters, OEE): each returns a dict merged into the snapshot, on the tick thread.
        self.snapshot_parts: list[Callable[[], dict[str, Any]]] = []
        station.alarms.subscribe(self._on_alarm)
        station.events.subscribe(self._on_event)
        self.lifecycle.subscribe(self._on_state_change)
        self._publish(force=True)

    # -- one tick ---------------------------------------------------------------------------------------
    def tick(self) -> None:
        with self._alarm_lock:
            self._this_tick.clear()
        self._last_warning = None
        try:
            for request in self.requests.drain():
                self._apply(request)
            self._apply_new_version()
            for role, outcome in self.reconnector.drain():
                self._log(role, outcome, "device")
            # Causes before consequences: the robot's alarm exists when the gripper's (built on it) is raised.
            for change in sorted(self.health.poll(), key=lambda c: depth(c.role, self.built_on)):
                self._on_health(change)
            self._tick_state()
            self._react()
            self._drain_journal()
            self._publish()
        finally:
            # Answered once the snapshot of this tick is out: a client that reads the status after the
            # answer to its command sees what the command did (never the state before it).
            self._answer_requests()

    def _answer_requests(self) -> None:
        self._answers.send()

    def guard_tick_listeners(self) -> None:
        """Wrap the station's tick listeners (the recorder) so one that raises is an alarm, not a halt."""
        self.station.tick_listeners[:] = [self._guarded(listener) for listener in self.station.tick_listeners]

    # -- commands -------------------------------------------------------------------------------------------
    def command(self, name: str, origin: str) -> dict[str, Any]:
        """Apply an operator command; `CommandRefused` with the reason and the allowed commands."""
        life = self.lifecycle
        try:
            cmd = Command.parse(name)
            allowed = self.allowed_commands()
            if cmd in life.allowed_commands() and cmd not in allowed:
                raise CommandRefused(cmd.name, life.state, [c.name for c in allowed],
                                     f"{cmd.name} is not allowed in {life.mode.name} mode (allowed there: "
                                     f"{', '.join(c.name for c in Command if self.modes.allows(life.mode, c))})")
            if cmd in RESUMING_COMMANDS and cmd in allowed:
                causes = self.causes()
                if causes:
                    reconnecting = self._reconnect_lost_links()
                    hint = (f"; reconnecting {', '.join(reconnecting)}: give {cmd.name} again once the fault "
                            "is gone" if reconnecting else "")
                    raise CommandRefused(cmd.name, life.state, [c.name for c in allowed],
                                         f"{cmd.name} is refused while a cause is still present: "
                                         + "; ".join(causes) + hint)
            change = life.command(cmd, cause=origin)
        except CommandRefused as refusal:
            self._log("daemon", f"command {name!r} from {origin} refused: {refusal.reason}", "command")
            raise
        if cmd in RESUMING_COMMANDS:
            # No cause is left (checked above): the alarms are dealt with. Clearing them also means a fault
            # that comes back is a new alarm with its own reaction, not a duplicate of a standing one.
            acknowledged = self.station.alarms.acknowledge()
            cleared = self.station.alarms.clear()
            if cleared:
                self._log("daemon", f"{cmd.name}: {cleared} alarm(s) cleared ({acknowledged} acknowledged now)",
                          "command")
        self._complete_treeless()
        self._dirty = True
        return {"command": cmd.name, "entered": change.new.name, "state": life.state.name,
                "state_number": life.state_number, "allowed": [c.name for c in self.allowed_commands()]}

    @property
    def io_roles(self) -> list[str]:
        """The roles of the station's digital I/O devices (each device once)."""
        return [role for role, _ in self._io]

    def allowed_commands(self) -> tuple[Command, ...]:
        """The commands the state allows that the unit mode allows too (`cell.daemon.unit_modes`)."""
        life = self.lifecycle
        return tuple(c for c in life.allowed_commands() if self.modes.allows(life.mode, c))

    def set_mode(self, name: str, origin: str) -> dict[str, Any]:
        """Change the PackML unit mode (only where nothing runs: Stopped, Idle, Aborted)."""
        mode = next((m for m in UnitMode if m.name.lower() == name.strip().lower()), None)
        if mode is None:
            raise BadRequest(f"unknown unit mode {name!r} (modes: {', '.join(m.name for m in UnitMode)})")
        old = self.lifecycle.mode
        self._account()
        try:                           # PackML changes mode only at rest (lifecycle.set_mode)
            self.lifecycle.set_mode(mode)
        except CommandRefused as refusal:
            self._log("daemon", f"mode {mode.name} from {origin} refused: {refusal.reason}", "command")
            raise
        if mode is not old:
            self._log("daemon", f"unit mode {old.name} -> {mode.name} by {origin}", "command")
        self._dirty = True
        return {"mode": mode.name, "mode_number": mode.value, "state": self.lifecycle.state.name,
                "allowed": [c.name for c in self.allowed_commands()]}

    def debug(self, args: dict[str, Any], origin: str) -> dict[str, Any]:
        """The engineer's debugger (`cell.daemon.debugger`): breakpoint, step, continue, force."""
        if not (self.sim_hooks or self.lifecycle.mode is UnitMode.Maintenance):
            raise CommandRefused("debug", self.lifecycle.state, [c.name for c in self.allowed_commands()],
                                 "breakpoints need Maintenance mode (or a daemon started with --sim): the "
                                 f"unit mode is {self.lifecycle.mode.name}")
        action = str(args.get("action", ""))
        debugger = self.debugger
        if action in ("break", "force"):
            path = str(args.get("node", ""))
            # The main tree only: an acting state's tree (Aborting, Stopping, Holding) is never paused.
            known = {n.path for n in self.station.tree.nodes} if self.station.tree is not None else set()
            if path not in known:
                raise NotFound(f"no node {path!r} in the main tree (breakpoints and forced results work on the "
                               "tree that runs in Execute)")
            if action == "break":
                on = args.get("on", True)
                if not isinstance(on, bool):
                    raise BadRequest('"on" is true or false')
                debugger.set_breakpoint(path, on)
                self._log("debugger", f"breakpoint {'set on' if on else 'removed from'} {path} by {origin}", "warning")
            else:
                if not self.sim_hooks:
                    raise NotFound("fault injection exists only in a daemon started with --sim")
                result = args.get("result")
                if result is not None and result not in FORCEABLE:
                    raise BadRequest('"result" is "SUCCESS", "FAILURE" or null (no longer forced)')
                debugger.force(path, result)
                self._log("debugger", f"{path}: next result forced to {result} by {origin}" if result else
                          f"{path}: no longer forced ({origin})", "warning")
        elif action == "step":
            if not debugger.paused:
                raise BadRequest("the tree is not paused: step works at a breakpoint")
            debugger.step()
        elif action == "continue":
            if not debugger.paused:
                raise BadRequest("the tree is not paused")
            debugger.resume()
            self._log("debugger", f"continued by {origin}", "warning")
        else:
            raise BadRequest('"action" is one of break, step, continue, force')
        self._dirty = True
        return debugger.to_json()

    def shelve(self, alarm_id: int, reason: str | None, origin: str) -> dict[str, Any]:
        """Shelve an active alarm with a reason (or unshelve it with reason None), ISA-18.2 16.3."""
        alarms = self.station.alarms
        try:
            if reason is None:
                alarm = alarms.unshelve(alarm_id)
                self._log("daemon", f"alarm #{alarm_id} unshelved by {origin}", "command")
            else:
                alarm = alarms.shelve(alarm_id, reason)
                self._log("daemon", f"alarm #{alarm_id} ({alarm.source}/{alarm.code}) shelved by {origin}: "
                          f"{alarm.shelved}", "command")
        except KeyError:
            raise NotFound(f"no active root alarm #{alarm_id} to {'un' if reason is None else ''}shelve") from None
        except ValueError as exc:
            raise BadRequest(str(exc)) from None
        self._dirty = True
        return {"id": alarm_id, "shelved": alarm.shelved}

    def tree_shapes(self) -> dict[str, Any]:
        """Every tree of the station, drawn by the page (`cell.daemon.tree_view`)."""
        trees = {tree.tree_id: tree for tree in [self.station.tree, *self.acting.values()] if tree is not None}
        return {"trees": {tree_id: tree_shape(tree) for tree_id, tree in trees.items()},
                "main": self.station.tree.tree_id if self.station.tree is not None else None}

    def production_figures(self, parts: list[tuple[float, bool]]) -> dict[str, Any] | None:
        """OEE and the rest (`cell.daemon.oee`), from any thread."""
        if self.production is None:
            return None
        life = self.lifecycle
        return self.production.figures(self.station.clock.now(), life.state is S.Execute,
                                       life.mode is UnitMode.Production, self._stop_reason, parts)

    def _account(self) -> None:
        if self.production is not None:
            life = self.lifecycle
            self.production.account(self.station.clock.now(), life.state is S.Execute,
                                    life.mode is UnitMode.Production, self._stop_reason)

    def _stop_reason_of(self, change: StateChange) -> str:
        """What a departure from Execute is charged to: the alarm's device and code, or the command."""
        match = re.match(r"alarm #(\d+)", change.cause or "")
        if match:
            alarm = next((a for a in self.station.alarms.all() if a.id == int(match.group(1))), None)
            if alarm is not None:
                return f"{alarm.source}: {alarm.code}"
        if change.command == "SC":
            return "completed"
        return f"{change.command} by {change.cause}" if change.cause else change.command

    def _stop_moving_robots(self) -> list[str]:
        stopped = []
        for role, robot in self._robots:
            try:
                if robot.state().moving:
                    robot.stop()
                    stopped.append(role)
            except Exception as exc:
                self._report_unexpected(f"stopping {role} at a breakpoint", exc)
        return stopped

    def _note_part(self, step: str, data: dict[str, Any]) -> None:
        """A step on the part in progress in the part records (an injected fault, named as such)."""
        records = self.station.context.services.records
        if records is None:
            return
        try:
            for part in records.parts(run_id=records.run_id, status="in_progress")[-1:]:
                records.step(part.id, step, data=data)
        except Exception as exc:
            self._report_unexpected("noting an injected fault in the part records", exc)

    def _reconnect_lost_links(self) -> list[str]:
        """Start a reconnect for every device whose standing fault is a lost link (cell.daemon.reconnect)."""
        return [role for role, fault in sorted(self.health.standing.items())
                if fault.code in LINK_CODES and self.reconnector.start(role)]

    def causes(self) -> list[str]:
        """Why the station cannot go back toward production now (empty: nothing in the way)."""
        standing = self.health.standing
        # One cause, one line: a device faulted only because the device it is built on is, is not listed.
        causes = [f"{fault.device}: {fault.reason} ({fault.code})" for role, fault in standing.items()
                  if root_of(role, self.built_on, standing) is None]
        if self.lifecycle.state not in SC_STATES:
            # Nothing runs here, so a robot that moves still brakes from a halt (or is jogged): a move
            # commanded now would be refused, so the station is not ready to resume yet.
            causes += self.health.motion_causes()
        for alarm in self.station.alarms.active():
            if alarm.data.get("needs_ack") and not alarm.acknowledged:
                causes.append(f"alarm #{alarm.id} must be acknowledged first ({alarm.reason})")
        return causes

    def acknowledge(self, alarm_id: int | None, origin: str) -> dict[str, Any]:
        """Acknowledge one active alarm (or all); an acknowledged info alarm leaves the active list."""
        alarms = self.station.alarms
        active = alarms.active()
        target = next((a for a in active if a.id == alarm_id), None)
        if alarm_id is not None and target is None:
            raise NotFound(f"no active alarm #{alarm_id} (active: "
                           f"{', '.join(f'#{a.id}' for a in active) or 'none'})")
        if target is not None and target.caused_by is not None:
            raise BadRequest(f"alarm #{alarm_id} follows from alarm #{target.caused_by}: acknowledge "
                             f"#{target.caused_by} (its consequences go with it)")
        count = alarms.acknowledge(alarm_id)
        for alarm in active:
            if (alarm_id is None or alarm.id == alarm_id) and alarm.alarm_class == "info" and not alarm.caused_by:
                alarms.deactivate(alarm)   # nothing to reset for an info alarm once someone has seen it
        what = f"alarm #{alarm_id}" if alarm_id is not None else "all alarms"
        self._log("daemon", f"{what} acknowledged by {origin} ({count} changed)", "command")
        self._dirty = True
        return {"acknowledged": count}

    def sim_hook(self, device: str, hook: str, args: list[Any], origin: str) -> dict[str, Any]:
        """Call a simulator's test-only ``sim_*`` method (``--sim`` only): inject a fault, drive an input."""
        if not self.sim_hooks:
            raise NotFound("sim hooks exist only in a daemon started with --sim")
        if not hook.replace("_", "").isalnum():
            raise BadRequest(f"hook {hook!r}: a hook is a word such as protective_stop")
        target: Any = self.station.world if device == "world" else self.station.devices.get(device)
        if target is None:
            raise NotFound(f"no device '{device}' (devices: {', '.join(self.station.devices)}, world)")
        name = hook if hook.startswith("sim_") else f"sim_{hook}"
        method = getattr(target, name, None)
        if not callable(method):
            hooks = sorted(n for n in dir(target) if n.startswith("sim_") and callable(getattr(target, n)))
            raise NotFound(f"{device} has no hook {name} (hooks: {', '.join(hooks) or 'none'})")
        if not all(isinstance(a, str | int | float | bool) for a in args):
            raise BadRequest("hook arguments are plain JSON values (strings, numbers, booleans)")
        try:
            result = method(*args)
        except (TypeError, ValueError, KeyError, RuntimeError) as exc:
            raise BadRequest(f"{device}.{name}: {exc}") from None
        self._log("daemon", f"test hook {device}.{name}({', '.join(map(repr, args))}) by {origin}", "command")
        return {"device": device, "hook": name, "result": result if isinstance(result, str | int | float | bool)
                or result is None else str(result)}

    # -- what other threads read -----------------------------------------------------------------------------
    def add_snapshot_part(self, part: Callable[[], dict[str, Any]]) -> None:
        """Take `part` (a dict merged into the snapshot, made on the tick thread) with every snapshot from
        now on; a snapshot with it is published at once."""
        self.snapshot_parts.append(part)
        self._publish(force=True)

    def snapshot(self) -> dict[str, Any]:
        """The tick thread's latest view (state, tree, devices, events and `snapshot_parts`), all taken at
        one tick boundary, safe to read from any thread. Its ``version`` grows with every change."""
        with self._snapshot_lock:
            return dict(self._snapshot)

    def cause_present(self, alarm: Alarm) -> bool:
        """True while the cause of `alarm` stands (its device still reports that fault, or it needs an ack)."""
        if alarm.data.get("needs_ack"):
            return not alarm.acknowledged
        fault = self.health.standing.get(alarm.source)
        return fault is not None and fault.code == alarm.code

    # -- the pieces of a tick ------------------------------------------------------------------------------
    def _apply(self, request: Request) -> None:
        try:
            if request.kind == "command":
                result = self.command(str(request.args.get("command", "")), request.origin)
            elif request.kind == "ack":
                result = self.acknowledge(request.args.get("id"), request.origin)
            elif request.kind == "mode":
                result = self.set_mode(str(request.args.get("mode", "")), request.origin)
            elif request.kind == "debug":
                result = self.debug(dict(request.args), request.origin)
            elif request.kind == "shelve":
                result = self.shelve(int(request.args["id"]), request.args.get("reason"), request.origin)
            elif request.kind == "tree":
                result = self.tree_shapes()
            elif request.kind == "sim_hook":
                result = self.sim_hook(str(request.args.get("device", "")), str(request.args.get("hook", "")),
                                       list(request.args.get("args", [])), request.origin)
            else:
                raise BadRequest(f"unknown request {request.kind!r}")
        except Exception as exc:
            if not isinstance(exc, CellError):
                self._report_unexpected(f"request {request.kind}", exc)
            self._answers.hold(request, error=exc)
            return
        self._answers.hold(request, result)

    def _apply_new_version(self) -> None:
        if self.reload is None or self.lifecycle.state not in RESTING_STATES:
            return
        version = self.reload.take_pending()
        if version is not None:
            self.install(version)

    def install(self, version: StationVersion) -> None:
        """Run `version` of the station's files from now on (the station rests: nothing runs)."""
        station = self.station
        old_trees = list(station.trees.values())
        old_initial = dict(station.config.blackboard)
        carried = dict(station.tree.blackboard.values) if station.tree is not None else {}
        # The run goes on (storage slot, counters on the blackboard): keep the root blackboard, except
        # what the new [blackboard] table changed on purpose.
        for key, value in version.config.blackboard.items():
            if key not in old_initial or old_initial[key] != value:
                carried.pop(key, None)
        for key, value in carried.items():
            version.main.blackboard.set(key, value)
        station.config = version.config
        station.context = version.context
        station.tree = version.main
        station.trees = version.trees
        station.pollers[:] = version.pollers   # the station's services' polls (the version shares them)
        self.acting = version.acting
        self.policy = version.policy
        for tree in old_trees:
            self._halt(tree)
            try:
                tree.shutdown()
            except Exception as exc:
                self._report_unexpected(f"shutting down the old tree {tree.tree_id}", exc)
        assert self.reload is not None
        self.reload.applied(version, self.lifecycle.state.name)
        self._dirty = True

    def _on_health(self, change: HealthChange) -> None:
        if change.fault is not None:
            fault = change.fault
            self.station.alarms.raise_alarm(change.role, fault.reason, code=fault.code, alarm_class="abort",
                                            detected_by="health poll")
        elif change.previous is not None:
            self._log(change.role, f"fault gone: {change.previous.reason} ({change.previous.code})", "device")
        self._dirty = True

    def _tree_for(self, state: PackMLState) -> Tree | None:
        if state is S.Execute:
            return self.station.tree
        return self.acting.get(state)

    def _tick_state(self) -> None:
        state = self.lifecycle.state
        if self.rest.waits_in(state):
            self._tick_world()   # the state's work is done: only the world moves (the arm brakes)
            self._check_rest()
            return
        tree = self._tree_for(state)
        debugged = tree is not None and tree is self.station.tree
        if tree is None or (debugged and self.debugger.holds()):
            self._tick_world()   # at a breakpoint the tree waits; the world (and the recording) go on
            return
        if debugged:
            self.debugger.attach(tree)
        result = self._tick_tree(tree)
        if debugged:
            self.debugger.after_tick()
        if result is SKIPPED and state is not S.Execute:
            result = SUCCESS   # an acting tree that skips itself has nothing to do: the state is complete
        if result is SUCCESS or result is FAILURE:
            self._finished(state, tree, result)

    def _tick_world(self) -> None:
        """A tick with no tree: the world (simulated devices) still advances and observers still see it."""
        station = self.station
        try:
            station.step_world()
        except Exception as exc:
            self._report_unexpected("stepping the simulated world", exc)
            station.alarms.raise_alarm("world", f"the simulated world raised {type(exc).__name__}: {exc}",
                                       code="exception", alarm_class="abort")
        station.tick_count += 1
        for listener in station.tick_listeners:
            listener(station)

    def _tick_tree(self, tree: Tree) -> TickResult:
        station = self.station
        try:
            return station.tick(tree)
        except Exception as exc:  # what Station.tick does not turn into an alarm itself
            self._report_unexpected(f"ticking {tree.tree_id}", exc)
            station.alarms.raise_alarm(tree.tree_id, f"{type(exc).__name__}: {exc}", code="exception",
                                       alarm_class="abort")
            self._halt(tree)
            return FAILURE

    def _finished(self, state: PackMLState, tree: Tree, result: TickResult) -> None:
        if result is FAILURE and not self._moving_alarm_this_tick():
            # No alarm explains the failure yet: the failure itself is one.
            what = "the main tree" if state is S.Execute else f"the {state.name} tree"
            reason = f"{what} '{tree.tree_id}' failed"
            warning = self._last_warning
            if warning is not None:
                reason += f": {warning.source}: {warning.message}"
            self.station.alarms.raise_alarm(tree.tree_id, reason, code="tree_failure",
                                            alarm_class=self.policy.codes["tree_failure"])
        if state is S.Execute:
            if result is SUCCESS:
                self._complete("the main tree succeeded")
            return
        if result is FAILURE:
            self._react()   # the failure's alarm moves the station if this state allows it ...
        if self.lifecycle.state is state:
            self._complete(f"the {state.name} tree ended with {'SUCCESS' if result is SUCCESS else 'FAILURE'}")

    def _complete(self, cause: str) -> None:
        if self.rest.may_complete(self.lifecycle.state, cause):
            self.lifecycle.state_complete(cause=cause)
            self._complete_treeless()

    def _complete_treeless(self) -> None:
        for _ in range(len(PackMLState)):
            state = self.lifecycle.state
            if state not in ACTING_STATES or state in self.acting:
                return
            cause = f"{state.name} has no tree"
            if not self.rest.may_complete(state, cause):
                return
            self.lifecycle.state_complete(cause=cause)

    def _check_rest(self) -> None:
        cause, overdue = self.rest.check()
        if cause is not None:
            self.lifecycle.state_complete(cause=cause)
            self._complete_treeless()
        elif overdue is not None:
            # Abort-class: this tick's reaction (`_react`) aborts the station.
            self.station.alarms.raise_alarm("daemon", f"not at rest: {overdue}", code="timeout", alarm_class="abort")

    def _moving_alarm_this_tick(self) -> bool:
        with self._alarm_lock:
            return any(a.alarm_class in MOVING_CLASSES for a in self._this_tick)

    def _react(self) -> None:
        with self._alarm_lock:
            pending, self._pending = self._pending, []
        # A consequential alarm never moves the station on its own: its cause does (ISA-18.2 16.6).
        moving = [a for a in pending if a.alarm_class in MOVING_CLASSES and a.active and a.caused_by is None]
        if not moving:
            return
        allowed = self.lifecycle.allowed_commands()
        for alarm_class, command in REACTIONS:
            alarm = next((a for a in moving if a.alarm_class == alarm_class), None)
            if alarm is not None and command in allowed:
                self.station.alarms.mark_first_out(alarm)   # PackML StopReason: what stopped the station
                self.lifecycle.command(command, cause=f"alarm #{alarm.id} {alarm.source}: {alarm.reason}")
                self._complete_treeless()
                return

    def _drain_journal(self) -> None:
        # Every blackboard write is journalled for the recorder, which drains it in its tick listener;
        # without one the journal would grow all shift.
        tree = self.station.tree
        journal = tree.blackboard.journal if tree is not None else None
        if journal:
            journal.clear()

    def _halt(self, tree: Tree) -> None:
        try:
            tree.halt()
        except Exception as exc:
            self._report_unexpected(f"halting {tree.tree_id}", exc)
            self.station.alarms.raise_alarm(tree.tree_id, f"halting failed: {type(exc).__name__}: {exc}",
                                            code="halt_failed", alarm_class="abort")

    # -- listeners ------------------------------------------------------------------------------------------
    def _on_state_change(self, change: StateChange) -> None:
        if self.production is not None:
            self.production.account(change.time, change.old is S.Execute,
                                    self.lifecycle.mode is UnitMode.Production, self._stop_reason)
        if change.old is S.Execute:
            self._stop_reason = self._stop_reason_of(change)
        self.debugger.release(f"{change.old.name} -> {change.new.name}")
        cause = f"; {change.cause}" if change.cause else ""
        self._log("lifecycle", f"{change.old.name} -> {change.new.name} ({change.command}{cause})", "state")
        # The tree of the state left is halted before the new state's tree first ticks (next in this tick).
        old_tree, new_tree = self._tree_for(change.old), self._tree_for(change.new)
        if old_tree is not None and old_tree is not new_tree:
            self._halt(old_tree)
        self._dirty = True
        self._fresh_state = True   # publish again after the new state's first tick (its active node)

    def _group(self, alarm: Alarm) -> None:
        """One cause, one alarm (`cell.daemon.consequences`): an alarm of a device built on one that has an
        active alarm of the same code follows from it, whichever of the two was raised first."""
        if alarm.caused_by is not None or alarm.source not in self.station.devices:
            return
        log_ = self.station.alarms
        roots = [a for a in log_.active() if a.caused_by is None and a is not alarm]
        chain = {role for role in self.station.devices if root_of(alarm.source, self.built_on, {role: 1})}
        # The same code: the device built on the other reports the other's fault as its own (the gripper
        # copies its I/O's code); a fault of its own (a dropped part) stays an alarm of its own.
        cause = next((a for a in roots if a.source in chain and a.code == alarm.code), None)
        if cause is not None:
            log_.attach(alarm, cause)
            return
        for other in roots:
            if other.code == alarm.code and root_of(other.source, self.built_on, {alarm.source: 1}) is not None:
                log_.attach(other, alarm)

    def _on_alarm(self, alarm: Alarm) -> None:
        self._group(alarm)
        acting_class = self.policy.class_of(alarm, self.station.devices)
        if acting_class != alarm.alarm_class:
            alarm.data["raised_as"] = alarm.alarm_class
            alarm.alarm_class = acting_class
        with self._alarm_lock:
            self._pending.append(alarm)
            self._this_tick.append(alarm)
        self.log.warning("alarm #%d [%s] %s: %s (%s) at t=%.3f", alarm.id, alarm.alarm_class, alarm.source,
                    alarm.reason, alarm.code, alarm.time)
        self._remember({"time": alarm.time, "kind": "alarm", "source": alarm.source,
                        "message": f"#{alarm.id} [{alarm.alarm_class}] {alarm.reason}"})
        self._dirty = True

    def _on_event(self, event: Event) -> None:
        if event.kind == "warning":
            self._last_warning = event
        if event.kind == "alarm":
            return  # the alarm itself is logged once, with its id and class, by _on_alarm
        level = logging.INFO if event.kind in _LOGGED_KINDS else logging.DEBUG
        self.log.log(level, "%s %s: %s", event.kind, event.source, event.message)
        if level == logging.INFO:
            self._remember({"time": event.time, "kind": event.kind, "source": event.source,
                            "message": event.message})

    def _log(self, source: str, message: str, kind: str) -> None:
        self.station.events.log(source, message, kind)

    def _remember(self, entry: dict[str, Any]) -> None:
        self._events.append(entry)

    def _guarded(self, listener: Callable[[Station], None]) -> Callable[[Station], None]:
        def guarded(station: Station) -> None:
            try:
                listener(station)
            except Exception as exc:
                name = getattr(listener, "__qualname__", repr(listener))
                self._report_unexpected(f"tick listener {name}", exc)
                station.alarms.raise_alarm("daemon", f"tick listener {name} raised {type(exc).__name__}: {exc}",
                                           code="observer_error", alarm_class="info")
        return guarded

    def _report_unexpected(self, what: str, exc: BaseException) -> None:
        """Log an unexpected exception with its traceback, once per distinct message (no log floods)."""
        key = f"{what}: {type(exc).__name__}: {exc}"
        if key in self._reported_errors:
            return
        if len(self._reported_errors) < 1000:
            self._reported_errors.add(key)
        self.log.error("%s raised %s: %s\n%s", what, type(exc).__name__, exc,
                  "".join(traceback.format_exception(exc)).rstrip())

    def _io_values(self) -> dict[str, dict[str, bool]]:
        """Every digital signal of every I/O device: what the operator page's I/O panel shows."""
        values: dict[str, dict[str, bool]] = {}
        for role, io in self._io:
            try:
                values[role] = {signal: bool(io.read(signal)) for signal in io.signals()}
            except Exception as exc:  # an adapter whose link is down may refuse reads: show nothing
                self._report_unexpected(f"reading the signals of {role}", exc)
        return values

    def _robot_states(self) -> dict[str, Any]:
        """Each robot's own words for its condition and its tool pose: the page's robot panel."""
        states: dict[str, Any] = {}
        for role, robot in self._robots:
            try:
                state = robot.state()
                pose = robot.tcp_pose()
                states[role] = {"mode": state.mode, "safety": state.safety, "moving": state.moving,
                                "program_running": state.program_running,
                                "tcp": [round(float(v), 4) for v in pose.as_list()]}
            except Exception as exc:   # a robot whose link is down: its fault says why
                self._report_unexpected(f"reading the state of {role}", exc)
                states[role] = None
        return states

    def _world_summary(self) -> dict[str, Any] | None:
        """The simulated world's ground truth (where every part is), for simulated runs only."""
        if self.station.world is None:
            return None
        try:
            return dict(self.station.summary())
        except Exception as exc:
            self._report_unexpected("the world summary", exc)
            return None

    # -- the snapshot other threads read ----------------------------------------------------------------------
    def _publish(self, *, force: bool = False) -> None:
        now = time.monotonic()
        if not (force or self._dirty or now >= self._next_snapshot):
            return
        changed = force or self._dirty
        self._dirty, self._fresh_state = self._fresh_state, False
        self._next_snapshot = now + SNAPSHOT_EVERY_S
        life = self.lifecycle
        state = life.state
        status = {"state": state.name, "state_number": state.value, "mode": life.mode.name,
                  "mode_number": life.mode.value, "acting": life.acting, "since": life.entered_at,
                  "allowed": [c.name for c in self.allowed_commands()],
                  "mode_commands": self.modes.to_json(),
                  "history": [change.as_dict() for change in life.history()[-20:]]}
        tree = self._tree_for(state)
        active = tree.active_path() if tree is not None else []
        snapshot = {
            **status,
            "tree": {"running": tree.tree_id if tree is not None else None,
                     "main": self.station.tree.tree_id if self.station.tree is not None else None,
                     "acting": {s.name: t.tree_id for s, t in self.acting.items()},
                     "active": active[-1].path if active else None,
                     "active_nodes": [node.name for node in active],
                     "live": tree_live(tree) if tree is not None else None},
            "debugger": {**self.debugger.to_json(),
                         "available": self.sim_hooks or life.mode is UnitMode.Maintenance,
                         "injection": self.sim_hooks},
            "robots": self._robot_states(),
            "devices": self.health.to_json(),
            "io": self._io_values(),
            "causes": self.causes(),
            "station_time": round(self.station.clock.now(), 6),
            "tick": self.station.tick_count,
            "published_monotonic": now,
            "events": list(self._events),
            "world": self._world_summary(),
        }
        for part in self.snapshot_parts:
            try:
                snapshot.update(part())
            except Exception as exc:   # a status part that fails must not stop the tick
                self._report_unexpected("a part of the status", exc)
        previous = self._snapshot
        if not changed and now - self._versioned_at < UNCHANGED_REFRESH_S and \
                _without_clocks(snapshot) == _without_clocks(previous):
            return   # only the clocks moved: readers keep the version they have (built once per change)
        self._version += 1
        self._versioned_at = now
        snapshot["version"] = self._version
        with self._snapshot_lock:
            self._snapshot = snapshot


def _without_clocks(snapshot: dict[str, Any]) -> dict[str, Any]:
    return {key: value for key, value in snapshot.items() if key not in _CLOCK_KEYS}


def _robots(station: Station) -> list[tuple[str, Robot]]:
    found: list[tuple[str, Robot]] = []
    seen: set[int] = set()
    for role, device in station.devices.items():
        if id(device) not in seen and isinstance(device, Robot):
            seen.add(id(device))
            found.append((role, device))
    return found


def _digital_io(station: Station) -> list[tuple[str, DigitalIO]]:
    """The station's digital I/O devices, each once (aliases such as io = "robot" are the same device)."""
    found: list[tuple[str, DigitalIO]] = []
    seen: set[int] = set()
    for role, device in station.devices.items():
        if id(device) not in seen and isinstance(device, DigitalIO):
            seen.add(id(device))
            found.append((role, device))
    return found

