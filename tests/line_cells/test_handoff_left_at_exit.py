"""A part the last run finished at the exit and did not hand over (killed between FinishPart and HandOver)
is handed over at the next start, once; stored, rejected and older parts are not (cell.line.handoff)."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

from cell.line.handoff import Handoff, HandoffPlan
from cell.records import PartRecords

PLAN = HandoffPlan(line="l", cell="qc", exit_to="amr", capacity=3, upstream={})


def _finished(records: PartRecords, verdict: str, destination: str) -> str:
    part = records.begin(part_type="cube", location="feeder")
    records.finish(part, verdict=verdict, reasons=[], destination=destination)
    return part


def _rows(db: Path, sql: str) -> list[tuple[object, ...]]:
    with sqlite3.connect(db) as con:
        return con.execute(sql).fetchall()


def test_the_part_the_last_run_left_at_the_exit_is_handed_over_at_start_and_only_it(tmp_path: Path) -> None:
    db = tmp_path / "qc.sqlite"
    older = PartRecords(db, "ur5", sim=True)           # a run before this cell was in a line: no handoff
    history = _finished(older, "accept", "amr")
    older.close()
    other = PartRecords(db, "ur5", sim=True)           # a run handing over to another cell
    Handoff(HandoffPlan(line="l", cell="qc", exit_to="pack", capacity=3, upstream={}), other, "ur5")
    elsewhere = _finished(other, "accept", "pack")
    other.close()
    first = PartRecords(db, "ur5", sim=True)
    Handoff(PLAN, first, "ur5")
    handed = _finished(first, "accept", "amr")
    Handoff(PLAN, first, "ur5").hand_over(handed, 1.0)  # the ordinary way: finished, then handed over
    left = _finished(first, "accept", "amr")           # finished, then the kill came before HandOver
    stored = _finished(first, "accept", "storage:2")   # in storage: handed over when it comes out
    rejected = _finished(first, "reject", "reject_bin")
    first.close()

    again = PartRecords(db, "ur5", sim=True)
    restarted = Handoff(PLAN, again, "ur5")
    assert restarted.left_at_exit == [left]
    assert restarted.status()["handed_over_at_start"] == [left]
    by_record = {r: p for p, r in _rows(db, "SELECT part, record FROM handoffs")}
    assert set(by_record) == {handed, left}
    assert not {history, elsewhere, stored, rejected} & set(by_record)
    (payload,) = [json.loads(str(p)) for (p,) in _rows(db, "SELECT payload FROM outbox WHERE topic LIKE '%handoff'")
                  if json.loads(str(p))["from"]["record"] == left]
    assert payload["to"] == "amr" and payload["part"] == by_record[left]
    assert _rows(db, f"SELECT step FROM steps WHERE part_id = '{left}' AND step = 'handed_over'") == [("handed_over",)]
    assert restarted.in_buffer() is None               # the downstream has not spoken yet: the exit stays closed
    again.close()

    once_more = PartRecords(db, "ur5", sim=True)       # handed over once: a second start hands nothing
    assert Handoff(PLAN, once_more, "ur5").left_at_exit == []
    assert len(_rows(db, "SELECT * FROM handoffs")) == 2
    once_more.close()
