"""A skill that grabs both cameras of a stereo pair, without blocking a tick, then works on the two frames."""

from __future__ import annotations

from cell.tree.skill import Skill
from cell.tree.status import RUNNING, Status
from devices.base import OpStatus
from devices.interfaces import Frame


class StereoGrab(Skill):
    """Starts a grab on the `left` and `right` camera devices in ``initialise`` and polls both until
    ``timeout_ms`` (an input port the subclass declares); a camera fault is an alarm. Subclasses declare
    the two camera device ports and implement `use_pair`."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.grabs: list[OpStatus[Frame]] = []
        self.deadline = 0.0

    def initialise(self) -> None:
        super().initialise()
        self.deadline = self.clock.now() + self.get_input("timeout_ms") / 1000.0
        self.grabs = [self.dev("left").grab(), self.dev("right").grab()]

    def update(self) -> Status:
        if not all(g.done for g in self.grabs):
            if self.clock.now() > self.deadline:
                return self.fail(f"no frame from both cameras within {self.get_input('timeout_ms')} ms")
            return RUNNING
        for grab in self.grabs:
            if grab.error is not None:
                return self.fault(grab.error)
        left, right = (g.result for g in self.grabs)
        return self.use_pair(left, right)

    def use_pair(self, left: Frame, right: Frame) -> Status:
        raise NotImplementedError
