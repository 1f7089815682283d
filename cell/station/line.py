"""A line: several stations ticking together on one clock, in one process, on one simulated world.

A line file (``trees/NAME.toml`` with a ``[line]`` table instead of a ``[station]`` table) names its
stations and the digital I/O wiring between them::

    [line]
    description = "UR5 quality station between the SCARA's unloading section and the AMR"
    tick_hz = 50                              # every station ticks at the line's rate

    [line.stations]                           # key = station file (a name: next to this file, else
    ur5 = "qc_line"                           # in trees/; or a path relative to this file)
    scara = "line_scara"

    [line.wires]                              # input = { from = output, delay_s, jitter_s }
    "scara.in2" = { from = "ur5.digital_out0", delay_s = 0.02 }   # each input is wired once

    [sim]                                     # the simulated world all the stations share
    world = "zone_line"
    seed = 1

Each tick the shared world advances once (robots, parts, the wires' deliveries), then every station
ticks in the file's order: its pollers (a zone's arbiter), then its tree. With ``--sim`` the world is
a `LineWorld` from the ``cell.worlds`` entry points: it builds every station's devices (through
`station_world`) and runs the wires (`connect`), so a station's own ``[sim]`` table is not used. On
real devices the wires are copper; the line file still states them, so that what depends on both
ends (a collision zone's bits, its round trip against ``settle_s``) is checked before anything moves:
every station gets a ``line`` service (`LineInfo`) its skills check themselves against.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from cell.clock import SimClock, WallClock
from cell.errors import CellError, ConfigError
from cell.station.config import SimSpec, StationConfig, find_station, load_station_config
from cell.station.devices import build_sim_world
from cell.station.runtime import Station, StationOptions, run_ticks
from cell.tree.registry import NodeRegistry
from cell.tree.status import RUNNING, TickResult
from devices.factory import World, WorldContext
from devices.params import Params, TomlSource

if TYPE_CHECKING:
    from cell.line.handoff import Handoff
    from cell.records import PartRecords

log = logging.getLogger("cell.line")

LINE_TABLES = ("line", "sim", "recording", "cells")   # [cells]: cell.line.cells


@dataclass(frozen=True)
class WireSpec:
    """One wire of the line: `source`.`output` drives `dest`.`input` after `delay_s` (+ up to `jitter_s`)."""

    source: str
    output: str
    dest: str
    input: str
    delay_s: float = 0.0
    jitter_s: float = 0.0
    line: int | None = None


@dataclass
class LineConfig:
    name: str
    path: Path
    description: str
    tick_hz: float
    stations: dict[str, StationConfig]
    wires: list[WireSpec]
    sim: SimSpec
    params: Params
    source: TomlSource
    # A station file run as a cell of one (`station_cell`): no wires, no ``line`` service, and its
    # world is the station's own [sim] world, not a line world.
    single: bool = False
    # ``[line] output``: the station whose finished parts are the line's (its counters and OEE under
    # the daemon); None: the last station.
    output: str | None = None

    def wire_error(self, wire: WireSpec, message: str) -> ConfigError:
        return ConfigError(f"line.wires.{wire.dest}.{wire.input}: {message}", path=self.path, line=wire.line)


def is_line_file(path: str | Path) -> bool:
    """True when the TOML file at `path` is a line file (it has a ``[line]`` table)."""
    try:
        return "line" in TomlSource(path).data
    except ConfigError:
        return False


def find_line(name_or_path: str) -> Path | None:
    """The line file `name_or_path` names, or None when it names a station (or nothing)."""
    try:
        path = find_station(name_or_path)
    except CellError:
        return None
    return path if is_line_file(path) else None


def load_line_config(path: str | Path) -> LineConfig:
    source = TomlSource(path)
    top = source.params()
    for key in top.data:
        if key not in LINE_TABLES:
            raise top.error(key, f"unknown table in a line file (line tables: {', '.join(LINE_TABLES)}; a "
                                 "station's own tables belong in its station file)")
    line = top.table("line")
    path = Path(path)
    name = line.get_str("name", path.stem)
    description = line.get_str("description", "")
    tick_hz = line.get_float("tick_hz", 50.0, min=1.0, max=2000.0)
    table = line.table("stations")
    stations: dict[str, StationConfig] = {}
    for key in list(table.keys()):
        ref = table.get_str(key)
        if "." in key:
            raise table.error(key, "a station key names the station in wires as KEY.SIGNAL: no dots")
        if ref.endswith(".toml") or "/" in ref:
            target = str((path.parent / ref).resolve())
        else:
            # A bare name is the line's own station first (a copied line edits its copies), then trees/.
            sibling = path.parent / f"{ref}.toml"
            target = str(sibling.resolve()) if sibling.is_file() else ref
        try:
            stations[key] = load_station_config(target)
        except ConfigError:
            raise
        except CellError as exc:
            raise table.error(key, str(exc)) from None
    if not stations:
        raise line.error("stations", "a line needs at least one station")
    wires = _read_wires(line.table("wires", {}), stations, source)
    output = line.get_str("output", None)
    if output is not None and output not in stations:
        raise line.error("output", f"no station {output!r} in [line.stations] (stations: {', '.join(stations)})")
    line.finish()
    sim_table = top.table("sim", {})
    world = sim_table.get_str("world", None)
    seed = sim_table.get_int("seed", 1)
    sim_rest = Params({k: v for k, v in sim_table.data.items() if k not in ("world", "seed")}, source=source,
                      prefix=("sim",))
    return LineConfig(name=name, path=path, description=description, tick_hz=tick_hz, stations=stations,
                      wires=wires, sim=SimSpec(world, seed, sim_rest), params=top, source=source,
                      output=output)


def station_cell(config: StationConfig) -> LineConfig:
    """A station on its own as a cell of one: the same runtime as a line, with one station."""
    return LineConfig(name=config.name, path=config.path, description=config.description, tick_hz=config.tick_hz,
                      stations={config.name: config}, wires=[], sim=config.sim, params=config.params,
                      source=config.source, single=True)


def station_blackboards(values: dict[str, Any], stations: Mapping[str, StationConfig]) -> dict[str, dict[str, Any]]:
    """``--set KEY=VALUE`` for every station, ``--set STATION.KEY=VALUE`` for one."""
    out: dict[str, dict[str, Any]] = {key: {} for key in stations}
    for name, value in values.items():
        station, dot, key = name.partition(".")
        if dot and station in stations:
            out[station][key] = value
        else:
            for per in out.values():
                per[name] = value
    return out


def _endpoint(table: Params, key: str, text: str, stations: Mapping[str, StationConfig]) -> tuple[str, str]:
    station, dot, signal = text.partition(".")
    if not dot or not signal:
        raise table.error(key, f"expected STATION.SIGNAL, got {text!r}")
    if station not in stations:
        raise table.error(key, f"no station {station!r} in line.stations (stations: {', '.join(stations)})")
    return station, signal


def _read_wires(table: Params, stations: Mapping[str, StationConfig], source: TomlSource) -> list[WireSpec]:
    wires: list[WireSpec] = []
    for key in list(table.keys()):
        dest, input_ = _endpoint(table, key, key, stations)
        entry = table.table(key)
        src, output = _endpoint(entry, "from", entry.get_str("from"), stations)
        if src == dest:
            raise entry.error("from", "a line wire joins two stations; a station's own wiring is its business")
        delay = entry.get_float("delay_s", 0.0, min=0.0)
        jitter = entry.get_float("jitter_s", 0.0, min=0.0)
        entry.finish()
        wires.append(WireSpec(src, output, dest, input_, delay, jitter,
                              source.line_of(["line", "wires", key])))
    return wires


class LineInfo:
    """The ``line`` service of a station in a line: the wires, and the other stations' tables."""

    def __init__(self, config: LineConfig, station: str) -> None:
        self.config = config
        self.station = station
        self.path = config.path
        self.tick_s = 1.0 / config.tick_hz

    @property
    def wires(self) -> list[WireSpec]:
        return list(self.config.wires)

    def wire_from(self, station: str, output: str) -> WireSpec | None:
        """The first wire `station`.`output` drives (an output may drive several inputs)."""
        return next((w for w in self.config.wires if (w.source, w.output) == (station, output)), None)

    def wire_into(self, station: str, input: str) -> WireSpec | None:
        return next((w for w in self.config.wires if (w.dest, w.input) == (station, input)), None)

    def station_table(self, station: str, name: str) -> Params:
        return self.config.stations[station].table(name)

    def wire_error(self, wire: WireSpec, message: str) -> ConfigError:
        return self.config.wire_error(wire, message)


