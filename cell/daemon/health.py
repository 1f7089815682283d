"""Device health, polled every tick: each device's standing fault, and which ones are new or gone.

`Device.fault()` is cheap and never blocks (the interface promises it: adapters report what their
reader threads last saw), so the tick thread can ask every device on every tick. A fault that appears
(or changes) is returned once by `poll()` so the controller raises one alarm for it; while it stands,
it is a *cause still present* and Clear and Reset are refused.

Robots are also asked whether they move (`Robot.state()`, as cheap): a robot halted mid-move brakes
for a moment and refuses a new move until it stands still, so a station that rests (Held, Stopped,
Idle, ...) is not ready to go back toward production while one of its robots still moves.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from devices.base import Device, DeviceFault
from devices.interfaces import Robot


@dataclass(frozen=True)
class HealthChange:
    role: str
    fault: DeviceFault | None        # None: the fault that stood has gone
    previous: DeviceFault | None


class DeviceHealth:
    def __init__(self, devices: Mapping[str, Device]) -> None:
        # Aliases (io = "robot") are one device: poll it once, under its first role, and report it
        # under every role (a page or a supervisor looks a device up by the role its tree uses).
        self._devices: list[tuple[str, Device]] = []
        self._first_role: dict[str, str] = {}
        first: dict[int, str] = {}
        for role, device in devices.items():
            if id(device) not in first:
                first[id(device)] = role
                self._devices.append((role, device))
            self._first_role[role] = first[id(device)]
        self._robots = [(role, device) for role, device in self._devices if isinstance(device, Robot)]
        self.standing: dict[str, DeviceFault] = {}

    @property
    def roles(self) -> list[str]:
        return [role for role, _ in self._devices]

    def poll(self) -> list[HealthChange]:
        """Ask every device for its fault; the changes since the last poll."""
        changes: list[HealthChange] = []
        for role, device in self._devices:
            try:
                fault = device.fault()
            except Exception as exc:  # a broken health check is itself a fault of that device
                fault = DeviceFault(role, f"its health check raised {type(exc).__name__}: {exc}",
                                    code="health_check")
            previous = self.standing.get(role)
            if fault is None:
                if previous is not None:
                    del self.standing[role]
                    changes.append(HealthChange(role, None, previous))
            elif previous is None or (previous.code, previous.reason) != (fault.code, fault.reason):
                self.standing[role] = fault
                changes.append(HealthChange(role, fault, previous))
        return changes

    def causes(self) -> list[str]:
        """One sentence per standing fault, for a refused Clear or Reset."""
        return [f"{fault.device}: {fault.reason} ({fault.code})" for fault in self.standing.values()]

    def motion_causes(self) -> list[str]:
        """One sentence per robot in motion now (asked now, not at the last poll: a command is applied
        before this tick's poll, and a move that ended last tick must not block it). A robot with a
        standing fault is a cause already, and its last report of motion may be stale (a lost link)."""
        return [f"{role}: still moving (it has not come to rest since it was halted)"
                for role, robot in self._robots if role not in self.standing and _moves(robot)]

    def to_json(self) -> dict[str, dict[str, str] | None]:
        """Every role's standing fault or None, an alias's being its device's (the same object)."""
        found: dict[str, dict[str, str] | None] = {}
        for role, polled_as in self._first_role.items():
            fault = self.standing.get(polled_as)
            found[role] = None if fault is None else {"code": fault.code, "reason": fault.reason}
        return found


def _moves(robot: Robot) -> bool:
    try:
        return bool(robot.state().moving)
    except Exception:   # its fault() says what is wrong; a robot that cannot tell is not known to move
        return False
