"""A simulated vacuum gripper whose sensor reads true only when a part really seals the cup.

The gripper does not know parts; the world it belongs to does. It asks the world, through two
callbacks, which part is under the cup when the vacuum builds up (`pick`) and where a released part
lands (`release`). So the world always knows where every part is: in the gripper or wherever it
was put down. Vacuum takes `build_s` to seal and `release_s` to drop (a piCOBOT ejector needs a few
tens of ms). `sim_drop()` makes the cup lose its part (a leak, a bad grip), as a test injects.
"""

from __future__ import annotations

from collections.abc import Callable

from algo.geometry import Pose
from devices.base import Clock, DeviceFault, OpStatus
from devices.interfaces import VacuumGripper
from devices.kinds import DeviceKind


class SimVacuumGripper:
    """Implements `devices.interfaces.VacuumGripper` and `devices.base.Steppable`."""

    def __init__(self, clock: Clock, tool_pose: Callable[[], Pose], *,
                 pick: Callable[[Pose], str | None], release: Callable[[str, Pose], None],
                 name: str = "gripper", build_s: float = 0.05, release_s: float = 0.05) -> None:
        self.name = name
        self.clock = clock
        self.tool_pose = tool_pose
        self._pick = pick
        self._release = release
        self.build_s = build_s
        self.release_s = release_s
        self._commanded = False
        self._changed_at = clock.now()
        self._part: str | None = None
        self._pending: OpStatus[None] | None = None
        self._fault: DeviceFault | None = None

    # -- Device -----------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        pass

    def close(self) -> None:
        pass  # the vacuum stays as it is: a held part must not fall because a program stops

    def fault(self) -> DeviceFault | None:
        return self._fault

    # -- VacuumGripper ----------------------------------------------------------------------------
    def set_vacuum(self, on: bool) -> OpStatus[None]:
        if self._fault is not None:
            return OpStatus.failed(self._fault, "set vacuum")
        if on != self._commanded:
            self._commanded = on
            self._changed_at = self.clock.now()
        # The ejector valve switches at once; the sensor follows the physics in step().
        return OpStatus.finished(None, f"vacuum {'on' if on else 'off'}")

    def vacuum_commanded(self) -> bool:
        return self._commanded

    def part_detected(self) -> bool:
        return self._part is not None

    @property
    def held_part(self) -> str | None:
        return self._part

    # -- simulation -------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        elapsed = now - self._changed_at
        if self._commanded and self._part is None and elapsed >= self.build_s:
            self._part = self._pick(self.tool_pose())
            if self._part is None:
                # Nothing sealed the cup: keep trying while the vacuum is on (a part may be brought under it).
                self._changed_at = now
        elif not self._commanded and self._part is not None and elapsed >= self.release_s:
            part, self._part = self._part, None
            self._release(part, self.tool_pose())

    def sim_drop(self) -> str | None:
        """The cup loses its part now, wherever the tool is (the part falls below it)."""
        part, self._part = self._part, None
        if part is not None:
            self._release(part, self.tool_pose())
        return part

    def sim_fault(self, reason: str = "ejector air supply lost") -> None:
        self._fault = DeviceFault(self.name, reason, code="air_supply")

    def sim_clear_fault(self) -> None:
        self._fault = None


# Simulated only (no real adapter yet): a station names it and runs under --sim.
KIND = DeviceKind("vacuum_cup", simulated_as="simulate_vacuum", provides=(VacuumGripper,))
