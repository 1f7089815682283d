"""The line file's ``[cells]`` table: which stations run together in one process, and where.

A cell is a station, or stations that share physics, run by one ``cell daemon`` (its own PackML unit
over OPC UA). A collision zone stays inside one cell: both ends of a ``[zones.NAME]`` handshake are
wired I/O with a relay's delay, which a safety function may not route over a network::

    [cells]
    start_order = ["amr", "qc"]            # optional; default: downstream first (the reverse of `next`)
    output = "qc"                          # optional; whose part counts are the line's (default: the last)

    [cells.qc]
    stations = ["ur5", "scara"]            # keys of [line.stations]; every station in exactly one cell
    spawn = true                           # a `cell daemon` process on this machine ...
    next = "amr"                           # the cell this one feeds (the flow of parts) ...
    buffer = 4                             # ... through a buffer of this many parts (handed over, not taken)
    transport_s = 5.0                      # ... each part reaching the next cell's entry this long after
    hold_upstream_on = ["blocked"]         # this cell blocked, starved, held or unreachable: Hold upstream
    stop_line_on = ["aborted"]             # this cell stopped, aborted or unreachable: Stop the whole line

    [cells.amr]
    stations = ["amr"]
    endpoint = "opc.tcp://10.0.0.7:4841"   # ... or a daemon elsewhere (exactly one of spawn / endpoint)

`read_cells` reports every problem of the table at once (file:line each). `cell_line_config` cuts the
line down to one cell's stations, wires and simulated world: what ``cell daemon LINE --cell NAME`` runs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from cell.errors import CellError
from cell.station.line import LineConfig, WireSpec, station_cell
from devices.params import ConfigError, ConfigErrors, Params

HOLD_CAUSES = ("blocked", "starved", "held", "unreachable")
STOP_CAUSES = ("stopped", "aborted", "unreachable")


@dataclass(frozen=True)
class CellSpec:
    name: str
    stations: tuple[str, ...]
    spawn: bool
    endpoint: str | None              # a daemon elsewhere; None when spawned
    port: int | None                  # the spawned daemon's OPC UA port (None: a free one)
    next: str | None                  # the downstream cell
    hold_upstream_on: tuple[str, ...]
    stop_line_on: tuple[str, ...]
    line: int | None = None
    buffer: int = 4                   # parts between this cell's exit and `next`'s entry at most
    transport_s: float = 0.0          # station seconds from this cell's exit to `next`'s entry (in --sim)


@dataclass(frozen=True)
class LineCells:
    cells: dict[str, CellSpec]
    start_order: tuple[str, ...]      # Reset and Start in this order; Stop in the reverse
    output: str                       # the cell whose parts leave the line (its counts are the line's)

    def upstream_of(self, name: str) -> list[str]:
        return [c.name for c in self.cells.values() if c.next == name]

    def cell_of(self, station: str) -> CellSpec:
        return next(c for c in self.cells.values() if station in c.stations)


def has_cells(config: LineConfig) -> bool:
    return "cells" in config.params.data


def read_cells(config: LineConfig) -> LineCells:
    """The ``[cells]`` table of a line file, checked against its stations; `ConfigErrors` for every problem."""
    errors: list[ConfigError] = []
    top = config.params
    if "cells" not in top.data:
        raise top.error(None, "the line file has no [cells] table: name the cells that run as separate "
                              "processes ([cells.NAME] stations = [...], spawn = true or endpoint = ...)")
    table = top.table("cells")
    order_raw = table.raw("start_order", None)
    output = table.get_str("output", None)
    cells: dict[str, CellSpec] = {}
    owner: dict[str, str] = {}
    for name in [k for k in table.data if k not in ("start_order", "output")]:
        if not isinstance(table.data[name], dict):
            errors.append(table.error(name, "a cell is a table [cells.NAME] (stations, spawn or endpoint)"))
            table.mark_read(name)
            continue
        try:
            cell = _read_cell(table.table(name), name, config)
        except ConfigError as exc:
            errors.append(exc)
            # Its stations are still its own (no follow-on "in no cell" or zone error for them).
            listed = table.data[name].get("stations")
            for station in listed if isinstance(listed, list) else ():
                if isinstance(station, str):
                    owner.setdefault(station, name)
            continue
        cells[name] = cell
        for station in cell.stations:
            if station in owner:
                errors.append(table.table(name).error("stations", f"station {station!r} is already in cell "
                                                                  f"{owner[station]!r}: a station runs in one cell"))
            owner.setdefault(station, name)
    for station in config.stations:
        if station not in owner and cells:
            errors.append(table.error(None, f"station {station!r} of line.stations is in no cell"))
    named = [k for k in table.data if isinstance(table.data[k], dict)]   # a broken cell still exists
    for cell in cells.values():
        sub = table.table(cell.name)
        if cell.next is not None and cell.next not in named:
            errors.append(sub.error("next", f"no cell {cell.next!r} (cells: {', '.join(cells)})"))
        errors.extend(_zone_errors(config, cell, owner, sub))
    if _has_cycle(cells):
        errors.append(table.error(None, "the cells' `next` links make a loop: parts flow one way"))
    order: tuple[str, ...] = ()
    if order_raw is not None:
        if not isinstance(order_raw, list) or sorted(map(str, order_raw)) != sorted(cells):
            errors.append(table.error("start_order", f"a list naming every cell once ({', '.join(cells)})"))
        else:
            order = tuple(order_raw)
    elif cells and not _has_cycle(cells):
        order = _downstream_first(cells)
    if not cells and not errors:
        errors.append(table.error(None, "a [cells] table needs at least one [cells.NAME]"))
    if output is not None and output not in named:
        errors.append(table.error("output", f"no cell {output!r} (cells: {', '.join(cells)})"))
    if errors:
        raise ConfigErrors(errors) if len(errors) > 1 else errors[0]
    last = [c.name for c in cells.values() if c.next is None]
    return LineCells(cells, order, output or (last[0] if last else next(iter(cells))))


def _read_cell(t: Params, name: str, config: LineConfig) -> CellSpec:
    stations = t.raw("stations")
    if not isinstance(stations, list) or not stations or not all(isinstance(s, str) for s in stations):
        raise t.error("stations", "a list of station keys of line.stations, e.g. [\"ur5\", \"scara\"]")
    for s in stations:
        if s not in config.stations:
            raise t.error("stations", f"no station {s!r} in line.stations (stations: {', '.join(config.stations)})")
    spawn = t.get_bool("spawn", False)
    endpoint = t.get_str("endpoint", None)
    if spawn == (endpoint is not None):
        raise t.error(None, "say where the cell runs: spawn = true (a daemon on this machine) or endpoint = "
                            "\"opc.tcp://HOST:PORT\" (a daemon elsewhere), one of the two")
    if endpoint is not None:
        from cell.plant.settings import check_endpoint

        try:
            check_endpoint(endpoint)
        except CellError as exc:
            raise t.error("endpoint", str(exc)) from None
    port = t.get_int("port", None, min=1, max=65535)
    if port is not None and not spawn:
        raise t.error("port", "the OPC UA port of a spawned cell; a cell elsewhere is its endpoint")
    nxt = t.get_str("next", None)
    if nxt == name:
        raise t.error("next", "a cell does not feed itself")
    buffer = t.get_int("buffer", 4, min=1)
    transport_s = t.get_float("transport_s", 0.0, min=0.0)
    if nxt is None:
        for key in ("buffer", "transport_s"):
            if key in t.data:
                raise t.error(key, "the buffer and transport to the next cell: this cell has no `next`")
    hold = _causes(t, "hold_upstream_on", HOLD_CAUSES, ["blocked", "unreachable"])
    stop = _causes(t, "stop_line_on", STOP_CAUSES, ["aborted"])
    t.finish()
    return CellSpec(name, tuple(stations), spawn, endpoint, port, nxt, hold, stop,
                    config.source.line_of(["cells", name]), buffer, transport_s)


def _causes(t: Params, key: str, allowed: tuple[str, ...], default: list[str]) -> tuple[str, ...]:
    value = t.raw(key, default)
    if not isinstance(value, list) or not all(isinstance(v, str) and v in allowed for v in value):
        raise t.error(key, f"a list of {', '.join(allowed)}")
    return tuple(value)


def _zone_errors(config: LineConfig, cell: CellSpec, owner: dict[str, str], t: Params) -> list[ConfigError]:
    """A collision zone's peer must be in the same cell (its handshake is wired I/O, not a network)."""
    errors = []
    for station in cell.stations:
        zones = config.stations[station].params.data.get("zones", {})
        for zone, spec in zones.items() if isinstance(zones, dict) else ():
            peer = spec.get("peer") if isinstance(spec, dict) else None
            if isinstance(peer, str) and peer in owner and owner[peer] != cell.name:
                errors.append(t.error("stations", f"station {station!r} shares collision zone {zone!r} with "
                                                  f"{peer!r} of cell {owner[peer]!r}: a collision zone stays "
                                                  "inside one cell (its handshake is wired I/O)"))
    return errors


