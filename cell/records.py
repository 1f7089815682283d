"""Durable part records in SQLite: what happened to every part, committed as it happens.

One database per station by default (``$CELL_DATA_DIR``, else ``$XDG_DATA_HOME/cell``, else
``~/.local/share/cell``; simulated runs use ``NAME-sim.sqlite`` so they never mix with production).
WAL journal: every step of a part is its own transaction, and the final record is committed the moment
the part's fate is known, so killing the process at any moment (``kill -9``) loses no finished part.
When a station opens its database, a part that was still in progress is marked *interrupted* with its
last completed step and last known place: the operator sees it as an alarm after a restart.

``synchronous=FULL`` (also survives a power loss) for real runs; ``NORMAL`` for simulated ones (a
process kill loses nothing in WAL mode either way; only an OS crash could).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import os
import shutil
import sqlite3
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

from cell.errors import CellError
from cell.tree.blackboard import json_value

# Runs opened by this process: two opened within one second (a station restarted in the same process,
# as the scenario runner does) must still get different run ids, or the second would not mark the
# first one's unfinished parts interrupted.
_RUNS_IN_PROCESS = itertools.count(1)

SCHEMA = """
CREATE TABLE IF NOT EXISTS parts (
    id          TEXT PRIMARY KEY,
    station     TEXT NOT NULL,
    run_id      TEXT NOT NULL,
    status      TEXT NOT NULL,           -- in_progress | done | interrupted
    part_type   TEXT,
    last_step   TEXT,
    location    TEXT,                    -- last known place: feeder, gripper, storage:3, reject_bin, ...
    located     TEXT,                    -- JSON: pose in the robot frame, score, ...
    measurement TEXT,                    -- JSON
    verdict     TEXT,
    reasons     TEXT,                    -- JSON list of reason codes
    destination TEXT,
    data        TEXT,                    -- JSON: anything else a station records
    started_wall REAL NOT NULL,
    started_station REAL NOT NULL,
    finished_wall REAL,
    finished_station REAL
);
CREATE TABLE IF NOT EXISTS steps (
    part_id     TEXT NOT NULL REFERENCES parts(id),
    step        TEXT NOT NULL,
    location    TEXT,
    wall        REAL NOT NULL,
    station_time REAL NOT NULL,
    data        TEXT
);
CREATE INDEX IF NOT EXISTS steps_part ON steps(part_id);
CREATE TABLE IF NOT EXISTS runs (
    run_id      TEXT PRIMARY KEY,
    station     TEXT NOT NULL,
    started_wall REAL NOT NULL,
    sim         INTEGER NOT NULL,
    info        TEXT
);
CREATE TABLE IF NOT EXISTS station_state (
    station     TEXT PRIMARY KEY,
    state       TEXT,                    -- JSON: what the daemon needs after a restart
    updated_wall REAL
);
-- Messages for the plant's MQTT broker not yet acknowledged by it (cell.plant.outbox): a finished
-- part's message is written in the same transaction as its record, so no record is ever lost to it.
CREATE TABLE IF NOT EXISTS outbox (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    topic       TEXT NOT NULL,           -- under cell/<line>/<station>/: state | parts | alarms
    payload     TEXT NOT NULL,           -- JSON
    retain      INTEGER NOT NULL,
    wall        REAL NOT NULL
);
"""

PART_COLUMNS = ("id", "station", "run_id", "status", "part_type", "last_step", "location", "located",
                "measurement", "verdict", "reasons", "destination", "data", "started_wall", "started_station",
                "finished_wall", "finished_station")
_JSON_COLUMNS = ("located", "measurement", "reasons", "data")


def default_data_dir() -> Path:
    env = os.environ.get("CELL_DATA_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_DATA_HOME")
    return (Path(xdg) if xdg else Path.home() / ".local" / "share") / "cell"


def default_db_path(station: str, *, sim: bool) -> Path:
    return default_data_dir() / f"{station}{'-sim' if sim else ''}.sqlite"


def _dumps(value: Any) -> str | None:
    return None if value is None else json.dumps(json_value(value))


@dataclass
class PartRecord:
    id: str
    station: str
    run_id: str
    status: str
    part_type: str | None
    last_step: str | None
    location: str | None
    located: Any
    measurement: Any
    verdict: str | None
    reasons: list[str] | None
    destination: str | None
    data: Any
    started_wall: float
    started_station: float
    finished_wall: float | None
    finished_station: float | None

    def to_json(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in PART_COLUMNS}


class PartRecords:
    """The part-record database of one station. Thread-safe (the daemon's HTTP thread reads it)."""

    def __init__(self, path: str | Path, station: str, *, clock: Any = None, sim: bool = False,
                 run_info: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.station = station
        self.clock = clock
        self._lock = threading.RLock()
        # A file that exists but holds nothing is not a fresh database: something truncated or replaced
        # it, and the records it should hold are missing. Said at start (an alarm) and kept in the runs
        # table, so an empty history is never mistaken for a station that never ran.
        self.found_empty = self.path.is_file() and self.path.stat().st_size == 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(self.path), timeout=5.0, isolation_level=None,
                                       check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={'NORMAL' if sim else 'FULL'}")
            self._db.execute("PRAGMA foreign_keys=ON")
            self._db.executescript(SCHEMA)
        except (sqlite3.Error, OSError) as exc:
            raise CellError(f"part records {self.path}: {exc}") from None
        # Set by cell.plant.outbox when the daemon publishes to MQTT: (topic, payload of a record).
        self.outbox_parts: tuple[str, Any] | None = None
        self.finish_listeners: list[Any] = []   # called with each finished PartRecord, after its commit
        self.run_id = f"{station}-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{next(_RUNS_IN_PROCESS)}"
        with self._tx() as db:
            db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?)",
                       (self.run_id, station, time.time(), int(sim),
                        _dumps({**(run_info or {}), **({"database_was_empty": True} if self.found_empty else {})})))
        self.recovered = self._mark_interrupted()

    @property
    def empty_file_message(self) -> str:
        return (f"the part database {self.path} is empty but existed (0 bytes): the records it held are missing; "
                "restore it from a backup or acknowledge to go on with an empty history")

    # -- writing ----------------------------------------------------------------------------------
    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        with self._lock:
            self._db.execute("BEGIN IMMEDIATE")
            try:
                yield self._db
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            self._db.execute("COMMIT")

    def _station_time(self) -> float:
        return float(self.clock.now()) if self.clock is not None else 0.0

    def _next_id(self, db: sqlite3.Connection) -> str:
        row = db.execute("SELECT COUNT(*) FROM parts WHERE station = ?", (self.station,)).fetchone()
        return f"{self.station}-{row[0] + 1:06d}"

    def transaction(self) -> AbstractContextManager[sqlite3.Connection]:
        """One write transaction on the station's database (committed at the end, rolled back on an
        error): for a module that keeps its own table beside the records (cell.line.handoff)."""
        return self._tx()

    def begin(self, *, part_type: str | None = None, location: str | None = None, step: str = "started",
              also: Callable[[sqlite3.Connection, str], None] | None = None, **data: Any) -> str:
        """Create the record of a new part (committed); returns its id. `also(db, id)` writes in the same
        transaction (a handed-over part taken from the inbox: both or neither)."""
        now_wall, now_station = time.time(), self._station_time()
        with self._tx() as db:
            part_id = self._next_id(db)
            db.execute("INSERT INTO parts (id, station, run_id, status, part_type, last_step, location, data, "
                       "started_wall, started_station) VALUES (?, ?, ?, 'in_progress', ?, ?, ?, ?, ?, ?)",
                       (part_id, self.station, self.run_id, part_type, step, location, _dumps(data or None),
                        now_wall, now_station))
            db.execute("INSERT INTO steps VALUES (?, ?, ?, ?, ?, ?)",
                       (part_id, step, location, now_wall, now_station, _dumps(data or None)))
            if also is not None:
                also(db, part_id)
        return part_id

    def step(self, part_id: str, step: str, *, location: str | None = None, part_type: str | None = None,
             located: Any = None, measurement: Any = None, **data: Any) -> None:
        """One completed step of a part (committed): where it is now and what was learnt."""
        now_wall, now_station = time.time(), self._station_time()
        with self._tx() as db:
            sets = ["last_step = ?"]
            values: list[Any] = [step]
            for column, value in (("location", location), ("part_type", part_type),
                                  ("located", _dumps(located)), ("measurement", _dumps(measurement))):
                if value is not None:
                    sets.append(f"{column} = ?")
                    values.append(value)
            cur = db.execute(f"UPDATE parts SET {', '.join(sets)} WHERE id = ? AND status = 'in_progress'",
                             (*values, part_id))
            if cur.rowcount == 0:
                raise CellError(f"part {part_id}: no part in progress with that id")
            db.execute("INSERT INTO steps VALUES (?, ?, ?, ?, ?, ?)",
                       (part_id, step, location, now_wall, now_station, _dumps(data or None)))

    def finish(self, part_id: str, *, verdict: str, reasons: list[str], destination: str,
               measurement: Any = None, **data: Any) -> None:
        """The part's fate is known: commit its final record now."""
        now_wall, now_station = time.time(), self._station_time()
        with self._tx() as db:
            cur = db.execute(
                "UPDATE parts SET status = 'done', verdict = ?, reasons = ?, destination = ?, location = ?, "
                "last_step = 'done', measurement = COALESCE(?, measurement), data = COALESCE(?, data), "
                "finished_wall = ?, finished_station = ? WHERE id = ? AND status = 'in_progress'",
                (verdict, _dumps(list(reasons)), destination, destination, _dumps(measurement),
                 _dumps(data or None), now_wall, now_station, part_id))
            if cur.rowcount == 0:
                raise CellError(f"part {part_id}: no part in progress with that id")
            db.execute("INSERT INTO steps VALUES (?, ?, ?, ?, ?, ?)",
                       (part_id, "done", destination, now_wall, now_station, _dumps({"verdict": verdict})))
            record = None
            if self.outbox_parts is not None or self.finish_listeners:
                row = db.execute(f"SELECT {', '.join(PART_COLUMNS)} FROM parts WHERE id = ?", (part_id,)).fetchone()
                record = self._record(row)
            if self.outbox_parts is not None and record is not None:
                topic, payload = self.outbox_parts
                db.execute("INSERT INTO outbox (topic, payload, retain, wall) VALUES (?, ?, 0, ?)",
                           (topic, json.dumps(json_value(payload(record))), now_wall))
        for listener in self.finish_listeners:
            listener(record)

    def outbox_add(self, topic: str, payload: Any, *, retain: bool = False) -> None:
        """Queue one message for the plant's broker (committed: it survives a crash until it is sent)."""
        with self._tx() as db:
            db.execute("INSERT INTO outbox (topic, payload, retain, wall) VALUES (?, ?, ?, ?)",
                       (topic, json.dumps(json_value(payload)), int(retain), time.time()))

    def count_finished(self, accepted_verdicts: tuple[str, ...]) -> tuple[int, int]:
        """(finished parts, of which not accepted) of this station over every run: the PackML AccCount."""
        marks = ", ".join("?" * len(accepted_verdicts))
        with self._lock:
            row = self._db.execute(
                f"SELECT COUNT(*), SUM(CASE WHEN LOWER(COALESCE(verdict, '')) IN ({marks}) THEN 0 ELSE 1 END) "
                "FROM parts WHERE station = ? AND status = 'done'", (*accepted_verdicts, self.station)).fetchone()
        return int(row[0] or 0), int(row[1] or 0)

    def _mark_interrupted(self) -> list[PartRecord]:
        with self._tx() as db:
            rows = db.execute(f"SELECT {', '.join(PART_COLUMNS)} FROM parts WHERE station = ? AND "
                              "status = 'in_progress' AND run_id != ?", (self.station, self.run_id)).fetchall()
            db.execute("UPDATE parts SET status = 'interrupted' WHERE station = ? AND status = 'in_progress' "
                       "AND run_id != ?", (self.station, self.run_id))
        return [self._record(row) for row in rows]

    def interrupt_open(self) -> list[PartRecord]:
        """Mark this run's unfinished parts interrupted (an orderly stop with a part not finished)."""
        with self._tx() as db:
            rows = db.execute(f"SELECT {', '.join(PART_COLUMNS)} FROM parts WHERE run_id = ? AND "
                              "status = 'in_progress'", (self.run_id,)).fetchall()
            db.execute("UPDATE parts SET status = 'interrupted' WHERE run_id = ? AND status = 'in_progress'",
                       (self.run_id,))
        return [self._record(row) for row in rows]

    def save_state(self, state: dict[str, Any]) -> None:
        with self._tx() as db:
            db.execute("INSERT OR REPLACE INTO station_state VALUES (?, ?, ?)",
                       (self.station, _dumps(state), time.time()))

    def load_state(self) -> dict[str, Any] | None:
        with self._lock:
            row = self._db.execute("SELECT state FROM station_state WHERE station = ?", (self.station,)).fetchone()
        return json.loads(row[0]) if row and row[0] else None

    # -- reading ----------------------------------------------------------------------------------
    @staticmethod
    def _record(row: tuple[Any, ...]) -> PartRecord:
        values = dict(zip(PART_COLUMNS, row))
        for column in _JSON_COLUMNS:
            if values[column] is not None:
                values[column] = json.loads(values[column])
        return PartRecord(**values)

    def parts(self, *, run_id: str | None = None, status: str | None = None) -> list[PartRecord]:
        query = f"SELECT {', '.join(PART_COLUMNS)} FROM parts WHERE station = ?"
        params: list[Any] = [self.station]
        if run_id is not None:
            query += " AND run_id = ?"
            params.append(run_id)
        if status is not None:
            query += " AND status = ?"
            params.append(status)
        with self._lock:
            rows = self._db.execute(query + " ORDER BY started_wall, id", params).fetchall()
        return [self._record(row) for row in rows]

    def steps(self, part_id: str) -> list[dict[str, Any]]:
        with self._lock:
            rows = self._db.execute("SELECT step, location, wall, station_time, data FROM steps WHERE part_id = ? "
                                    "ORDER BY rowid", (part_id,)).fetchall()
        return [{"step": r[0], "location": r[1], "wall": r[2], "station_time": r[3],
                 "data": json.loads(r[4]) if r[4] else None} for r in rows]

    def close(self) -> None:
        with self._lock:
            self._db.close()


