"""What the handoff tests check at the end: every part handed over by the upstream cell arrived once,
by the genealogy of each (`cell.line.genealogy`) and by the cells' tables."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from cell.line.cells import read_cells
from cell.line.genealogy import genealogy
from cell.station.line import load_line_config


def rows(db: Path, query: str) -> list[tuple[object, ...]]:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return con.execute(query).fetchall()
    finally:
        con.close()


@dataclass
class Accounting:
    handed: int = 0
    complete: int = 0
    in_buffer: list[str] = field(default_factory=list)      # received downstream, not taken yet
    in_outbox: list[str] = field(default_factory=list)      # not published yet when the line stopped
    in_work: list[str] = field(default_factory=list)        # taken downstream, its record cut by the stop
    # Done downstream; the upstream cell was killed after handing it over and before it finished its own
    # record (a tree that hands over first, then finishes: that record stays interrupted, the part moved on).
    cut_after_handover: list[str] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)
    duplicated: list[str] = field(default_factory=list)
    other: list[str] = field(default_factory=list)


def account(line_file: Path, cells_dir: Path, up: str, up_db: Path, down_db: Path) -> Accounting:
    config = load_line_config(line_file)
    cells = read_cells(config)
    out = Accounting()
    handed = [str(r[0]) for r in rows(up_db, "SELECT part FROM handoffs ORDER BY seq")]
    out.handed = len(handed)
    pending = {json.loads(str(r[0]))["part"] for r in rows(up_db, "SELECT payload FROM outbox WHERE topic LIKE "
                                                               f"'%/{up}/handoff'")}
    waiting = {str(r[0]) for r in rows(down_db, "SELECT part FROM inbox WHERE status = 'waiting'")}
    for part in handed:
        g = genealogy(config, cells, cells_dir, part, sim=True)
        if g.complete:
            out.complete += 1
        elif any("finished" in p and "times" in p for p in g.problems):
            out.duplicated.append(part)
        elif part in waiting:
            out.in_buffer.append(part)
        elif part in pending:
            out.in_outbox.append(part)
        elif g.problems and all(p.startswith("cell ") and p.endswith(" is interrupted") for p in g.problems):
            cut = [e for e in g.records if e.record.status == "interrupted"]
            if all(e.cell == up and e.handed_to is not None for e in cut) and \
                    any(e.cell != up and e.record.status == "done" for e in g.records):
                out.cut_after_handover.append(part)
            else:
                out.in_work.append(part)
        elif any("not received" in p for p in g.problems):
            out.lost.append(part)
        else:
            out.other.append(f"{part}: {g.problems}")
    return out


def ctl(data_dir: Path, action: str) -> None:
    """`cell ctl ACTION` on a cell's own control API (its URL from its log, its token from its data dir)."""
    url = [line.split("listening on ")[1].strip() for line in (data_dir / "daemon.log").read_text().splitlines()
           if "listening on " in line][-1]
    out = subprocess.run([sys.executable, "-m", "cell", "ctl", action, "--url", url, "--token-file",
                          str(data_dir / "daemon.token")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
