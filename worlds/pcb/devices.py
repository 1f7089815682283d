"""The PCB repair world's simulated devices: the flange camera, the tool I/O (hot-air gun and line-up
lasers as digital outputs) and the vacuum pick-up, each behind the cell's device interfaces.

They hold no state of their own: the world (`worlds.pcb.world.PcbWorld`) is the one model, so the
camera sees the part the vacuum lifted, and the hot air heats where the robot put the nozzle.
"""

from __future__ import annotations

from collections.abc import Mapping

from devices.base import DeviceFault, OpStatus
from devices.interfaces import Direction, Frame
from worlds.pcb.world import PcbWorld

HOT_AIR = "hot_air"
LASERS = "lasers"


class _WorldDevice:
    def __init__(self, name: str, world: PcbWorld) -> None:
        self.name = name
        self.world = world
        self._connected = False

    def connect(self, timeout_s: float) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def fault(self) -> DeviceFault | None:
        return None if self._connected else DeviceFault(self.name, "not connected", code="link_lost")


class SimPcbCamera(_WorldDevice):
    """The flange camera: each grab renders the world from the robot's current tool pose."""

    def __init__(self, name: str, world: PcbWorld) -> None:
        super().__init__(name, world)
        self._seq = 0

    def resolution(self) -> tuple[int, int]:
        return (self.world.config.camera.width, self.world.config.camera.height)

    def grab(self) -> OpStatus[Frame]:
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "grab while not connected", code="no_frame"), "grab")
        self._seq += 1
        frame = Frame(self.world.render(), self.world.clock.now(), self.name, self._seq)
        return OpStatus.finished(frame, "grab")

    def sim_set_exposure(self, exposure: float) -> None:
        self.world.set_exposure(exposure)


class SimPcbToolIO(_WorldDevice):
    """Digital outputs of the end-effector: ``hot_air`` (the gun's relay) and ``lasers``."""

    def signals(self) -> Mapping[str, Direction]:
        return {HOT_AIR: "out", LASERS: "out"}

    def read(self, signal: str) -> bool:
        if signal == HOT_AIR:
            return self.world.hot_air_on
        if signal == LASERS:
            return self.world.lasers_on
        raise KeyError(f"{self.name}: no signal {signal!r} (known: {HOT_AIR}, {LASERS})")

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "write while not connected", code="link_lost"))
        if signal == HOT_AIR:
            self.world.set_hot_air(bool(value))
        elif signal == LASERS:
            self.world.set_lasers(bool(value))
        else:
            return OpStatus.failed(DeviceFault(self.name, f"no output {signal!r} (known: {HOT_AIR}, {LASERS})",
                                               code="unknown_signal"))
        return OpStatus.finished(None, f"{signal}={int(bool(value))}")


class SimPcbVacuum(_WorldDevice):
    """The vacuum pick-up in the hot-air nozzle; its sensor sees a sealed or carried part."""

    def set_vacuum(self, on: bool) -> OpStatus[None]:
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "vacuum while not connected", code="link_lost"))
        self.world.set_vacuum(bool(on))
        return OpStatus.finished(None, f"vacuum={int(bool(on))}")

    def vacuum_commanded(self) -> bool:
        return self.world.vacuum_on

    def part_detected(self) -> bool:
        return self.world.part_detected()
