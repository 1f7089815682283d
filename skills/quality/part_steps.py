"""Small skills that tell the part record (`cell.records`) what happened to the part in hand.

- `RecordPartStep`: a step done and where the part is now (picked: in the gripper).
- `FinishPart`: the part is down where its verdict sent it: its record is finished (committed at
  once, so a kill a moment later loses nothing).
- `PartLost`: after a carry failed: if the vacuum sensor says the part is gone, an alarm and the
  record's last known place becomes ``dropped``; the record stays unfinished (a dropped part has no
  quality fate, so it is reported *interrupted* when the run ends or the station restarts, for the
  operator to pick up). Always FAILURE: the cycle cannot go on.

Each also publishes a ``part`` telemetry event. Without a record database (a tree tried with ``cell
tick``) they only log.
"""

from __future__ import annotations

from typing import Any, ClassVar

from cell.errors import CellError
from cell.tree.ports import ANY, STR, DevicePort, InputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import FAILURE, SUCCESS, Status
from devices.interfaces import VacuumGripper


class _PartSkill(Skill):
    ASYNC = False

    def part_id(self) -> str:
        return str(self.get_input("part_id")) if self.has_input("part_id") else ""

    def publish(self, step: str, location: str, **extra: Any) -> None:
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("part", part_id=self.part_id(), step=step, location=location, **extra)

    def record(self, action: str, *args: Any, **kwargs: Any) -> bool:
        """Call `records.<action>`; False (and a warning) when there is no such part in progress."""
        records = self.ctx.services.records
        if records is None:
            return True
        try:
            getattr(records, action)(*args, **kwargs)
        except CellError as exc:
            self.log(f"part record: {exc}", "warning")
            return False
        return True


class RecordPartStep(_PartSkill):
    """Record that the part `part_id` went through `step` and is now at `location`."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("part_id", STR, "", "the part's record id"),
        InputPort("step", STR, description="the step done (picked, ...)"),
        InputPort("location", STR, description="where the part is now (feeder, gripper, ...)"),
    )

    def update(self) -> Status:
        part_id, step, location = self.part_id(), self.get_input("step"), self.get_input("location")
        if part_id:
            self.record("step", part_id, step, location=location)
        self.publish(step, location)
        return SUCCESS


class FinishPart(_PartSkill):
    """The part is where its verdict sent it: finish its record (verdict, reasons, destination)."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("part_id", STR, "", "the part's record id"),
        InputPort("verdict", STR, description="accept or reject"),
        InputPort("reasons", ANY, description="reason codes (a list of text)"),
        InputPort("destination", STR, description="where the part was put: storage:K or reject_bin"),
    )

    def update(self) -> Status:
        part_id, verdict, destination = self.part_id(), self.get_input("verdict"), self.get_input("destination")
        reasons = self.get_input("reasons")
        if isinstance(reasons, list | tuple):
            reasons = [str(r) for r in reasons]
        else:
            reasons = [str(reasons)] if reasons else []
        if part_id and self.record("finish", part_id, verdict=verdict, reasons=reasons, destination=destination):
            self.log(f"{part_id}: {verdict} -> {destination}")
        self.publish("done", destination, verdict=verdict, reasons=reasons)
        return SUCCESS


class PartLost(_PartSkill):
    """After a failed carry: the part gone from the cup -> an alarm (part_dropped) and the record's place
    becomes ``dropped``. Always FAILURE."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("part_id", STR, "", "the part's record id"),
        InputPort("during", STR, "the carry", "what the robot was doing, for the alarm"),
    )
    DEVICES: ClassVar[tuple[DevicePort, ...]] = (DevicePort("gripper", VacuumGripper, "the vacuum gripper"),)

    def update(self) -> Status:
        gripper: VacuumGripper = self.dev("gripper")
        if gripper.part_detected():
            return self.fail(f"{self.get_input('during')} failed with the part still held")
        reason = f"part dropped during {self.get_input('during')}: the vacuum sensor lost it"
        self.raise_alarm(getattr(gripper, "name", "gripper"), reason, code="part_dropped", alarm_class="abort")
        part_id = self.part_id()
        if part_id:
            self.record("step", part_id, "dropped", location="dropped")
        self.publish("dropped", "dropped")
        self.fail(reason)
        return FAILURE