@runtime_checkable
class LineWorld(Protocol):
    """A simulated world several stations share (registered in ``cell.worlds`` like any world)."""

    def station_world(self, station: str) -> World:
        """The world as station `station` (a key of ``[line.stations]``) sees it: builds its devices."""
        ...

    def connect(self, source: str, output: str, dest: str, input: str, *, delay_s: float,
                jitter_s: float) -> None:
        """Run one wire between two stations' I/O; `ValueError` when an end does not exist."""
        ...

    def step(self, now: float) -> None: ...

    def summary(self) -> dict[str, Any]: ...


@dataclass
class LineOptions:
    sim: bool = False
    seed: int | None = None
    sim_overrides: dict[str, Any] = field(default_factory=dict)   # extra [sim] parameters (--parts N, ...)
    # Builds the world instead of the ``cell.worlds`` entry the line's [sim] names (a test's own world),
    # with the same `WorldContext`.
    world_factory: Callable[[WorldContext], World] | None = None
    # The part records of one station (`Services.records`), by station key and config.
    records: Callable[[str, StationConfig], PartRecords] | None = None
    # The part handoff of one station (`Services.handoff`), by station key, config and its records.
    handoff: Callable[[str, StationConfig, PartRecords | None], Handoff | None] | None = None
    blackboard: dict[str, dict[str, Any]] = field(default_factory=dict)   # initial values per station key
    clock: SimClock | WallClock | None = None    # the daemon's wall clock, also with --sim


