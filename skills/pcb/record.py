"""The part record of each component the station works on (`cell.records`, one record per component).

`NextComponent` starts the record; `RecordStep` commits what a step learnt as it happens (the aligned
position in ``located``, the laser depth in ``measurement``), so a run killed half-way still has it;
`RecordComponent` commits the component's fate: ``removed`` (to the scrap bin) or ``failed`` (left on
the board) with the failing step's reason code. ``cell run --sim`` grades these records against the
simulated truth (`worlds.pcb.score`).
"""

from __future__ import annotations

from typing import Any

from cell.errors import CellError
from cell.tree.ports import ANY, STR, InputPort
from cell.tree.skill import Skill
from cell.tree.status import SUCCESS, Status

VERDICTS = ("removed", "failed")


def _commit(skill: Skill, action: str, *args: Any, **kwargs: Any) -> None:
    """`records.<action>(...)`, when the station keeps records; a record that is not in progress (a
    tree tried without NextComponent) is a warning, not a reason to stop the station."""
    records = skill.ctx.services.records
    if records is None:
        return
    try:
        getattr(records, action)(*args, **kwargs)
    except CellError as exc:
        skill.log(f"part record: {exc}", "warning")


class RecordStep(Skill):
    """Commit one step of a component's record: its name, where the part is, and what was learnt."""

    PORTS = (
        InputPort("part_id", STR, "{part_id}", "the record (from NextComponent)"),
        InputPort("step", STR, description="the step's name: aligned, measured, lifted, ..."),
        InputPort("location", STR, "", "where the part is now (empty: unchanged)"),
        InputPort("located", ANY, None, "where it was found (an object, e.g. IBVSAlign's result)"),
        InputPort("measurement", ANY, None, "what was measured (an object, e.g. LaserDepth's result)"),
    )
    ASYNC = False

    def update(self) -> Status:
        located = self.get_input("located") if self.has_input("located") else None
        measurement = self.get_input("measurement") if self.has_input("measurement") else None
        _commit(self, "step", self.get_input("part_id"), self.get_input("step"),
                location=self.get_input("location") or None, located=located, measurement=measurement)
        return SUCCESS


class RecordComponent(Skill):
    """Commit a component's fate: ``removed`` or ``failed``, with the failing step's reason (``failure``)."""

    PORTS = (
        InputPort("part_id", STR, "{part_id}", "the record (from NextComponent)"),
        InputPort("ref", STR, "{ref}", "reference designator"),
        InputPort("package", STR, "{package}", "package name"),
        InputPort("verdict", STR, description="removed or failed"),
        InputPort("destination", STR, "", "where the part is now (default: scrap for removed; for failed, the "
                                           "failure's location, else board:REF)"),
        InputPort("failure", ANY, "{failure}", "why it failed: {step, code, reason} (the PCB skills write it)"),
    )
    ASYNC = False

    def setup(self, **kwargs: Any) -> None:
        if self.inputs["verdict"].is_literal and self.get_input("verdict") not in VERDICTS:
            from cell.tree.node import NodeError

            raise NodeError(self, f"verdict must be one of {', '.join(VERDICTS)}, got {self.get_input('verdict')!r}")

    def update(self) -> Status:
        verdict = self.get_input("verdict")
        ref = self.get_input("ref")
        failure = self.get_input("failure") if self.has_input("failure") else None
        failure = failure if isinstance(failure, dict) and failure else None
        reasons: list[str] = []
        if verdict != "removed":
            reasons = [str(failure.get("code", "failed"))] if failure else ["failed"]
        # A failed part stays on the board, unless the failing step knows better (a part lost from the nozzle).
        left_at = str(failure.get("location") or f"board:{ref}") if failure else f"board:{ref}"
        destination = self.get_input("destination") or ("scrap" if verdict == "removed" else left_at)
        data: dict[str, Any] = {"ref": ref, "package": self.get_input("package")}
        if failure:
            data["failure"] = failure
        _commit(self, "finish", self.get_input("part_id"), verdict=verdict, reasons=reasons, destination=destination,
                **data)
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("part", part_id=self.get_input("part_id"), step=verdict, location=destination)
        if failure:
            self.log(f"{ref}: {verdict} ({failure.get('step')}: {failure.get('code')}: {failure.get('reason')})",
                     "part")
        else:
            self.log(f"{ref}: {verdict}", "part")
        return SUCCESS
