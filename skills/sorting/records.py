"""RecordPart: write a part's record as it goes (`cell.records.PartRecords`, the station's ``records``).

``action="begin"`` creates the record and writes its id to `part`; ``"step"`` records a completed step
and where the part is now; ``"finish"`` records its fate. Each call is committed at once, so a part is
never lost from the records when the process dies. A station run without records (a test, ``cell
tick``) skips the write and says so in the event log: the records are the station's, not the tree's.
"""

from __future__ import annotations

import sqlite3

from cell.errors import CellError
from cell.tree.ports import STR, InOutPort, InputPort
from cell.tree.skill import Skill
from cell.tree.status import SUCCESS, Status

ACTIONS = ("begin", "step", "finish")


class RecordPart(Skill):
    """Begin, step or finish a part's record (see the module docstring). A record that cannot be written
    fails the skill with the reason; no records service: SUCCESS without writing."""

    PORTS = (
        InputPort("action", STR, "step", "begin, step or finish"),
        InOutPort("part", STR, "{part}", "the part's record id (begin writes it)"),
        InputPort("step", STR, "", "the step's name (begin, step)"),
        InputPort("location", STR, "", "where the part is now"),
        InputPort("part_type", STR, "", "what the part is (begin, step)"),
        InputPort("verdict", STR, "", "the part's fate (finish)"),
        InputPort("destination", STR, "", "where it went (finish)"),
    )
    ASYNC = False   # a committed write, nothing that moves

    def update(self) -> Status:
        action = self.get_input("action")
        if action not in ACTIONS:
            return self.fail(f"action must be one of {', '.join(ACTIONS)}, got {action!r}")
        records = self.ctx.services.records
        if records is None:
            self.log(f"no part records in this run: {action} not recorded")
            if action == "begin":
                self.set_output("part", "")
            return SUCCESS
        location = self.get_input("location") or None
        part_type = self.get_input("part_type") or None
        try:
            if action == "begin":
                part = records.begin(part_type=part_type, location=location, step=self.get_input("step") or "started")
                self.set_output("part", part)
                return SUCCESS
            part = self.get_input("part")
            if not part:
                return SUCCESS          # begun in a run without records
            if action == "step":
                records.step(part, self.get_input("step") or "step", location=location, part_type=part_type)
            else:
                records.finish(part, verdict=self.get_input("verdict"), reasons=[],
                               destination=self.get_input("destination") or (location or ""))
        except (CellError, sqlite3.Error) as exc:
            return self.fail(f"part record {action}: {exc}")
        return SUCCESS
