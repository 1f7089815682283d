"""A line's stations under the PackML lifecycle: each station its own state machine, controller and
tree (a `StationController` each, as ``cell daemon`` runs one station), line-level commands and signals
fanned out. ``cell daemon LINE`` (`cell.daemon.line_daemon`) and line scenarios with ``lifecycle =
true`` (`cell.scenario.line_process`) run a line through it.

The line's state is the state every station is in; while they differ (one still Holding, the other
Held) it is none of them, so ``state == Held`` holds once the whole line is Held. A command goes to
every station (refused if any station refuses it, with that station's reason), or to the one station
it names (the others run on); a signal starts every station's Stop-then-exit sequence, and the line
exits once every station would have. Each station has its own production figures (`cell.daemon.oee`)
and, under the daemon, its own reload watcher (`cell.daemon.reload`): a new version of one station's
files is installed when that station rests, whatever the others do.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cell.daemon.controller import RESUMING_COMMANDS, StationController
from cell.daemon.recovery import StatePersistence, close_at_exit, report_interrupted
from cell.daemon.requests import Answers, BadRequest, Request
from cell.daemon.shutdown import ShutdownSequence
from cell.lifecycle import Command, CommandRefused, PackMLState, StateChange
from cell.records import PartRecords
from cell.station.runtime import Station

S = PackMLState


@dataclass
class StationUnderLifecycle:
    key: str
    station: Station
    controller: StationController
    persistence: StatePersistence
    shutdown: ShutdownSequence


class LineShutdown:
    """The line's shutdown sequence as the runner sees it: a signal reaches every station."""

    def __init__(self, stations: list[StationUnderLifecycle]) -> None:
        self.stations = stations

    def request(self, cause: str) -> None:
        for one in self.stations:
            one.shutdown.request(cause)


