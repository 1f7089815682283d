"""A line's stations as one scenario process: several stations ticking together on one clock and one
simulated world (`cell.station.line`), as ``cell run LINE --sim`` runs them.

By default a line runs without the PackML lifecycle, as ``cell run`` runs it; with ``lifecycle =
true`` each station has its own state machine, controller and tree, and commands and signals are
fanned out to every station (`cell.daemon.line_controller`); a line has no kill and restart yet.
Everything else works across the stations: devices are named
``STATION.ROLE`` (``scara.io``, ``ur5.robot``), so signals read ``ur5.robot.digital_out0`` and hooks
name ``device = "scara.io"``; alarms come from every station, their source prefixed with the
station's key; each station keeps its own part records (their counts add up).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from cell.alarms import Alarm, Event
from cell.clock import SimClock
from cell.daemon.line_controller import LineController, LineShutdown
from cell.errors import CellError
from cell.lifecycle import PackMLState
from cell.records import PartRecord
from cell.run.session import RecordingRequest, RunSession, RunSettings
from cell.scenario.process import Observers, close_devices
from cell.station.line import Line, LineConfig, LineOptions
from cell.tree.registry import NodeRegistry
from cell.tree.status import RUNNING, TickResult
from cell.tree.tree import Tree
from devices.base import Device
from devices.factory import World


class LineProcess:
    def __init__(self, config: LineConfig, registry: NodeRegistry, clock: SimClock, db_dir: Path,
                 observers: Observers, *, seed: int | None, sim_overrides: dict[str, Any],
                 blackboard: dict[str, dict[str, Any]], record_path: Path | None = None,
                 lifecycle: bool = False) -> None:
        self.clock = clock
        self.alive = True
        self.tree_result: TickResult = RUNNING
        self.controller = None
        self.shutdown: LineShutdown | None = None
        self.lifecycle: LineController | None = None
        # Records per station (db_dir/KEY.sqlite), recordings PATH-KEY, cycle watches: the run's session.
        self.session = session = RunSession(RunSettings(
            sim=True, seed=seed, db=lambda key, _config: db_dir / f"{key}.sqlite",
            run_info=lambda key: {"line": config.name, "station": key}, report_recovered=False,
            recording=RecordingRequest(record=record_path) if record_path is not None else None))
        self.line = line = Line(config, registry, LineOptions(sim=True, seed=seed, sim_overrides=sim_overrides,
                                                              records=session.records_for, blackboard=blackboard))
        line.clock = clock    # the scenario's clock: events and checks run on it
        session.attach(line)
        assert session.end is not None
        self.job_end = session.end
        try:
            line.build()
            for key, station in line.stations.items():
                station.events.subscribe(_events_of(key, observers))
                station.alarms.subscribe(_alarms_of(key, observers))
            line.connect()
            session.start(tick_results=not lifecycle)
            if lifecycle:
                self.lifecycle = LineController(line.stations, session.records, observers.on_state, clock.now,
                                                sim_hooks=True)
                self.shutdown = self.lifecycle.shutdown
        except BaseException:
            self._close_all()
            raise
        self.devices: dict[str, Device] = {f"{key}.{role}": device for key, station in line.stations.items()
                                           for role, device in station.devices.items()}

    # -- what the runner reads ---------------------------------------------------------------------------
    @property
    def world(self) -> World | None:
        return self.line.world

    @property
    def hook_world(self) -> Any:
        return self.line.world

    @property
    def records(self) -> LineProcess:
        """Stands in for one station's `PartRecords` where the runner reads records: `parts()`."""
        return self

    def parts(self) -> list[PartRecord]:
        found = [p for records in self.session.records.values() for p in records.parts()]
        return sorted(found, key=lambda p: (p.started_station, p.id))

    def summary(self) -> dict[str, Any]:
        """The world's truth, the stations' counts added up, and each station's own (`Line.summary`)."""
        return self.line.summary()

    def trees(self) -> list[Tree]:
        return [tree for station in self.line.stations.values() for tree in station.trees.values()]

    def state(self) -> PackMLState | None:
        return self.lifecycle.state() if self.lifecycle is not None and self.alive else None

    def state_name(self) -> str | None:
        return self.lifecycle.state_name() if self.lifecycle is not None and self.alive else None

    def active_node(self) -> str:
        busy = []
        for key, station in self.line.stations.items():
            tree = station.tree
            if self.lifecycle is not None:
                tree = next(self.lifecycle.tree_of(one) for one in self.lifecycle.stations if one.key == key)
            chain = tree.active_path() if tree is not None and self.alive else []
            if chain:
                busy.append(f"{key}: {chain[-1].path}")
        return "; ".join(busy)

    def active_alarms(self) -> list[Alarm]:
        return [_alarm_of(alarm, key) for key, station in self.line.stations.items()
                for alarm in station.alarms.active()]

    # -- what the runner does ----------------------------------------------------------------------------
    def tick(self) -> None:
        if self.lifecycle is not None:
            # The shared world advances once, then each station's controller ticks its state's tree.
            if self.line.world is not None:
                self.line.world.step(self.clock.now())
            self.line.ticks += 1
            self.lifecycle.tick()
            self.job_end.update()
            return
        results = self.line.tick()
        self.job_end.update()
        ended = [result for result in results.values() if result is not RUNNING]
        if ended:
            self.tree_result = ended[0]

    def command(self, name: str, origin: str) -> dict[str, Any]:
        if self.lifecycle is None:
            raise CellError("a line runs without the PackML lifecycle here: no commands (lifecycle = true)")
        return self.lifecycle.command(name, origin)

    def acknowledge(self, code: str | None, origin: str) -> int:
        if self.lifecycle is not None:
            return self.lifecycle.acknowledge(code, origin)
        count = 0
        for station in self.line.stations.values():
            for alarm in station.alarms.active():
                if code is None or alarm.code == code:
                    count += station.alarms.acknowledge(alarm.id)
        return count

    def exit_code(self) -> int | None:
        return self.lifecycle.exit_code() if self.lifecycle is not None else None

    def exit(self) -> list[str]:
        """Every station's orderly exit (lifecycle = true); returns the parts they left unfinished."""
        if self.lifecycle is None:
            raise CellError("a line runs without the lifecycle here: it does not exit on a signal")
        self.alive = False
        try:
            return self.lifecycle.exit()
        finally:
            self._close_all()

    def kill(self) -> None:
        raise CellError("a line runs without the daemon: no kill and restart")

    def close(self) -> None:
        """The end of the scenario: trees halted, devices closed, recordings and records closed."""
        self.alive = False
        self._close_all()

    def _close_all(self) -> None:
        try:
            self.line.close()
        finally:
            for station in self.line.stations.values():
                close_devices(station.devices)
            self.session.close_recorders()
            self.session.close_records()


def _events_of(key: str, observers: Observers) -> Callable[[Event], None]:
    return lambda event: observers.on_event(Event(event.time, f"{key}/{event.source}", event.message, event.kind))


def _alarms_of(key: str, observers: Observers) -> Callable[[Alarm], None]:
    return lambda alarm: observers.on_alarm(_alarm_of(alarm, key))


def _alarm_of(alarm: Alarm, key: str) -> Alarm:
    """The alarm as the line reports it: its source prefixed with the station's key."""
    return replace(alarm, source=f"{key}.{alarm.source}")
