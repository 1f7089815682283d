"""The station process of a scenario: what one run of ``cell daemon`` holds, built in this process on
the scenario's simulated clock.

A `StationProcess` is built the way the daemon starts (`cell.daemon.runner`): part records on the
scenario's database, the daemon's state line in it, the station (world, devices, trees), the
controller that runs it under the PackML lifecycle, the devices connected, interrupted parts of an
earlier run reported as alarms, and the Stop-then-exit sequence of SIGTERM. It then ends one of two
ways: `exit()` is the daemon's orderly exit after its shutdown sequence (trees halted, devices closed,
open parts marked interrupted, a clean exit noted), `kill()` is ``kill -9`` (nothing is halted,
closed or saved). A process built with ``carry=`` the previous one is the restart: new records
connection, trees, blackboard and controller; the same world and devices, as the hardware stays
where it was while the program restarts.

Without a lifecycle (``lifecycle = false``) the station is ticked as ``cell run`` ticks it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

from cell.alarms import Alarm, Event
from cell.clock import SimClock
from cell.lifecycle import PackMLState, StateChange
from cell.records import PartRecords
from cell.run.job_end import JobEnd
from cell.run.session import RecordingRequest, RunSession, RunSettings
from cell.station.config import StationConfig
from cell.station.runtime import Station, StationOptions
from cell.tree.registry import NodeRegistry
from cell.tree.status import RUNNING, TickResult
from cell.tree.tree import Tree
from devices.base import Device
from devices.factory import BuildContext, World

S = PackMLState


class ScenarioProcess(Protocol):
    """What the runner, the signals and the invariants use of a station process (`StationProcess`) or
    of a line's stations run together (`cell.scenario.line_process.LineProcess`)."""

    clock: SimClock
    alive: bool
    tree_result: TickResult
    shutdown: Any
    # The honest end of the job (`cell.run.job_end`): ``world.finished`` reads its `done`.
    job_end: JobEnd

    @property
    def world(self) -> World | None: ...

    @property
    def hook_world(self) -> Any: ...

    @property
    def devices(self) -> dict[str, Device]: ...

    @property
    def records(self) -> Any: ...

    def trees(self) -> list[Tree]: ...

    def summary(self) -> dict[str, Any]: ...

    def state(self) -> PackMLState | None: ...

    def state_name(self) -> str | None: ...

    def active_node(self) -> str: ...

    def active_alarms(self) -> list[Alarm]: ...

    def tick(self) -> None: ...

    def command(self, name: str, origin: str) -> dict[str, Any]: ...

    def acknowledge(self, code: str | None, origin: str) -> int: ...

    def exit_code(self) -> int | None: ...

    def exit(self) -> list[str]: ...

    def kill(self) -> None: ...

    def close(self) -> None: ...


class Forces:
    """Inputs a scenario forces (a stuck sensor): written again after every step of the world."""

    def __init__(self) -> None:
        self.values: dict[tuple[str, str], bool] = {}

    def apply(self, devices: dict[str, Device]) -> None:
        for (role, signal), value in self.values.items():
            devices[role].sim_set_input(signal, value)  # type: ignore[attr-defined]


class ForcingWorld(World):
    """The station's world as the station steps it: the real world, then the forced inputs. Everything
    else (hooks, summary, invariants) is the real world's."""

    def __init__(self, world: World, forces: Forces, devices: dict[str, Device]) -> None:
        self.world = world
        self.forces = forces
        self.devices = devices

    def device(self, ctx: BuildContext) -> Device:
        return self.world.device(ctx)

    def step(self, now: float) -> None:
        self.world.step(now)
        if self.forces.values:
            self.forces.apply(self.devices)

    def summary(self) -> dict[str, Any]:
        return self.world.summary()

    # The hooks `World` declares, answered by the real world (the defaults would hide its own).
    def finished(self) -> bool | None:
        return self.world.finished()

    def ready(self) -> None:
        self.world.ready()

    def score_records(self, records: list[Any]) -> dict[str, Any]:
        return self.world.score_records(records)

    def check(self) -> list[str] | None:
        return self.world.check()

    def sim_invariants(self) -> Mapping[str, Callable[[], str | None]]:
        return self.world.sim_invariants()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.world, name)


