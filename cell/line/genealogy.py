"""One part's records across the cells of a line (``cell parts --genealogy PART --line LINE``).

A part's line id is ``<cell>:<record id>`` of the cell where it entered the line (`cell.line.handoff`).
Each cell's records are in its stations' databases under the supervisor's data directory,
``<cells dir>/<cell>/<station>[-sim].sqlite``: the entering cell's record is the one of that id, the
others carry the part id (``data.part``) and the upstream record they come from (``data.source``).
The genealogy is complete when every record is finished, every reference resolves, a part handed
over to a next cell has its record there, and an accepted part of a cell with a next cell was handed
over (a rejected one ends where it was rejected). Anything else is a problem, named with its cell and file: a
missing database, a reference to a record that is not there, a part handed over and not taken (still in
the buffer, or never received), a part finished twice in one cell.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cell.errors import CellError
from cell.line.cells import LineCells
from cell.records import PART_COLUMNS, PartRecord, PartRecords, read_query
from cell.station.line import LineConfig


@dataclass
class CellRecord:
    cell: str
    station: str
    database: str
    record: PartRecord
    source: dict[str, Any] | None            # the upstream record it came from
    handed_to: str | None = None             # the next cell it was handed over to
    handed_seq: int | None = None

    def to_json(self) -> dict[str, Any]:
        r = self.record
        return {"cell": self.cell, "station": self.station, "database": self.database, "record": r.id,
                "status": r.status, "part_type": r.part_type, "verdict": r.verdict, "destination": r.destination,
                "started_wall": r.started_wall, "finished_wall": r.finished_wall, "from": self.source,
                "handed_to": self.handed_to, "handed_seq": self.handed_seq}


@dataclass
class Genealogy:
    part: str
    records: list[CellRecord] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return bool(self.records) and not self.problems

    def to_json(self) -> dict[str, Any]:
        return {"part": self.part, "complete": self.complete, "records": [r.to_json() for r in self.records],
                "problems": list(self.problems)}


def flow_order(cells: LineCells) -> list[str]:
    """The cells upstream first (the way parts flow)."""
    def steps_to_end(name: str) -> int:
        n, at = 0, cells.cells[name].next
        while at is not None and at in cells.cells and n <= len(cells.cells):
            n, at = n + 1, cells.cells[at].next
        return n
    return sorted(cells.cells, key=steps_to_end, reverse=True)


def cell_databases(config: LineConfig, cells: LineCells, cells_dir: Path, *, sim: bool) -> dict[str, dict[str, Path]]:
    """cell -> station name -> its database file (where `cell line` keeps them)."""
    out: dict[str, dict[str, Path]] = {}
    for name in flow_order(cells):
        out[name] = {}
        for key in cells.cells[name].stations:
            station = config.stations[key].name
            out[name][station] = cells_dir / name / f"{station}{'-sim' if sim else ''}.sqlite"
    return out


def genealogy(config: LineConfig, cells: LineCells, cells_dir: Path, part: str, *, sim: bool) -> Genealogy:
    found = Genealogy(part)
    databases = cell_databases(config, cells, cells_dir, sim=sim)
    origin_cell, _, origin_record = part.partition(":")
    by_ref: dict[tuple[str, str], CellRecord] = {}
    inboxes: dict[str, list[tuple[Any, ...]]] = {}
    for cell, stations in databases.items():
        for station, path in stations.items():
            if not path.is_file():
                found.problems.append(f"cell {cell}: no database of station {station} at {path}")
                continue
            try:
                rows = _records_of(path, part, origin_record if origin_cell == cell else None)
                handed = _rows(path, f"SELECT part, to_cell, seq FROM handoffs WHERE part = {_lit(part)}")
                inboxes.setdefault(cell, []).extend(
                    _rows(path, f"SELECT status, record, received_wall FROM inbox WHERE part = {_lit(part)}"))
            except CellError as exc:
                found.problems.append(f"cell {cell}: {exc}")
                continue
            handed_by_record = {str(h[0]): (str(h[1]), int(h[2])) for h in handed}
            for record in rows:
                data = record.data if isinstance(record.data, dict) else {}
                source = data.get("source") if isinstance(data.get("source"), dict) else None
                entry = CellRecord(cell, station, str(path), record, source)
                if part in handed_by_record and _handed_record(path, part) == record.id:
                    entry.handed_to, entry.handed_seq = handed_by_record[part]
                found.records.append(entry)
                by_ref[(cell, record.id)] = entry
    if not found.records:
        looked = ", ".join(str(p) for stations in databases.values() for p in stations.values())
        found.problems.append(f"no record of part {part} in any cell's database (looked in {looked})")
    _check(found, by_ref, inboxes)
    last = found.records[-1] if found.records else None
    nxt = cells.cells[last.cell].next if last is not None else None
    if last is not None and nxt is not None and last.handed_to is None and last.record.status == "done" and \
            (last.record.verdict or "").lower() == "accept":
        # An accepted part goes on to the next cell: one that has not is still at this cell's exit (or in
        # its storage), not at the end of the line.
        found.problems.append(f"cell {last.cell}: accepted ({last.record.destination}) and not handed over to "
                              f"cell {nxt} yet")
    return found


def _check(found: Genealogy, by_ref: dict[tuple[str, str], CellRecord],
           inboxes: dict[str, list[tuple[Any, ...]]]) -> None:
    done_in: dict[str, list[str]] = {}
    for entry in found.records:
        r = entry.record
        if r.status == "done":
            done_in.setdefault(entry.cell, []).append(r.id)
        if entry.source is not None:
            ref = (str(entry.source.get("cell")), str(entry.source.get("record")))
            if ref not in by_ref:
                found.problems.append(f"cell {entry.cell}: record {r.id} comes from record {ref[1]} of cell {ref[0]} "
                                      f"({entry.source.get('database')}), which is not there")
        if entry.handed_to is not None and not any(e.cell == entry.handed_to for e in found.records):
            waiting = [row for row in inboxes.get(entry.handed_to, []) if row[0] == "waiting"]
            where = "it waits in its buffer (received, not taken)" if waiting else "not received there"
            found.problems.append(f"cell {entry.cell}: handed over to cell {entry.handed_to} (seq {entry.handed_seq}); "
                                  f"{where}")
    for cell, ids in done_in.items():
        if len(ids) > 1:
            found.problems.append(f"cell {cell}: the part was finished {len(ids)} times ({', '.join(ids)})")
    unfinished = [e for e in found.records if e.record.status != "done"]
    finished_cells = set(done_in)
    for e in unfinished:
        if e.cell not in finished_cells:
            found.problems.append(f"cell {e.cell}: record {e.record.id} is {e.record.status}")


def _records_of(path: Path, part: str, origin_record: str | None) -> list[PartRecord]:
    where = f"json_extract(data, '$.part') = {_lit(part)}"
    if origin_record:
        where = f"id = {_lit(origin_record)} OR {where}"
    rows = read_query(path, f"SELECT {', '.join(PART_COLUMNS)} FROM parts WHERE {where} "
                            "ORDER BY started_wall, id")
    return [PartRecords._record(row) for row in rows]


def _handed_record(path: Path, part: str) -> str | None:
    rows = _rows(path, f"SELECT record FROM handoffs WHERE part = {_lit(part)}")
    return str(rows[0][0]) if rows else None


def _rows(path: Path, query: str) -> list[tuple[Any, ...]]:
    """A query on a table that a cell without handoffs does not have: no rows."""
    try:
        return read_query(path, query)
    except CellError as exc:
        if "no such table" in str(exc):
            return []
        raise


def _lit(text: str) -> str:
    """An SQL string literal (read-only queries; the part id comes from the command line)."""
    return "'" + text.replace("'", "''") + "'"


def format_genealogy(g: Genealogy) -> str:
    lines = [f"part {g.part}"]
    for e in g.records:
        r = e.record
        fate = f"{r.verdict or '-'} -> {r.destination or r.location or '-'}"
        came = f"  from {e.source.get('cell')}/{e.source.get('record')}" if e.source else ""
        went = f"  handed over to {e.handed_to} (seq {e.handed_seq})" if e.handed_to else ""
        lines.append(f"  {e.cell:8} {e.station:14} {r.id:18} {r.status:11} {fate}{came}{went}")
    if g.complete:
        lines.append(f"complete: {len(g.records)} record(s) in {len({e.cell for e in g.records})} cell(s)")
    return "\n".join(lines)


def dumps(g: Genealogy) -> str:
    return json.dumps(g.to_json())
