"""A station at run time: its devices (real or simulated), its tree, the clock, and one tick.

`Station.build` does everything that can fail before anything moves: read the config, build the
world (``--sim``) and the devices, load and check the tree against the devices, run every skill's
``setup()``. `tick` is one station tick: the simulated world advances to the clock's time, then the
tree is ticked once. The daemon, ``cell run`` and the scenario runner all drive a station through
this class, so they see the same behaviour.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cell.alarms import AlarmLog, EventLog
from cell.clock import SimClock, WallClock
from cell.errors import SourceError, SourceErrors
from cell.services import Services
from cell.station.config import StationConfig, load_station_config
from cell.station.devices import build_devices, build_world
from cell.station.services import start_services
from cell.station.tables import check_tables, raise_problems
from cell.station.trees import build_station_tree
from cell.telemetry import Telemetry
from cell.tree.document import load_document
from cell.tree.node import NodeError, TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.status import FAILURE, RUNNING, TickResult
from cell.tree.tree import Tree
from devices.base import Device, DeviceFault
from devices.factory import World

if TYPE_CHECKING:
    from cell.line.handoff import Handoff
    from cell.records import PartRecords
    from cell.station.line import LineInfo

log = logging.getLogger("cell.station")


@dataclass
class StationOptions:
    sim: bool = False
    seed: int | None = None
    clock: SimClock | WallClock | None = None
    sim_overrides: dict[str, Any] = field(default_factory=dict)   # extra [sim] parameters (--parts N, ...)
    records: PartRecords | None = None          # the run's part database (`Services.records`)
    line: LineInfo | None = None                # the line this station is one of several in (`Services.line`)
    handoff: Handoff | None = None              # its cell's part handoff (`Services.handoff`, `cell.line.handoff`)
    substitutions: dict[str, Any] = field(default_factory=dict)   # pattern -> node type or TestNodeConfig
    blackboard: dict[str, Any] = field(default_factory=dict)      # initial values on top of the station's
    # A simulated world shared with other stations (a line, `cell.station.line`): with `sim`, the
    # station builds its devices on it instead of on its own [sim] world, and does not step it.
    world: World | None = None


class Station:
    """One station, built and ready to tick."""

    def __init__(self, config: StationConfig, registry: NodeRegistry, options: StationOptions) -> None:
        self.config = config
        self.registry = registry
        self.options = options
        step = 1.0 / config.tick_hz
        self.clock = options.clock or (SimClock(step) if options.sim else WallClock(step))
        self.alarms = AlarmLog(self.clock.now)
        self.events = EventLog(self.clock.now)
        self.telemetry = Telemetry()
        # Called after every tick with the station (the recorder, scenario invariants, the daemon's status).
        self.tick_listeners: list[Callable[[Station], None]] = []
        # Called with the station time at the start of every tick, after the world advanced and before
        # the tree, also on ticks without a tree (the daemon's): services that must keep answering
        # whatever the tree does (a collision zone's arbiter). A station service adds itself here
        # through `Services.pollers` (`cell.station.services`).
        self.pollers: list[Callable[[float], None]] = []
        self.world: World | None = None
        self.devices: dict[str, Device] = {}
        self.trees: dict[str, Tree] = {}
        self.tree: Tree | None = None
        self.last_result: TickResult | None = None
        self.tick_count = 0
        self.context = TreeContext(clock=self.clock, devices=self.devices, services=self._services(None))

    # -- building -------------------------------------------------------------------------------------
    def _services(self, world: World | None) -> Services:
        """The one place a station's `Services` are made: its own logs, what the run hands it, its world."""
        return Services(station=self.config, alarms=self.alarms, events=self.events, telemetry=self.telemetry,
                        records=self.options.records, world=world, line=self.options.line,
                        handoff=self.options.handoff, pollers=self.pollers)

    @classmethod
    def open(cls, name_or_path: str | Path, *, registry: NodeRegistry | None = None,
             options: StationOptions | None = None) -> Station:
        registry = registry or NodeRegistry.default()
        config = load_station_config(name_or_path, registry)
        station = cls(config, registry, options or StationOptions())
        station.build()
        return station

    def build(self, *, on: Station | None = None, restart_of: Station | None = None) -> None:
        """Build the world, the devices, the services and the main tree. With `on` (the daemon's
        reload): a new version of the station's files on `on`'s running world and devices, sharing
        its services (alarms, records, the plugged-in ones such as the zone arbiter) and so their
        pollers, which the version carries to its install; nothing is connected or started here.
        With `restart_of` (a scenario's restarted process): this station's own services on the world
        and devices `restart_of` left running."""
        if on is not None:
            self.world = on.world
            self.devices = on.devices
            # The plugged-in services are shared, not made again (a zone arbiter keeps its handshake state
            # and the robot's guard): their polls must go on, or the new version's zone is never polled.
            self.pollers[:] = on.pollers
            services = replace(on.context.services, station=self.config, pollers=self.pollers,
                               plugins=dict(on.context.services.plugins))
            self.context = TreeContext(clock=self.clock, devices=self.devices, services=services)
            self.tree = self.build_tree(None)
            return
        if restart_of is not None:
            self.world = restart_of.world
            self.devices.update(restart_of.devices)
            self.context = TreeContext(clock=self.clock, devices=self.devices,
                                       services=self._services(restart_of.context.services.world))
            self.tree = self.build_tree(None)
            return
        if self.options.sim:
            self.world = self.options.world or build_world(self.config, self.clock, seed=self.options.seed,
                                                           overrides=self.options.sim_overrides)
            self.context = TreeContext(clock=self.clock, devices=self.devices, services=self._services(self.world))
        self.devices.update(build_devices(self.config, self.clock, world=self.world))
        start_services(self.context)   # plugged-in services (a collision zone's arbiter): cell.station.services
        self.tree = self.build_tree(None)

    def build_tree(self, tree_id: str | None) -> Tree:
        """The main tree (or another <BehaviorTree> of the station's file, sharing the root blackboard)."""
        key = tree_id or ""
        if key in self.trees:
            return self.trees[key]
        doc = load_document(self.config.tree_path)
        if not self.trees:
            # Every table the trees' skills declare is parsed once, before any skill's setup reads one.
            raise_problems(check_tables(self.config.tables, doc, self.registry))
        shared = self.tree.blackboard if self.tree is not None else None
        tree = build_station_tree(self.config, self.registry, self.context, initial=self.options.blackboard,
                                  device_roles={role: type(dev) for role, dev in self.devices.items()},
                                  substitutions=self.options.substitutions, tree_id=tree_id, root_scope=shared,
                                  doc=doc)
        try:
            tree.setup()
        except NodeError as exc:
            node = exc.node
            where = (node.source, node.line) if node is not None else (str(self.config.tree_path), None)
            raise SourceErrors([SourceError(where[0], where[1], exc.message)]) from None
        self.trees[key] = tree
        return tree

    def connect(self, timeout_s: float = 10.0) -> None:
        """Connect every device (each bounded by `timeout_s`); the first failure is raised."""
        seen: set[int] = set()
        for role, device in self.devices.items():
            if id(device) in seen:
                continue
            seen.add(id(device))
            try:
                device.connect(timeout_s)
            except DeviceFault:
                raise
            except Exception as exc:
                raise DeviceFault(role, f"connect failed: {type(exc).__name__}: {exc}", code="connect") from exc

    def close(self) -> None:
        for tree in self.trees.values():
            try:
                tree.halt()
            except Exception as exc:  # a halt that fails must not keep devices open
                log.error("halting %s failed: %s", tree.tree_id, exc)
        seen: set[int] = set()
        for device in self.devices.values():
            if id(device) in seen:
                continue
            seen.add(id(device))
            try:
                device.close()
            except Exception as exc:
                log.error("closing %s failed: %s", getattr(device, "name", device), exc)

    # -- running --------------------------------------------------------------------------------------
    def step_world(self) -> None:
        now = self.clock.now()
        if self.world is not None and self.world is not self.options.world:
            self.world.step(now)  # a shared world is stepped once per tick by its owner
        for poll in self.pollers:
            poll(now)

    def tick(self, tree: Tree | None = None) -> TickResult:
        """One station tick: the world advances to now, then the tree ticks once. A skill that raises is
        turned into an alarm and the tree is halted (the station never dies of one)."""
        tree = tree or self.tree
        assert tree is not None
        self.step_world()
        try:
            result = tree.tick()
        except Exception as exc:
            # NodeError (a skill raised), DeviceFault, a script error, or anything else: an alarm and a
            # halted tree, never a dead station.
            self._tick_error(tree, exc)
            result = FAILURE
        self.tick_count += 1
        self.last_result = result
        for listener in self.tick_listeners:
            listener(self)
        return result

    def _tick_error(self, tree: Tree, exc: Exception) -> None:
        source = exc.node.path if isinstance(exc, NodeError) and exc.node is not None else "tree"
        self.alarms.raise_alarm(source, str(exc), code="exception", alarm_class="abort")
        self.events.log(source, f"tick raised: {exc}", "alarm")
        try:
            tree.halt()
        except Exception as halt_exc:
            self.alarms.raise_alarm("tree", f"halting after an error failed: {halt_exc}", code="halt_failed")

    def advance(self) -> None:
        self.clock.advance()

    def run(self, *, until: Callable[[Station], bool] | None = None, max_ticks: int | None = None,
            max_sim_s: float | None = None, on_tick: Callable[[Station], None] | None = None) -> TickResult:
        """Tick until the tree stops RUNNING, `until(station)` is true, or a limit is reached."""
        results: list[TickResult] = [RUNNING]

        def tick() -> bool:
            results[0] = self.tick()
            if on_tick is not None:
                on_tick(self)
            return results[0] is not RUNNING

        run_ticks(self.clock, tick, until=(lambda: until(self)) if until is not None else None,
                  max_ticks=max_ticks, max_sim_s=max_sim_s)
        return results[0]

    def summary(self) -> Mapping[str, Any]:
        """The world's truth, plus what station services count (a service with ``run_summary()``)."""
        summary: dict[str, Any] = dict(self.world.summary()) if self.world is not None else {}
        for service in self.context.services.counters():
            summary.update(service.run_summary())
        return summary


def run_ticks(clock: SimClock | WallClock, tick: Callable[[], bool], *, until: Callable[[], bool] | None = None,
              max_ticks: int | None = None, max_sim_s: float | None = None) -> None:
    """The run loop of a station and of a line: `tick()` (True: a tree ended, stop), then `until()`, the
    tick and station-time limits, then the clock advances (a simulated clock jumps, the wall clock
    waits for the next tick's time)."""
    start = clock.now()
    ticks = 0
    while True:
        if tick():
            return
        ticks += 1
        if until is not None and until():
            return
        if max_ticks is not None and ticks >= max_ticks:
            return
        if max_sim_s is not None and clock.now() - start >= max_sim_s:
            return
        clock.advance()