@dataclass
class Observers:
    """What the runner watches in every process: subscribed before anything is raised or logged."""

    on_event: Callable[[Event], None]
    on_alarm: Callable[[Alarm], None]
    on_state: Callable[[StateChange], None]
    on_tick: Callable[[Station], None] | None = None


@dataclass
class ProcessSpec:
    """What every start of the station process uses."""

    config: StationConfig
    registry: NodeRegistry
    clock: SimClock
    db_path: Path
    options: StationOptions
    lifecycle: bool
    forces: Forces
    run_info: dict[str, Any] = field(default_factory=dict)
    record_path: Path | None = None        # rerun recording (segments PATH-0001.rrd, ...)


class StationProcess:
    def __init__(self, spec: ProcessSpec, observers: Observers, *, carry: StationProcess | None = None) -> None:
        from cell.daemon.controller import StationController
        from cell.daemon.recovery import StatePersistence
        from cell.daemon.shutdown import ShutdownSequence

        self.spec = spec
        self.clock = spec.clock
        self.alive = True
        self.tree_result: TickResult = RUNNING
        config = spec.config
        # The run's records and recording, as every run keeps them (`cell.run.session`); the daemon's
        # way of reporting an earlier run's parts (its state line) is used below.
        self.session = RunSession(RunSettings(
            sim=True, db=spec.db_path, run_info=lambda _key: spec.run_info, report_recovered=False,
            recording=RecordingRequest(record=spec.record_path) if spec.record_path is not None else None))
        self.records: PartRecords | None = self.session.open_records(config.name, config, spec.clock)
        self.persistence = StatePersistence(self.records) if spec.lifecycle else None
        self.controller: StationController | None = None
        self.shutdown: ShutdownSequence | None = None
        self.recorder: Any = None
        options = replace(spec.options, clock=spec.clock, records=self.records)
        self.station = station = Station(config, spec.registry, options)
        self.job_end = JobEnd(lambda: self.station.world, lambda: self.session.watches, spec.clock.now)
        station.events.subscribe(observers.on_event)
        try:
            self._build(observers, carry)
        except BaseException:
            if carry is None:
                close_devices(station.devices)
            self._release()
            raise

    def _build(self, observers: Observers, carry: StationProcess | None) -> None:
        from cell.daemon.acting_trees import read_acting_trees
        from cell.daemon.alarm_policy import read_alarm_policy
        from cell.daemon.controller import StationController
        from cell.daemon.recovery import report_interrupted
        from cell.daemon.settings import read_daemon_settings
        from cell.daemon.shutdown import ShutdownSequence
        from cell.tree.document import load_document

        spec, station, config = self.spec, self.station, self.spec.config
        if carry is None:
            station.build()
            assert station.world is not None
            station.world = ForcingWorld(station.world, spec.forces, station.devices)
        else:
            station.build(restart_of=carry.station)
        if spec.lifecycle:
            policy = read_alarm_policy(config)
            acting = read_acting_trees(config, load_document(config.tree_path))
            self.controller = StationController(station, acting_ids=acting, policy=policy, sim_hooks=True)
        station.alarms.subscribe(observers.on_alarm)
        station.connect()
        # Under the lifecycle acting trees tick too: the main tree's end is seen by its root's status.
        self.session.add_station(config.name, station, tick_results=not spec.lifecycle)
        self.recorder = self.session.recorders.get(config.name)
        if observers.on_tick is not None:
            station.tick_listeners.append(observers.on_tick)
        if self.controller is not None:
            assert self.persistence is not None
            controller, persistence = self.controller, self.persistence
            controller.guard_tick_listeners()
            controller.lifecycle.subscribe(lambda change: persistence.save(change.new.name))
            if self.recorder is not None:
                recorder = self.recorder
                controller.lifecycle.subscribe(
                    lambda change: recorder.record_state(change.new.name, change.new.value, change.command))
            controller.lifecycle.subscribe(observers.on_state)
            persistence.save(S.Stopped.name)
            assert self.records is not None
            report_interrupted(self.records, persistence.previous, station.alarms,
                               controller.policy.codes["interrupted_part"])
            settings = read_daemon_settings(config)
            self.shutdown = ShutdownSequence(controller.requests, stop_timeout_s=settings.stop_timeout_s,
                                             abort_timeout_s=settings.abort_timeout_s)

    # -- what the runner reads ---------------------------------------------------------------------------
    @property
    def world(self) -> World | None:
        return self.station.world

    @property
    def devices(self) -> dict[str, Device]:
        return self.station.devices

    @property
    def hook_world(self) -> Any:
        """The world whose ``sim_*`` hooks events call (the real one, not the forcing wrapper)."""
        return self.station.context.services.world

    def trees(self) -> list[Tree]:
        return list(self.station.trees.values())

    def summary(self) -> dict[str, Any]:
        """The world's truth and the station services' counts (`Station.summary`)."""
        return dict(self.station.summary())

    def state(self) -> PackMLState | None:
        return self.controller.lifecycle.state if self.controller is not None and self.alive else None

    def state_name(self) -> str | None:
        state = self.state()
        return state.name if state is not None else None

    def active_node(self) -> str:
        station = self.station
        tree = station.tree
        if self.controller is not None:
            state = self.controller.lifecycle.state
            tree = station.tree if state is S.Execute else self.controller.acting.get(state)
        chain = tree.active_path() if tree is not None and self.alive else []
        return chain[-1].path if chain else ""

    def active_alarms(self) -> list[Alarm]:
        return self.station.alarms.active()

    # -- what the runner does ----------------------------------------------------------------------------
    def tick(self) -> None:
        if self.controller is not None:
            self.controller.tick()
        else:
            self.tree_result = self.station.tick()
        self.job_end.update()

    def command(self, name: str, origin: str) -> dict[str, Any]:
        assert self.controller is not None
        return self.controller.command(name, origin)

    def acknowledge(self, code: str | None, origin: str) -> int:
        alarms = [a for a in self.station.alarms.active() if code is None or a.code == code]
        if self.controller is None:
            return sum(self.station.alarms.acknowledge(a.id) for a in alarms)
        return sum(self.controller.acknowledge(a.id, origin)["acknowledged"] for a in alarms)

    def exit_code(self) -> int | None:
        """After a tick: the exit code once the daemon's shutdown sequence says the process exits."""
        if self.shutdown is None or self.controller is None:
            return None
        return self.shutdown.check(self.controller.lifecycle.state, self.clock.now())

    def exit(self) -> list[str]:
        """The daemon's orderly exit; returns the parts it left unfinished."""
        state = self.state_name() or S.Stopped.name
        self.alive = False
        self.station.close()
        open_parts: list[str] = []
        if self.records is not None:
            open_parts = [p.id for p in self.records.interrupt_open()]
            if self.persistence is not None:
                self.persistence.save(state, clean_exit=True, open_parts=open_parts)
        self._release()
        return open_parts

    def kill(self) -> None:
        """kill -9: nothing halted or closed; only this process's own handles go (the OS closes them)."""
        self.alive = False
        self._release()

    def close(self) -> None:
        """The end of the scenario, whatever happened: a running process's trees are halted and its
        devices closed; a killed one's devices (which outlive it, as hardware does) are closed too."""
        if self.alive:
            self.alive = False
            try:
                self.station.close()
            finally:
                self._release()
        else:
            close_devices(self.devices)

    def _release(self) -> None:
        self.session.close_recorders()
        self.recorder = None
        self.session.close_records()
        self.records = None


def close_devices(devices: dict[str, Device]) -> None:
    """Close every device once (aliases are one device): the end of the scenario, whatever happened."""
    seen: set[int] = set()
    for device in devices.values():
        if id(device) not in seen:
            seen.add(id(device))
            # Closing is best effort at the end of a run: the run's result stands whatever a close says.
            with contextlib.suppress(Exception):
                device.close()