class Line:
    """The stations of a line, built on one clock (and one simulated world), ticked together."""

    def __init__(self, config: LineConfig, registry: NodeRegistry | None = None,
                 options: LineOptions | None = None) -> None:
        self.config = config
        self.registry = registry or NodeRegistry.default()
        self.options = options or LineOptions()
        step = 1.0 / config.tick_hz
        self.clock: SimClock | WallClock = self.options.clock or (SimClock(step) if self.options.sim else
                                                                  WallClock(step))
        self.world: World | None = None
        self.stations: dict[str, Station] = {}
        self.results: dict[str, TickResult] = {}
        self.ticks = 0

    @classmethod
    def open(cls, path: str | Path, *, registry: NodeRegistry | None = None,
             options: LineOptions | None = None) -> Line:
        line = cls(load_line_config(path), registry, options)
        line.build()
        return line

    # -- building -------------------------------------------------------------------------------------
    def build(self) -> None:
        """The world, every station (devices, tree, checks against the line), then the wires."""
        config = self.config
        if self.options.sim:
            self.world = self._build_world()
            if not config.single and not isinstance(self.world, LineWorld):
                raise config.sim.params.error("world", f"world '{config.sim.world}' is not a line world (it "
                                                       "cannot build the devices of several stations)")
        for key, station_config in config.stations.items():
            records = self.options.records(key, station_config) if self.options.records is not None else None
            handoff = self.options.handoff(key, station_config, records) if self.options.handoff is not None else None
            shared = self.world.station_world(key) if isinstance(self.world, LineWorld) and not config.single \
                else self.world
            station = Station(station_config, self.registry, StationOptions(
                sim=self.options.sim, seed=self.options.seed, clock=self.clock, world=shared, records=records,
                handoff=handoff,
                line=None if config.single else LineInfo(config, key),
                blackboard=dict(self.options.blackboard.get(key, {}))))
            station.build()
            self.stations[key] = station
        if self.world is not None:
            for wire in config.wires:
                assert isinstance(self.world, LineWorld)
                try:
                    self.world.connect(wire.source, wire.output, wire.dest, wire.input, delay_s=wire.delay_s,
                                       jitter_s=wire.jitter_s)
                except ValueError as exc:
                    raise config.wire_error(wire, str(exc)) from None
            self.world.ready()

    def _build_world(self) -> World:
        return build_sim_world(self.config.sim, self.clock, self.config.path.parent, seed=self.options.seed,
                               overrides=self.options.sim_overrides, factory=self.options.world_factory,
                               what="station" if self.config.single else "line")

    def connect(self, timeout_s: float = 10.0) -> None:
        for station in self.stations.values():
            station.connect(timeout_s)

    def close(self) -> None:
        """Halt every tree (their skills' terminate runs) and close every station's devices."""
        for station in self.stations.values():
            station.close()

    # -- running --------------------------------------------------------------------------------------
    def tick(self) -> dict[str, TickResult]:
        """One line tick: the shared world advances once, then each station ticks (pollers, then tree)."""
        if self.world is not None:
            self.world.step(self.clock.now())
        results = {key: station.tick() for key, station in self.stations.items()}
        self.ticks += 1
        self.results = results
        return results

    def run(self, *, until: Callable[[Line], bool] | None = None, max_sim_s: float | None = None,
            max_ticks: int | None = None, on_tick: Callable[[Line], None] | None = None) -> dict[str, TickResult]:
        """Tick until a station's tree stops RUNNING (the line cannot go on as designed), `until(line)`
        is true, or a limit is reached."""
        def tick() -> bool:
            results = self.tick()
            if on_tick is not None:
                on_tick(self)
            return any(result is not RUNNING for result in results.values())

        run_ticks(self.clock, tick, until=(lambda: until(self)) if until is not None else None,
                  max_ticks=max_ticks, max_sim_s=max_sim_s)
        return self.results

    def finished(self) -> bool:
        """The simulated world says the job is done (``finished()``), if it can tell."""
        return bool(self.world is not None and self.world.finished())

    def summary(self) -> dict[str, Any]:
        """The world's truth, the sums of every station's counts (``zone_timeouts``, ...), and per station
        its own summary."""
        per_station: dict[str, dict[str, Any]] = {}
        totals: dict[str, int] = {}
        for key, station in self.stations.items():
            summary = dict(station.summary())
            per_station[key] = summary
            for name, value in summary.items():
                if isinstance(value, int) and not isinstance(value, bool):
                    totals[name] = totals.get(name, 0) + value
        out: dict[str, Any] = dict(self.world.summary()) if self.world is not None else {}
        for name, value in totals.items():
            out.setdefault(name, value)
        out["stations"] = per_station
        return out


__all__ = ["Line", "LineConfig", "LineInfo", "LineOptions", "LineWorld", "WireSpec", "find_line", "is_line_file",
           "load_line_config", "station_blackboards", "station_cell"]
