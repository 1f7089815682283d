"""Test-only skills that write part records, for the daemon's tests (a station needs parts with records
to show that a kill -9 loses no finished record and reports the interrupted one). Their names start with
DaemonTest so that they never clash with a real skill.

They reach the daemon subprocess the way a user's own skill package does: through the ``cell.skills``
entry-point group, declared in the ``daemon_test_skills-1.0.dist-info`` next to this file, which the
tests put on the subprocess's PYTHONPATH. No patching of the daemon.
"""

from __future__ import annotations

from typing import Any

from cell.records import PartRecords
from cell.tree.node import NodeError
from cell.tree.ports import STR, InputPort, OutputPort
from cell.tree.skill import Skill
from cell.tree.status import SUCCESS, Status


class RecordsSkill(Skill):
    def records(self) -> PartRecords:
        records = self.ctx.services.records
        if records is None:
            raise NodeError(self, "this skill needs the station's part records (run it under the daemon)")
        return records


class DaemonTestBegin(RecordsSkill):
    """Open the record of a new part (committed at once)."""

    ASYNC = False
    PORTS = (InputPort("part_type", STR, "block", "what the part is"),
             OutputPort("part_id", STR, None, "the new record's id"))

    def update(self) -> Status:
        self.set_output("part_id", self.records().begin(part_type=self.get_input("part_type"),
                                                            location="source"))
        return SUCCESS


class DaemonTestStep(RecordsSkill):
    """One completed step of the part: where it is now."""

    ASYNC = False
    PORTS = (InputPort("part_id", STR, description="the part"), InputPort("step", STR, description="the step"),
             InputPort("location", STR, description="where the part is now"))

    def update(self) -> Status:
        self.records().step(self.get_input("part_id"), self.get_input("step"),
                            location=self.get_input("location"))
        return SUCCESS


class DaemonTestFinish(RecordsSkill):
    """The part's fate is known: commit its final record."""

    ASYNC = False
    PORTS = (InputPort("part_id", STR, description="the part"), InputPort("verdict", STR, "accept", "verdict"),
             InputPort("destination", STR, "place", "where it ended"))

    def update(self) -> Status:
        self.records().finish(self.get_input("part_id"), verdict=self.get_input("verdict"),
                              reasons=[], destination=self.get_input("destination"))
        return SUCCESS


def register(registry: Any) -> None:
    for cls in (DaemonTestBegin, DaemonTestStep, DaemonTestFinish):
        registry.register(cls, origin="daemon_test_skills")
