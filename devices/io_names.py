"""Named signals on another device's pins: what an end-effector's relays are called, wherever they are wired.

The PCB repair end-effector's hot-air relay, line-up lasers and vacuum valve hang on the SCARA
controller's outputs (ClearCore ``io0``..``io5``), its vacuum switch on an input. The station's tree
says ``hot_air`` and ``lasers``; which pin that is belongs to the wiring, so it is configuration::

    tool_io = { kind = "io_names", io = "robot", signals = { hot_air = "io1", lasers = "io2" } }

Reads and writes go straight to the underlying device; a name it does not map, or a pin the
underlying device does not have, is an error with both names in it.
"""

from __future__ import annotations

from collections.abc import Mapping

from devices.base import DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, Direction
from devices.kinds import DeviceKind


class NamedIO:
    """`devices.interfaces.DigitalIO` under the station's names, over another `DigitalIO`.

    The underlying device's lifecycle belongs to its owner (the robot): `connect` only checks that
    every mapped pin exists and `close` switches nothing.
    """

    def __init__(self, name: str, io: DigitalIO, names: Mapping[str, str]) -> None:
        if not names:
            raise ValueError("no signals to name")
        pins = list(names.values())
        doubled = sorted({p for p in pins if pins.count(p) > 1})
        if doubled:
            raise ValueError(f"pin(s) {', '.join(doubled)} named twice")
        self.name = name
        self.io = io
        self.names = dict(names)

    def connect(self, timeout_s: float) -> None:
        available = self.io.signals()
        for signal, pin in self.names.items():
            if pin not in available:
                raise DeviceFault(self.name, f"signal {signal!r} is wired to {pin!r}, which {self.io.name} does not "
                                             f"have (its signals: {', '.join(available)})", code="unknown_signal")

    def close(self) -> None:
        pass

    def fault(self) -> DeviceFault | None:
        return self.io.fault()

    def signals(self) -> Mapping[str, Direction]:
        available = self.io.signals()
        return {signal: available[pin] for signal, pin in self.names.items() if pin in available}

    def _pin(self, signal: str) -> str:
        try:
            return self.names[signal]
        except KeyError:
            raise KeyError(f"{self.name}: no signal {signal!r} (named: {', '.join(self.names)})") from None

    def read(self, signal: str) -> bool:
        return self.io.read(self._pin(signal))

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        if signal not in self.names:
            return OpStatus.failed(DeviceFault(self.name, f"no signal {signal!r} (named: {', '.join(self.names)})",
                                               code="unknown_signal"), f"write {signal}")
        return self.io.write(self.names[signal], value)


def build(ctx: BuildContext) -> NamedIO:
    """Factory for ``kind = "io_names"``: ``io`` (the role of the device whose pins are named, default
    ``robot``) and ``signals`` (a table: name = pin)."""
    p = ctx.params
    role = p.get_str("io", "robot")
    table = p.table("signals")
    names = {signal: table.get_str(signal) for signal in list(table.keys())}
    table.finish()
    p.finish()
    if not names:
        raise p.error("signals", "name at least one signal (name = \"pin\")")
    io = ctx.device(role)
    if not isinstance(io, DigitalIO):
        raise p.error("io", f"device '{role}' has no digital signals to name")
    try:
        return NamedIO(ctx.role, io, names)
    except ValueError as exc:
        raise p.error("signals", str(exc)) from None


# Signal names over another device: under --sim the same names over the simulated device.
KIND = DeviceKind("io_names", build=build, simulated_as="simulate_named_io", wraps=True, provides=(DigitalIO,))
