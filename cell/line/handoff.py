"""Part handoff between the cells of a line, through the plant's MQTT broker (docs/line.md).

A cell's exit feeds the next cell's entry (``[cells.NAME] next``). Nothing of our own goes over the
network but MQTT messages (QoS 1) on the broker the cells already publish to (`cell.plant.mqtt`):

- ``cell/<line>/<upstream>/handoff``: one message per part the upstream cell delivered at its exit:
  the line's part id, its type, the buffer's sequence number and the upstream record it comes from
  (cell, station, database, record id). It is written to the outbox in the same transaction as the
  ``handoffs`` row and the record's ``handed_over`` step, so a kill -9 a moment later loses nothing.
- ``cell/<line>/<downstream>/buffer`` (retained): how many parts the downstream cell has taken from
  each upstream cell, written when its subscription stands and after every take. The upstream cell
  counts what it handed over; the difference is the buffer's content (in transit or waiting at the
  entry). A buffer at its capacity (``[cells.NAME] buffer``) closes the exit: the upstream cell is
  blocked (PackML ``EquipmentBlocked``, OPC 30050 §6.3.3; ISA-88 TR88: waiting on downstream).
  Until the downstream has said so once, the exit is closed too (its subscription may not stand yet,
  and a message nobody subscribed to is gone).

The downstream cell subscribes with a persistent session (``clean_session = False``: the broker keeps
its QoS 1 messages while it is down) and writes each message to its ``inbox`` table before the PUBACK
goes out; the part id is the table's key, so a message delivered twice (QoS 1 is "at least once") is
recognised and dropped. A part waits in the inbox until a skill takes it (`Handoff.take`: the station's
new record, carrying the part id and the upstream reference, and the inbox row marked taken, in one
transaction). With nothing arrived and nothing taken in progress the entry is starved (PackML
``EquipmentStarved``). A taken part whose record a kill left unfinished goes back to the inbox at the
next start (its interrupted record stays: the genealogy shows both).

The line's part id is given where a part enters the line: ``<cell>:<record id>`` of the first cell
that records it (record ids are unique within a station's database, cell names within a line).

In ``--sim`` the daemon hands each part that reached the entry (``transport_s`` of the upstream cell's
table after it was received, on the station clock; a part received before a restart at once) to the
simulated world's entry (`World.receive_part`), and tells the upstream world whether its exit is open
(`World.exit_open`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote, urlsplit

from cell.errors import CellError
from cell.line.cells import LineCells
from cell.records import PartRecords

log = logging.getLogger("cell.line")

SCHEMA = """
CREATE TABLE IF NOT EXISTS handoffs (          -- the exit: every part handed over to the next cell
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    part        TEXT NOT NULL UNIQUE,           -- the line's part id
    record      TEXT NOT NULL,                  -- this station's record of it
    to_cell     TEXT NOT NULL,
    wall        REAL NOT NULL,
    station_time REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS inbox (             -- the entry: every part received from an upstream cell
    part        TEXT PRIMARY KEY,               -- the line's part id: a second delivery is dropped
    from_cell   TEXT NOT NULL,
    seq         INTEGER,
    part_type   TEXT,
    source      TEXT NOT NULL,                  -- JSON: the upstream record (cell, station, database, record)
    received_wall REAL NOT NULL,
    received_station REAL NOT NULL,
    received_run TEXT NOT NULL,                 -- the run that received it (a restart: arrived at once)
    status      TEXT NOT NULL,                  -- waiting | taken
    record      TEXT                            -- this station's record of it, once taken
);
"""
RETRY_FIRST_S, RETRY_MAX_S = 0.2, 5.0
KEEPALIVE_S = 10


def handoff_topic(line: str, cell: str) -> str:
    return f"cell/{line}/{cell}/handoff"


def buffer_topic(line: str, cell: str) -> str:
    return f"cell/{line}/{cell}/buffer"


def line_part_id(cell: str, record: str) -> str:
    return f"{cell}:{record}"


@dataclass(frozen=True)
class HandoffPlan:
    """What one cell's daemon does at its exit and its entry."""

    line: str
    cell: str
    exit_to: str | None                  # the next cell
    capacity: int                        # the buffer to it
    upstream: dict[str, float]           # the cells feeding this one -> their transport_s

    @property
    def active(self) -> bool:
        return self.exit_to is not None or bool(self.upstream)


def handoff_plan(line: str, cells: LineCells, cell: str) -> HandoffPlan:
    spec = cells.cells[cell]
    upstream = {name: cells.cells[name].transport_s for name in cells.upstream_of(cell)}
    return HandoffPlan(line, cell, spec.next, spec.buffer, upstream)


@dataclass(frozen=True)
class Arrival:
    part: str
    part_type: str | None


class Handoff:
    """The handoff service of a cell's unit station (skills get it as ``ctx.services.handoff``).

    Tick thread: `hand_over`, `take`, `arrivals`, `exit_open`, `blocked`, `starved`. The subscriber's
    thread: the inbox and the downstream's buffer counts (under a lock).
    """

    def __init__(self, plan: HandoffPlan, records: PartRecords, station: str) -> None:
        self.plan = plan
        self.records = records
        self.station = station
        self._lock = threading.Lock()
        self._taken_downstream: int | None = None      # the next cell's count of parts taken from us
        self._given: set[str] = set()                  # parts handed to the simulated world's entry
        self._busy: set[str] = set()                   # records of taken parts not finished yet
        self.duplicates = 0
        self.received = 0
        self._subscriber: _Subscriber | None = None
        with records.transaction() as db:
            for statement in SCHEMA.split(";"):
                if statement.strip():
                    db.execute(statement)
            # A part taken by a run that ended with its record unfinished is back at the entry.
            db.execute("UPDATE inbox SET status = 'waiting', record = NULL WHERE status = 'taken' AND record IN "
                       "(SELECT id FROM parts WHERE status = 'interrupted')")
            if plan.exit_to is not None:   # this run hands parts over at its exit (`_hand_over_left_at_exit`)
                db.execute("UPDATE runs SET info = json_set(COALESCE(info, '{}'), '$.hands_over_to', ?) "
                           "WHERE run_id = ?", (plan.exit_to, records.run_id))
        records.finish_listeners.append(self._finished)
        self._handed = self._count("SELECT COUNT(*) FROM handoffs WHERE to_cell = ?", (plan.exit_to or "",))
        self.left_at_exit = self._hand_over_left_at_exit() if plan.exit_to is not None else []

    # -- the exit ---------------------------------------------------------------------------------------
    def exit_open(self) -> bool:
        """The next cell has room in the buffer (and has said it listens)."""
        if self.plan.exit_to is None:
            return False
        with self._lock:
            taken = self._taken_downstream
        return taken is not None and self._handed - taken < self.plan.capacity

    def blocked(self) -> bool:
        return self.plan.exit_to is not None and not self.exit_open()

    def in_buffer(self) -> int | None:
        with self._lock:
            taken = self._taken_downstream
        return None if taken is None else self._handed - taken

    def stored_record(self, slot: int) -> str | None:
        """The record of the part lying in storage slot `slot`: the last one finished there and not
        handed over since (the storage is a stack, `skills.quality.stored_part`)."""
        found = self._query("SELECT id FROM parts WHERE station = ? AND status = 'done' AND destination = ? AND "
                            "id NOT IN (SELECT record FROM handoffs) ORDER BY finished_wall DESC, id DESC LIMIT 1",
                            (self.records.station, f"storage:{slot}"))
        return str(found[0][0]) if found else None

    def hand_over(self, record: str, now: float) -> str:
        """The part of `record` is at the exit: the handoff row, the record's step and the message to the
        next cell, in one transaction. Returns the line's part id."""
        down = self.plan.exit_to
        if down is None:
            raise CellError(f"cell {self.plan.cell} has no next cell to hand parts over to")
        found = self._query("SELECT part_type, data FROM parts WHERE id = ?", (record,))
        if not found:
            raise CellError(f"part {record}: no such record in {self.records.path}")
        part_type = found[0][0]
        data = json.loads(found[0][1]) if found[0][1] else {}
        part = str(data.get("part") or line_part_id(self.plan.cell, record))
        wall = time.time()
        source = {"cell": self.plan.cell, "station": self.station, "database": str(self.records.path),
                  "record": record}
        with self.records.transaction() as db:
            cur = db.execute("INSERT INTO handoffs (part, record, to_cell, wall, station_time) VALUES (?, ?, ?, ?, ?)",
                             (part, record, down, wall, now))
            seq = int(cur.lastrowid or 0)
            db.execute("INSERT INTO steps VALUES (?, ?, ?, ?, ?, ?)",
                       (record, "handed_over", f"cell:{down}", wall, now, json.dumps({"part": part, "seq": seq})))
            payload = {"part": part, "type": part_type, "seq": seq, "from": source, "to": down,
                       "wall": wall, "station_time": now}
            db.execute("INSERT INTO outbox (topic, payload, retain, wall) VALUES (?, ?, 0, ?)",
                       (handoff_topic(self.plan.line, self.plan.cell), json.dumps(payload), wall))
        self._handed += 1
        return part

    def _hand_over_left_at_exit(self) -> list[str]:
        """Hand over what the last run left at the exit: a part it finished there as accepted (a
        destination other than the storage) and stopped before handing over, killed in the ticks between
        the record's finish and `HandOver` (trees/qc_line.xml HandOff). The record says the part was put
        down at the exit, the downstream cell collects from there, and a part nobody hands over would be
        lost to the line. Only when the last run handed parts over to the same cell, and only its parts:
        an older accepted part not handed over is history (a run before this cell was in a line), not a
        part at the exit. Returns the records handed over."""
        last = self._query("SELECT run_id, json_extract(COALESCE(info, '{}'), '$.hands_over_to') FROM runs "
                           "WHERE station = ? AND run_id != ? ORDER BY started_wall DESC LIMIT 1",
                           (self.records.station, self.records.run_id))
        if not last or last[0][1] != self.plan.exit_to:
            return []
        left = self._query("SELECT id, finished_station FROM parts WHERE station = ? AND run_id = ? AND "
                           "status = 'done' AND lower(verdict) = 'accept' AND destination NOT LIKE 'storage:%' "
                           "AND id NOT IN (SELECT record FROM handoffs) ORDER BY finished_wall, id",
                           (self.records.station, last[0][0]))
        handed = []
        for record, finished_at in left:
            try:
                part = self.hand_over(str(record), float(finished_at or 0.0))
            except (CellError, sqlite3.Error) as exc:   # its part id went over already (another record)
                log.error("%s: %s, finished at the exit by the last run, not handed over: %s", self.station,
                          record, exc)
                continue
            log.warning("%s: %s was finished at the exit by the last run, which stopped before handing it over: "
                        "handed over to cell %s now as %s", self.station, record, self.plan.exit_to, part)
            handed.append(str(record))
        return handed

    # -- the entry --------------------------------------------------------------------------------------
    def arrivals(self, now: float) -> list[Arrival]:
        """Parts that reached the entry since the last call (for the simulated world), oldest first."""
        rows = self._query("SELECT part, part_type, from_cell, received_station, received_run FROM inbox "
                           "WHERE status = 'waiting' ORDER BY rowid")
        out = []
        for part, part_type, up, at, run in rows:
            if part in self._given:
                continue
            if run == self.records.run_id and now < at + self.plan.upstream.get(up, 0.0):
                break   # first in, first out: the ones behind it are not there either
            self._given.add(part)
            out.append(Arrival(part, part_type))
        return out

    def waiting(self) -> int:
        return self._count("SELECT COUNT(*) FROM inbox WHERE status = 'waiting'", ())

    def take(self, *, location: str, now: float) -> tuple[str, str] | None:
        """The oldest part waiting at the entry becomes this station's: (record id, part id); None when
        none has arrived. The new record carries the part id and the upstream record."""
        rows = self._query("SELECT part, part_type, from_cell, source, received_station, received_run FROM inbox "
                           "WHERE status = 'waiting' ORDER BY rowid LIMIT 1")
        if not rows:
            return None
        part, part_type, up, source, at, run = rows[0]
        if run == self.records.run_id and now < at + self.plan.upstream.get(up, 0.0):
            return None

        def mark(db: sqlite3.Connection, record: str) -> None:
            db.execute("UPDATE inbox SET status = 'taken', record = ? WHERE part = ?", (record, part))

        record = self.records.begin(part_type=part_type, location=location, step="taken_over", also=mark,
                                    part=part, source=json.loads(source))
        self._busy.add(record)
        self._given.add(part)
        self._publish_buffer()
        return record, str(part)

    def starved(self) -> bool:
        """An entry with nothing arrived and no taken part in work."""
        if not self.plan.upstream or self._busy:
            return False
        rows = self._query("SELECT from_cell, received_station, received_run FROM inbox WHERE status = 'waiting' "
                           "ORDER BY rowid LIMIT 1")
        if not rows:
            return True
        up, at, run = rows[0]
        return run == self.records.run_id and self.records.clock is not None and \
            float(self.records.clock.now()) < at + self.plan.upstream.get(up, 0.0)

    def _finished(self, record: Any) -> None:
        if record is not None:
            self._busy.discard(record.id)

    def _publish_buffer(self) -> None:
        """The retained count of parts taken from each upstream cell (their exits' buffer level)."""
        if not self.plan.upstream:
            return
        taken = {up: self._count("SELECT COUNT(*) FROM inbox WHERE from_cell = ? AND status = 'taken'", (up,))
                 for up in self.plan.upstream}
        payload = {"cell": self.plan.cell, "taken": taken, "waiting": self.waiting(), "wall": time.time()}
        self.records.outbox_add(buffer_topic(self.plan.line, self.plan.cell), payload, retain=True)

    # -- the subscriber (its own thread) ------------------------------------------------------------------
    def start(self, broker: str) -> None:
        self._subscriber = _Subscriber(self, broker)
        self._subscriber.start()

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.close()
            self._subscriber = None

    def status(self) -> dict[str, Any]:
        sub = self._subscriber
        return {"next": self.plan.exit_to, "capacity": self.plan.capacity, "handed_over": self._handed,
                "in_buffer": self.in_buffer(), "exit_open": self.exit_open(), "upstream": list(self.plan.upstream),
                "waiting": self.waiting() if self.plan.upstream else 0, "received": self.received,
                "duplicates_dropped": self.duplicates, "subscribed": sub is not None and sub.subscribed,
                "handed_over_at_start": list(self.left_at_exit)}

    def _on_handoff(self, db: sqlite3.Connection, payload: dict[str, Any]) -> None:
        part = payload.get("part")
        up = (payload.get("from") or {}).get("cell")
        if not isinstance(part, str) or up not in self.plan.upstream or payload.get("to") != self.plan.cell:
            log.warning("handoff: ignored a message that is not a part for cell %s: %.200s", self.plan.cell, payload)
            return
        now = float(self.records.clock.now()) if self.records.clock is not None else 0.0
        cur = db.execute("INSERT OR IGNORE INTO inbox VALUES (?, ?, ?, ?, ?, ?, ?, ?, 'waiting', NULL)",
                         (part, up, payload.get("seq"), payload.get("type"), json.dumps(payload.get("from")),
                          time.time(), now, self.records.run_id))
        if cur.rowcount == 0:
            self.duplicates += 1
            log.info("handoff: part %s from %s again (seq %s): dropped", part, up, payload.get("seq"))
        else:
            self.received += 1

    def _on_buffer(self, payload: dict[str, Any]) -> None:
        taken = (payload.get("taken") or {}).get(self.plan.cell)
        if isinstance(taken, int):
            with self._lock:
                self._taken_downstream = taken

    def _subscribed(self) -> None:
        self._publish_buffer()

    # -- helpers ----------------------------------------------------------------------------------------
    def _query(self, sql: str, args: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
        with self.records.transaction() as db:
            return list(db.execute(sql, args).fetchall())

    def _count(self, sql: str, args: tuple[Any, ...]) -> int:
        return int(self._query(sql, args)[0][0] or 0)


class _Subscriber:
    """One paho client on its own thread: the upstream cells' handoffs into the inbox, the next cell's
    buffer counts. A persistent session (the broker queues QoS 1 messages while the cell is away); a
    lost broker is reconnected, 0.2 s doubling to 5 s."""

    def __init__(self, handoff: Handoff, broker: str) -> None:
        from cell.plant.settings import check_broker_url

        self.handoff = handoff
        self.host, self.port = check_broker_url(broker)
        parts = urlsplit(broker)
        self.username = unquote(parts.username) if parts.username else None
        self.password = unquote(parts.password) if parts.password else None
        plan = handoff.plan
        self.client_id = f"cell-{plan.line}-{plan.cell}-handoff"
        self.topics = [handoff_topic(plan.line, up) for up in plan.upstream]
        if plan.exit_to is not None:
            self.topics.append(buffer_topic(plan.line, plan.exit_to))
        self.subscribed = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="handoff", daemon=True)
        self._db: sqlite3.Connection | None = None

    def start(self) -> None:
        self._thread.start()

    def close(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        import paho.mqtt.client as paho

        self._db = sqlite3.connect(str(self.handoff.records.path), timeout=5.0, isolation_level=None)
        self._db.execute("PRAGMA busy_timeout=5000")
        delay = RETRY_FIRST_S
        try:
            while not self._stop.is_set():
                client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id=self.client_id, clean_session=False,
                                     protocol=paho.MQTTv311, reconnect_on_failure=False)
                if self.username is not None:
                    client.username_pw_set(self.username, self.password)
                client.on_connect = self._on_connect
                client.on_subscribe = self._on_subscribe
                client.on_message = self._on_message
                try:
                    client.connect(self.host, self.port, keepalive=KEEPALIVE_S)
                except OSError:
                    self._stop.wait(delay)
                    delay = min(delay * 2, RETRY_MAX_S)
                    continue
                delay = RETRY_FIRST_S
                while not self._stop.is_set():
                    if client.loop(timeout=0.05) != paho.MQTT_ERR_SUCCESS:
                        break
                self.subscribed = False
                with contextlib.suppress(Exception):   # a broker already gone: nothing to say goodbye to
                    client.disconnect()
                self._stop.wait(delay)
        finally:
            self._db.close()

    def _on_connect(self, client: Any, userdata: Any, flags: Any, reason: Any, props: Any) -> None:
        if reason.is_failure:
            log.warning("handoff: the broker refused %s: %s", self.client_id, reason)
            return
        client.subscribe([(t, 1) for t in self.topics])

    def _on_subscribe(self, client: Any, userdata: Any, mid: Any, reasons: Any, props: Any) -> None:
        self.subscribed = True
        log.info("handoff: cell %s subscribed to %s", self.handoff.plan.cell, ", ".join(self.topics))
        try:
            self.handoff._subscribed()
        except Exception as exc:   # the buffer count goes out with the next take
            log.warning("handoff: could not say the buffer count: %s", exc)

    def _on_message(self, client: Any, userdata: Any, message: Any) -> None:
        # paho acknowledges a QoS 1 message (PUBACK) after this returns: the inbox row is committed first.
        try:
            payload = json.loads(message.payload)
        except ValueError:
            log.warning("handoff: a message on %s is not JSON: dropped", message.topic)
            return
        if not isinstance(payload, dict):
            return
        if message.topic.endswith("/buffer"):
            self.handoff._on_buffer(payload)
            return
        db = self._db
        assert db is not None
        db.execute("BEGIN IMMEDIATE")
        try:
            self.handoff._on_handoff(db, payload)
        except BaseException:
            db.execute("ROLLBACK")
            raise
        db.execute("COMMIT")


def read_handoff_status(path: Path) -> dict[str, Any]:
    """Counts of a station database's handoff tables (for tests and benchmarks)."""
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        out: dict[str, Any] = {}
        for table in ("handoffs", "inbox"):
            try:
                out[table] = int(db.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])
            except sqlite3.Error:
                out[table] = 0
        return out
    finally:
        db.close()
