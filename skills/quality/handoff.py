"""The two ends of a part handoff between the cells of a line (`cell.line.handoff`, docs/line.md).

- `HandOver`: the part just put down at the cell's exit is the next cell's now: the handoff is
  written with its message to the next cell, in one transaction with the record's step.
- `TakeHandedPart`: the part at the entry is this station's: a new record carrying the line's part id
  and the upstream record it comes from.

A station that is not the end of a cell of a line (``cell run LINE`` runs every station in one
process, and the parts move through the shared world) has no handoff service: `HandOver` then only
logs, and `TakeHandedPart` succeeds with no record (``part_id`` empty: the part's record is the
station's that made it, as before). A station that enters parts into a line of cells (a handoff
service with no upstream cell) begins a record of its own for each.
"""

from __future__ import annotations

from typing import Any, ClassVar

from cell.errors import CellError
from cell.tree.ports import BOOL, INT, STR, InputPort, OutputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import RUNNING, SUCCESS, Status


class HandOver(Skill):
    """Hand the part at the exit over to the next cell. Its record is `part_id`, or, for a part taken
    back out of storage (`from_storage`), the last record finished into storage slot `slot`. RUNNING
    while the buffer to the next cell is full (the cell is blocked: PackML EquipmentBlocked)."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("part_id", STR, "", "the part's record id (empty for a part from storage)"),
        InputPort("from_storage", BOOL, False, "the part came out of the local storage"),
        InputPort("slot", INT, -1, "the storage slot it came from (StoredPart's slot)"),
        OutputPort("handed", STR, None, "the line's part id it went over as"),
    )
    ASYNC = False

    def update(self) -> Status:
        handoff = self.ctx.services.handoff
        if handoff is None or handoff.plan.exit_to is None:
            self.log("no next cell: the part stays in this process's line")
            return SUCCESS
        if not handoff.exit_open():
            return RUNNING
        from_storage = bool(self.get_input("from_storage"))
        record = "" if from_storage else str(self.get_input("part_id"))
        if from_storage:
            slot = int(self.get_input("slot"))
            record = handoff.stored_record(slot) or ""
            if not record:
                return self.fail(f"no record of a part in storage:{slot} that was not handed over yet")
        if not record:
            return self.fail("no part record to hand over (part_id is empty)")
        try:
            part = handoff.hand_over(record, float(self.ctx.clock.now()))
        except CellError as exc:
            return self.fail(str(exc))
        self.set_output("handed", part)
        self.log(f"{record}: handed over to cell {handoff.plan.exit_to} as {part}")
        return SUCCESS


class TakeHandedPart(Skill):
    """Take the part waiting at the entry (the oldest that arrived): its record begins here, with the
    line's part id and the upstream record. RUNNING until one has arrived."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("location", STR, "entry", "where the part is now"),
        InputPort("part_type", STR, "", "its type when no upstream cell says it"),
        OutputPort("part_id", STR, None, "its record id here"),
        OutputPort("part", STR, None, "the line's part id"),
    )
    ASYNC = False

    def update(self) -> Status:
        handoff = self.ctx.services.handoff
        records = self.ctx.services.records
        location = str(self.get_input("location"))
        if handoff is None or not handoff.plan.upstream:
            if records is None or handoff is None:
                self.set_output("part_id", "")
                self.set_output("part", "")
                return SUCCESS
            record = records.begin(part_type=str(self.get_input("part_type")) or None, location=location,
                                   step="taken_over")
            self.set_output("part_id", record)
            self.set_output("part", "")
            return SUCCESS
        taken: Any = handoff.take(location=location, now=float(self.ctx.clock.now()))
        if taken is None:
            return RUNNING
        record, part = taken
        self.set_output("part_id", record)
        self.set_output("part", part)
        self.log(f"{part}: taken over as {record}")
        return SUCCESS