def _read_only(path: str | Path, query: str) -> list[tuple[Any, ...]]:
    """The rows of `query` on a database file opened read-only (a running station may be writing it)."""
    p = Path(path)
    if not p.is_file():
        raise CellError(f"no part database at {p}")
    try:
        return _query(f"file:{quote(str(p))}?mode=ro", query)
    except sqlite3.OperationalError as exc:
        # A WAL database read from a read-only place (a copied-off archive, a read-only mount, another
        # user's file) cannot create its -shm index, which even a read-only reader needs. Nobody can be
        # writing a file we cannot write beside, so read it as immutable: no locks, no -shm.
        if not _cannot_write_beside(p):
            raise CellError(f"{p}: not a part database ({exc})") from None
        try:
            return _query_read_only_place(p, query)
        except (sqlite3.Error, OSError) as exc2:
            raise CellError(f"{p}: not a part database ({exc2})") from None
    except sqlite3.Error as exc:
        raise CellError(f"{p}: not a part database ({exc})") from None


def _query(uri: str, query: str) -> list[tuple[Any, ...]]:
    db = sqlite3.connect(uri, uri=True, timeout=5.0)
    try:
        return db.execute(query).fetchall()
    finally:
        db.close()


def _query_read_only_place(p: Path, query: str) -> list[tuple[Any, ...]]:
    wal = p.with_name(p.name + "-wal")
    if not wal.is_file() or wal.stat().st_size == 0:
        return _query(f"file:{quote(str(p))}?mode=ro&immutable=1", query)
    # Records not yet checkpointed live in the -wal file, which an immutable read would skip: read a
    # copy of both files in a private folder instead (nothing is written next to the original).
    with tempfile.TemporaryDirectory(prefix="cell-parts-") as tmp:
        copy = Path(tmp) / p.name
        shutil.copyfile(p, copy)
        shutil.copyfile(wal, copy.with_name(copy.name + "-wal"))
        return _query(f"file:{quote(str(copy))}?mode=ro", query)


