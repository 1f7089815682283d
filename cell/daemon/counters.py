"""Part counters of this run and the last part, read from the part-record database for the status.

The records are the truth a person can query later, so the counters come from them and not from a
tally of our own. The daemon reads them on the tick thread when it publishes its status snapshot (so
the counters and the state are of the same instant), through a read-only connection of its own (WAL
lets it read while the records write). It queries again only when the database changed since the last
read (SQLite's ``PRAGMA data_version`` changes when another connection commits), so an idle station
costs one pragma per read.

A finished part counts as accepted when its verdict is one of `ACCEPTED_VERDICTS` (any case), as
rejected otherwise.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

ACCEPTED_VERDICTS = ("accept", "accepted", "ok", "pass", "good")
_LAST_COLUMNS = ("id", "status", "part_type", "last_step", "location", "measurement", "verdict", "reasons",
                 "destination", "started_wall", "finished_wall")


class PartCounters:
    def __init__(self, db_path: Path, run_id: str, station: str, *, recovered: int = 0) -> None:
        self.db_path = db_path
        self.run_id = run_id
        self.station = station
        self.recovered = recovered
        self._lock = threading.Lock()
        self._db: sqlite3.Connection | None = None
        self._cached: dict[str, Any] | None = None
        self._cached_version: int | None = None
        self._finished: list[tuple[float, bool]] = []
        self._finished_version: int | None = None
        # Parts are appended, so this run's records are the rows after the last one at start: a rowid
        # range, not a scan of every part the station ever made (the table has no index on run_id).
        self._first_rowid = 0
        with self._lock:
            try:
                row = self._connection().execute("SELECT COALESCE(MAX(rowid), 0) FROM parts").fetchone()
                self._first_rowid = int(row[0])
            except sqlite3.Error:
                pass   # reported by read() with the error

    def _connection(self) -> sqlite3.Connection:
        if self._db is None:
            self._db = sqlite3.connect(f"file:{self.db_path}?mode=ro", uri=True, timeout=1.0,
                                       check_same_thread=False)
        return self._db

    def _data_version(self) -> int | None:
        try:
            return int(self._connection().execute("PRAGMA data_version").fetchone()[0])
        except sqlite3.Error:
            return None   # no cache then: the query says what is wrong

    def read(self) -> dict[str, Any]:
        """{"counters": {...}, "last_part": ..., "last_finished": ...} as the database holds them now."""
        with self._lock:
            version = self._data_version()
            if self._cached is not None and version is not None and version == self._cached_version:
                return self._cached
            try:
                result = self._query(self._connection())
            except sqlite3.Error as exc:
                result = {"counters": {"error": f"part records: {exc}"}, "last_part": None,
                          "last_finished": None}
                version = None
            self._cached, self._cached_version = result, version
            return result

    def _query(self, db: sqlite3.Connection) -> dict[str, Any]:
        rows = db.execute("SELECT status, LOWER(COALESCE(verdict, '')), COUNT(*) FROM parts "
                          "WHERE rowid > ? AND run_id = ? GROUP BY 1, 2", (self._first_rowid, self.run_id)).fetchall()
        counts = {"parts_in": 0, "accepted": 0, "rejected": 0, "in_progress": 0, "interrupted": 0,
                  "recovered": self.recovered}
        for status, verdict, n in rows:
            counts["parts_in"] += n
            if status == "done":
                counts["accepted" if verdict in ACCEPTED_VERDICTS else "rejected"] += n
            elif status in ("in_progress", "interrupted"):
                counts[status] += n
        return {"counters": counts,
                "last_part": self._last(db, ""),
                "last_finished": self._last(db, "AND status = 'done' ")}

    def finished(self) -> list[tuple[float, bool]]:
        """(finished station time, good) of every part this run finished, oldest first (for the OEE)."""
        with self._lock:
            version = self._data_version()
            if version is not None and version == self._finished_version:
                return self._finished
            # Parts finish in station-time order: only those from the last one known on are new (the
            # ones known at that same time are skipped: two parts may finish in one tick).
            after = self._finished[-1][0] if self._finished else float("-inf")
            known_at_after = sum(1 for at, _ in self._finished if at == after)
            try:
                rows = self._connection().execute(
                    "SELECT finished_station, LOWER(COALESCE(verdict, '')) FROM parts WHERE rowid > ? AND "
                    "run_id = ? AND status = 'done' AND finished_station >= ? ORDER BY finished_station, rowid",
                    (self._first_rowid, self.run_id, after)).fetchall()[known_at_after:]
            except sqlite3.Error:
                return self._finished   # read() reports the error with the counters
            self._finished = [*self._finished, *((float(at), verdict in ACCEPTED_VERDICTS) for at, verdict in rows)]
            self._finished_version = version
            return self._finished

    def _last(self, db: sqlite3.Connection, condition: str) -> dict[str, Any] | None:
        row = db.execute(f"SELECT {', '.join(_LAST_COLUMNS)} FROM parts WHERE station = ? {condition}"
                         "ORDER BY rowid DESC LIMIT 1", (self.station,)).fetchone()
        if row is None:
            return None
        last = dict(zip(_LAST_COLUMNS, row))
        for key in ("measurement", "reasons"):
            if last[key] is not None:
                with contextlib.suppress(ValueError):   # a station's own text stays text
                    last[key] = json.loads(last[key])
        return last

    def close(self) -> None:
        with self._lock:
            if self._db is not None:
                self._db.close()
                self._db = None
