"""`PartOnNozzle`: the check before a lifted component is dropped in the scrap bin.

The vacuum switch is the only thing that knows the nozzle still carries the part: after the way
over to the bin, and after a halt the vacuum was held through (a Hold while the part was carried).
A part that is gone was not dropped in the bin: it fell somewhere, maybe back on the board, and
its record must say so instead of ``removed``.
"""

from __future__ import annotations

from cell.tree.ports import STR, DevicePort, InputPort
from cell.tree.skill import ConditionSkill
from cell.tree.status import SUCCESS, Status
from devices.interfaces import VacuumGripper
from skills.pcb.procedure import FAILURE_PORT


class PartOnNozzle(ConditionSkill):
    """SUCCESS while the vacuum switch reads a part on the nozzle; FAILURE ``lost`` (on ``failure``, with
    ``location: unknown`` for the part record) otherwise."""

    PORTS = (InputPort("ref", STR, "{ref}", "the component carried, for the reason"), FAILURE_PORT)
    DEVICES = (DevicePort("gripper", VacuumGripper, "the nozzle's vacuum pick-up", default_role="vacuum"),)

    def update(self) -> Status:
        if self.dev("gripper").part_detected():
            return SUCCESS
        ref = self.get_input("ref") if self.has_input("ref") else "the component"
        reason = (f"{ref} is not on the nozzle any more: it fell on the way (or while the station was held), "
                  "maybe onto the board; check the board and the cell")
        self.set_output("failure", {"step": self.name, "code": "lost", "reason": reason, "location": "unknown"})
        return self.fail(f"lost: {reason}")