class LineController:
    def __init__(self, stations: dict[str, Station], records: dict[str, PartRecords],
                 on_state: Callable[[StateChange], None], now: Callable[[], float], *,
                 sim_hooks: bool = False, wall_origin: float | None = None) -> None:
        """`sim_hooks`: the simulators' test hooks and fault injection are on (``--sim`` and line
        scenarios; as for one station, never on real devices). `wall_origin`: the epoch time of station
        time 0, for each station's shifts and OEE (the daemon's; None: no production figures)."""
        from cell.daemon.acting_trees import read_acting_trees
        from cell.daemon.alarm_policy import read_alarm_policy
        from cell.daemon.oee import ProductionFigures, read_production_plan
        from cell.daemon.settings import read_daemon_settings
        from cell.tree.document import load_document

        self.on_state = on_state
        self.now = now
        self.stations: list[StationUnderLifecycle] = []
        for key, station in stations.items():
            config = station.config
            production = (ProductionFigures(read_production_plan(config), wall_origin, now())
                          if wall_origin is not None else None)
            controller = StationController(station, acting_ids=read_acting_trees(config, load_document(
                config.tree_path)), policy=read_alarm_policy(config), sim_hooks=sim_hooks, production=production,
                log_name=key)
            persistence = StatePersistence(records[key])
            # when the daemon was last alive, every few seconds: after a kill -9 the next start says when it
            # died, not when its state last changed (as for one station: cell.daemon.runner)
            station.tick_listeners.append(persistence.heartbeat)
            settings = read_daemon_settings(config)
            shutdown = ShutdownSequence(controller.requests, stop_timeout_s=settings.stop_timeout_s,
                                        abort_timeout_s=settings.abort_timeout_s, log_name=key)
            self.stations.append(StationUnderLifecycle(key, station, controller, persistence, shutdown))
        self.shutdown = LineShutdown(self.stations)
        self._answers = Answers()
        self._state: PackMLState | None = S.Stopped
        for one in self.stations:
            one.controller.guard_tick_listeners()
            one.controller.lifecycle.subscribe(self._saver(one))
            one.controller.lifecycle.subscribe(self._on_station_state)
            one.persistence.save(S.Stopped.name)
            report_interrupted(records[one.key], one.persistence.previous, one.station.alarms,
                               one.controller.policy.codes["interrupted_part"])

    @staticmethod
    def _saver(one: StationUnderLifecycle) -> Callable[[StateChange], None]:
        return lambda change: one.persistence.save(change.new.name)

    def _on_station_state(self, change: StateChange) -> None:
        common = self.state()
        if common is not None and common is not self._state:
            old = self._state or change.old
            self._state = common
            self.on_state(StateChange(old, common, change.command, change.time, change.cause))

    # -- what the process reads -----------------------------------------------------------------------
    def state(self) -> PackMLState | None:
        states = {one.controller.lifecycle.state for one in self.stations}
        return states.pop() if len(states) == 1 else None

    def state_name(self) -> str | None:
        state = self.state()
        if state is not None:
            return state.name
        return ", ".join(f"{one.key} {one.controller.lifecycle.state.name}" for one in self.stations)

    def allowed_commands(self) -> list[str]:
        """The commands every station takes now (what a line-level command may be)."""
        per_station = [{c.name for c in one.controller.allowed_commands()} for one in self.stations]
        common = set.intersection(*per_station) if per_station else set()
        return [c.name for c in Command if c.name in common]

    def find(self, name: str) -> StationUnderLifecycle:
        """The station `name` names: its key in the line file, or its station name."""
        for one in self.stations:
            if name in (one.key, one.station.config.name):
                return one
        raise BadRequest(f"no station {name!r} in this line (stations: "
                         f"{', '.join(one.key for one in self.stations)})")

    def tree_of(self, one: StationUnderLifecycle) -> Any:
        state = one.controller.lifecycle.state
        return one.station.tree if state is S.Execute else one.controller.acting.get(state)

    # -- what the process does ------------------------------------------------------------------------
    def tick(self) -> None:
        for one in self.stations:
            one.controller.tick()

    def command(self, name: str, origin: str, station: str | None = None) -> dict[str, Any]:
        """Every station takes the command (or only `station`, the others run on); it is refused, naming
        the station, when one's state does not allow it (then no station is asked) or one refuses it (a
        cause still present there)."""
        cmd = Command.parse(name)
        if station is not None:
            one = self.find(station)
            try:
                answer = one.controller.command(name, origin)
            except CommandRefused as refusal:
                raise CommandRefused(cmd.name, refusal.state, refusal.allowed, f"{one.key}: {refusal.reason}"
                                     ) from None
            return {**answer, "station": one.key, "line_state": self.state_name()}
        for one in self.stations:
            life = one.controller.lifecycle
            allowed = life.allowed_commands()
            if cmd not in allowed:
                raise CommandRefused(cmd.name, self.state(), [c.name for c in allowed],
                                     f"{one.key}: {cmd.name} is not allowed in {life.state.name}")
            causes = one.controller.causes() if cmd in RESUMING_COMMANDS else []
            if causes:
                # Asked before any station moves: a line never resumes half of itself.
                raise CommandRefused(cmd.name, self.state(), [c.name for c in allowed],
                                     f"{one.key}: {cmd.name} is refused while a cause is still present: "
                                     + "; ".join(causes))
        answers: dict[str, Any] = {}
        for one in self.stations:
            try:
                answers[one.key] = one.controller.command(name, origin)
            except CommandRefused as refusal:
                raise CommandRefused(cmd.name, self.state(), refusal.allowed, f"{one.key}: {refusal.reason}"
                                     ) from None
        state = self.state()
        return {"command": cmd.name, "state": self.state_name(), "state_number": state.value if state else None,
                "stations": answers}

    def apply(self, request: Request) -> None:
        """A request the control API posted (on the tick thread, as a station's controller applies its own).
        Its answer waits for `answer_requests`, which the daemon calls once the snapshot showing it is out."""
        try:
            station = request.args.get("station")
            if station is not None and not isinstance(station, str):
                raise BadRequest("station is a station's name (a string)")
            if request.kind == "command":
                result: Any = self.command(str(request.args.get("command", "")), request.origin, station)
            elif request.kind == "ack":
                result = self.acknowledge_id(request.args.get("id"), request.origin, station)
            elif request.kind in ("sim_hook", "shelve"):
                if station is None:   # device roles and alarm numbers are a station's own
                    raise BadRequest(f'a line\'s {request.kind} request names its station: {{"station": NAME, ...}}')
                one = self.find(station)
                if request.kind == "shelve":
                    result = one.controller.shelve(int(request.args["id"]), request.args.get("reason"),
                                                   request.origin)
                else:
                    result = one.controller.sim_hook(str(request.args.get("device", "")),
                                                     str(request.args.get("hook", "")),
                                                     list(request.args.get("args", [])), request.origin)
                result = {**result, "station": one.key}
            else:
                raise BadRequest(f"a line does not take {request.kind!r} requests")
        except Exception as exc:
            self._answers.hold(request, error=exc)
            return
        self._answers.hold(request, result)

    def answer_requests(self) -> None:
        self._answers.send()

    def acknowledge_id(self, alarm_id: Any, origin: str, station: str | None = None) -> dict[str, Any]:
        """Acknowledge alarm `alarm_id` of any station (ids are per station: every match), or all (None);
        with `station`, of that station only."""
        count = 0
        for one in [self.find(station)] if station is not None else self.stations:
            if alarm_id is None:
                count += one.controller.acknowledge(None, origin)["acknowledged"]
            elif any(a.id == alarm_id for a in one.station.alarms.active()):
                count += one.controller.acknowledge(alarm_id, origin)["acknowledged"]
        return {"acknowledged": count}

    def acknowledge(self, code: str | None, origin: str) -> int:
        count = 0
        for one in self.stations:
            for alarm in one.station.alarms.active():
                if code is None or alarm.code == code:
                    count += one.controller.acknowledge(alarm.id, origin)["acknowledged"]
        return count

    def exit_code(self) -> int | None:
        codes = [one.shutdown.check(one.controller.lifecycle.state, self.now()) for one in self.stations]
        if any(code is None for code in codes):
            return None
        return max(code for code in codes if code is not None)

    def exit(self) -> list[str]:
        """Every station's orderly exit, as one station's (`close_at_exit`: each unfinished part
        interrupted with its last known place, a part in a gripper in that gripper); the parts left."""
        open_parts: list[str] = []
        for one in self.stations:
            state = one.controller.lifecycle.state.name
            left = close_at_exit(one.station, one.persistence.records, one.controller.reconnector)
            one.persistence.save(state, clean_exit=True, open_parts=left)
            open_parts.extend(left)
        return open_parts
