"""A vacuum gripper driven through digital I/O: an ejector on an output, a vacuum switch on an input.

The QC station's piCOBOT (Piab, paper section 3) is a compressed-air ejector: one digital signal
switches the vacuum on, and its vacuum sensor closes a digital input while a part seals the cup.
So the gripper needs nothing but a `DigitalIO`: the UR adapter's tool outputs on the shop floor, the simulated
UR5's in a test. Which signals are used is configuration.
"""

from __future__ import annotations

from devices.base import DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, VacuumGripper
from devices.kinds import DeviceKind


class IOVacuumGripper:
    """`devices.interfaces.VacuumGripper` over any `DigitalIO`.

    `output` switches the ejector (``active_high``: true means vacuum on); `sensor` reads the vacuum
    switch (true while a part is held). The I/O device's lifecycle belongs to its
    owner (the robot): `connect` only checks the signals exist and `close` switches nothing off.
    """

    def __init__(self, name: str, io: DigitalIO, *, output: str = "tool_out0", sensor: str = "tool_in0",
                 active_high: bool = True) -> None:
        self.name = name
        self.io = io
        self.output = output
        self.sensor = sensor
        self.active_high = active_high
        self._commanded = False
        self._checked = False

    def connect(self, timeout_s: float) -> None:
        signals = self.io.signals()
        for signal, direction in ((self.output, "out"), (self.sensor, "in")):
            if signals.get(signal) != direction:
                found = signals.get(signal)
                raise DeviceFault(self.name, f"{self.io.name} has no {'output' if direction == 'out' else 'input'} "
                                             f"{signal!r}" + (f" ({signal} is an {found}put)" if found else ""),
                                  code="unknown_signal")
        self._checked = True

    def close(self) -> None:
        self._checked = False

    def fault(self) -> DeviceFault | None:
        # The I/O device's own link is its owner's to report; a cup on a robot that is not
        # connected yet is not faulted itself (`cell devices check` checks them one by one).
        fault = self.io.fault()
        if fault is not None and fault.code != "not_connected":
            return DeviceFault(self.name, f"its I/O ({self.io.name}) is faulted: {fault.reason}", code=fault.code)
        return None

    def set_vacuum(self, on: bool) -> OpStatus[None]:
        if not self._checked:
            return OpStatus.failed(DeviceFault(self.name, "not connected", code="not_connected"),
                                   f"vacuum {'on' if on else 'off'}")
        self._commanded = bool(on)
        return self.io.write(self.output, bool(on) == self.active_high)

    def vacuum_commanded(self) -> bool:
        return self._commanded

    def part_detected(self) -> bool:
        return self.io.read(self.sensor)


def build(ctx: BuildContext) -> IOVacuumGripper:
    """Factory for ``kind = "io_vacuum"``: keys ``io`` (the role of the device whose signals it uses,
    default ``robot``), ``output`` (default ``tool_out0``), ``sensor`` (default ``tool_in0``),
    ``active_high`` (default true)."""
    p = ctx.params
    role = p.get_str("io", "robot")
    output = p.get_str("output", "tool_out0")
    sensor = p.get_str("sensor", "tool_in0")
    active_high = p.get_bool("active_high", True)
    p.finish()
    io = ctx.device(role)
    if not isinstance(io, DigitalIO):
        raise p.error("io", f"device '{role}' has no digital signals (it is a {type(io).__name__})")
    signals = io.signals()
    for key, signal, direction in (("output", output, "out"), ("sensor", sensor, "in")):
        if signals.get(signal) != direction:
            names = ", ".join(n for n, d in signals.items() if d == direction)
            raise p.error(key, f"'{signal}' is not an {direction}put of '{role}' ({direction}puts: {names})")
    return IOVacuumGripper(ctx.role, io, output=output, sensor=sensor, active_high=active_high)


KIND = DeviceKind("io_vacuum", build=build, simulated_as="simulate_vacuum", provides=(VacuumGripper,))