def _cannot_write_beside(p: Path) -> bool:
    try:
        probe = p.parent / f".{p.name}.cell-probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
    except OSError:
        return True
    return not os.access(p, os.W_OK)


def read_query(path: str | Path, query: str) -> list[tuple[Any, ...]]:
    """Rows of `query` on a station database, read-only (`CellError` naming the file when it cannot)."""
    return _read_only(path, query)


def read_all_parts(path: str | Path) -> list[PartRecord]:
    """Every record in a database file (all stations), for `cell parts`; read-only."""
    rows = _read_only(path, f"SELECT {', '.join(PART_COLUMNS)} FROM parts ORDER BY started_wall, id")
    return [PartRecords._record(row) for row in rows]


STEP_COLUMNS = ("part_id", "step", "location", "wall", "station_time", "data")


def read_all_steps(path: str | Path) -> list[dict[str, Any]]:
    """Every part's steps with their timestamps (wall clock and station time), in the order they
    happened, for `cell parts --steps`; read-only."""
    rows = _read_only(path, f"SELECT {', '.join(STEP_COLUMNS)} FROM steps ORDER BY rowid")
    return [{**dict(zip(STEP_COLUMNS, row)), "data": json.loads(row[5]) if row[5] else None} for row in rows]


def steps_csv(steps: list[dict[str, Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(STEP_COLUMNS)
    for step in steps:
        writer.writerow([json.dumps(step["data"]) if c == "data" and step["data"] is not None else step[c]
                         for c in STEP_COLUMNS])
    return out.getvalue()


def to_csv(records: list[PartRecord]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(PART_COLUMNS)
    for record in records:
        row = record.to_json()
        writer.writerow([json.dumps(row[c]) if c in _JSON_COLUMNS and row[c] is not None else row[c]
                         for c in PART_COLUMNS])
    return out.getvalue()