def _has_cycle(cells: dict[str, CellSpec]) -> bool:
    for start in cells:
        seen, at = set(), start
        while at in cells and cells[at].next is not None:
            if at in seen:
                return True
            seen.add(at)
            at = cells[at].next  # type: ignore[assignment]
    return False


def _downstream_first(cells: dict[str, CellSpec]) -> tuple[str, ...]:
    """The cells ordered so that every cell comes before the one that feeds it (file order otherwise)."""
    def depth(name: str) -> int:   # steps to the end of the flow
        n, at = 0, cells[name].next
        while at is not None and at in cells:
            n, at = n + 1, cells[at].next
        return n
    return tuple(sorted(cells, key=depth))


# -- one cell's own line ----------------------------------------------------------------------------------
def cell_line_config(config: LineConfig, name: str) -> LineConfig:
    """The line cut down to cell `name`: its stations, the wires between them and its share of ``[sim]``.

    A cell of one station in a line without a ``[sim] world`` is that station on its own (its own
    ``[sim]`` world, as ``cell daemon STATION`` runs it). A wire from another cell crosses a network: it
    is not wired here (the handoff carries what crosses).
    In ``[sim]`` the world sees only the cell's stations: an input list ``"STATION.SIGNAL"`` loses the
    other cells' entries, a sub-table keyed by another cell's station (``[sim.volumes.scara]``) or naming
    one (``station = "ur5"``) is left out.
    """
    cells = read_cells(config)
    if name not in cells.cells:
        raise CellError(f"{config.path}: no cell {name!r} in [cells] (cells: {', '.join(cells.cells)})")
    mine = set(cells.cells[name].stations)
    others = set(config.stations) - mine
    stations = {k: v for k, v in config.stations.items() if k in mine}
    if config.sim.world is None and len(stations) == 1:
        return station_cell(next(iter(stations.values())))
    wires: list[WireSpec] = [w for w in config.wires if w.source in mine and w.dest in mine]
    sim_params = config.sim.params
    data = _cut(sim_params.data, others)
    sim = replace(config.sim, params=Params(data, source=sim_params.source, prefix=sim_params.prefix))
    return replace(config, name=f"{config.name}.{name}", stations=stations, wires=wires, sim=sim)


def _cut(table: dict[str, Any], others: set[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key in others and isinstance(value, dict):
            continue
        if isinstance(value, dict):
            if isinstance(value.get("station"), str) and value["station"] in others:
                continue
            out[key] = _cut(value, others)
        elif isinstance(value, list) and value and all(isinstance(v, str) and "." in v for v in value):
            kept = [v for v in value if v.partition(".")[0] not in others]
            if kept:
                out[key] = kept
        else:
            out[key] = value
    return out
