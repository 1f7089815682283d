"""The base class of skills: py-trees behaviours with typed ports, injected devices and a way to fail
with a reason a person can act on.

A skill declares ``PORTS`` (`cell.tree.ports`) and ``DEVICES`` (the interfaces it needs, by role) next
to its code, and implements py-trees' lifecycle: ``setup()`` (one-off checks of its devices and config;
raise `NodeError` and nothing starts), ``initialise()`` (start: send the goal), ``update()`` (poll,
never block), ``terminate(new_status)`` (``new_status is INVALID``: halted, stop what runs in the
outside world). It reaches its devices through ``self.device[name]`` and station services (alarms,
events, station config, part records) through ``self.ctx.services`` (`cell.services.Services`, typed);
never through module globals.
"""

from __future__ import annotations

from typing import Any

from cell.tree.node import Action, Condition, Node, NodeError
from cell.tree.status import FAILURE, Status
from devices.base import DeviceFault


class SkillBase(Node):
    """What `Skill` and `ConditionSkill` share."""

    failure_reason: str = ""

    def dev(self, name: str) -> Any:
        """The device injected for device port `name`."""
        try:
            return self.device[name]
        except KeyError:
            raise NodeError(self, f"no device for '{name}': run the tree in a station that has one") from None

    def station_table(self, name: str) -> Any:
        """A table of the station file (`devices.params.Params`), or None outside a station."""
        station = self.ctx.services.station
        return station.table(name) if station is not None else None

    def log(self, message: str, kind: str = "info") -> None:
        events = self.ctx.services.events
        if events is not None:
            events.log(self.path, message, kind)

    def raise_alarm(self, source: str, reason: str, *, code: str = "fault", alarm_class: str = "abort",
                    **data: Any) -> None:
        alarms = self.ctx.services.alarms
        if alarms is not None:
            alarms.raise_alarm(source, reason, code=code, alarm_class=alarm_class, node=self.path, **data)
        self.log(f"alarm {source}: {reason}", "alarm")

    def fail(self, reason: str) -> Status:
        """Return FAILURE with a reason (shown in status, events and the recording)."""
        self.failure_reason = reason
        self.feedback_message = reason
        # A condition that is false is an answer, often a normal branch ("already holding one" before
        # picking the next part): not a warning every cycle. A failure that ends the tree is named by
        # the run (`cell.run.cycles`), with the first alarm of that tick as its root cause.
        self.log(reason, "info" if self.KIND == "Condition" else "warning")
        return FAILURE

    def fault(self, fault: DeviceFault, *, alarm_class: str = "abort") -> Status:
        """A device fault: raise an alarm with the device, reason and code, then FAILURE."""
        self.raise_alarm(fault.device, fault.reason, code=fault.code, alarm_class=alarm_class)
        return self.fail(f"{fault.device}: {fault.reason}")


class Skill(SkillBase, Action):
    """A leaf that acts on the cell. Asynchronous by default: it starts something and polls it."""

    ASYNC = True

    def initialise(self) -> None:
        self.failure_reason = ""
        self.feedback_message = ""


class ConditionSkill(SkillBase, Condition):
    """A leaf that checks the cell (an input, the vacuum sensor); never RUNNING, no side effects."""

    def initialise(self) -> None:
        self.failure_reason = ""
