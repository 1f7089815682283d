"""The interface a sorting-line skill uses to command one slave arm controller.

A slave arm (paper 002, section III: a three-joint arm at the end of a conveyor, run by an Arduino on
an RS485 Modbus RTU bus) is told its joint angles and the type of the object to place; it reports
whether it is still moving and whether its conveyor's proximity sensor sees an object.

The rules of `devices.interfaces` hold: writes return an `OpStatus` at once (a refused write, such as
an angle out of range, returns an already-failed status); `status()` and `proximity()` return the
latest polled value at once and never wait on the wire; a unit that stopped answering is reported
through `fault()`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from devices.base import DeviceFault, OpStatus


@dataclass(frozen=True, slots=True)
class BusExchange:
    """One acknowledged request on the bus: what went out, what came back, and how long it took.

    `request` and `response` are the RTU frames (address, PDU, CRC) of the last attempt; `attempts`
    counts the tries it took (1 = no retry); `round_trip_s` is wall time from sending the request to
    decoding the response, of the last attempt.
    """

    unit: int
    function: int
    request: bytes
    response: bytes
    attempts: int
    round_trip_s: float


@dataclass(frozen=True, slots=True)
class SlaveStatus:
    """What the master last knew about a slave arm's motion.

    ``known`` is false until the first status read answered. After an acknowledged joint-angle write
    ``busy`` is true until a status read sent *after* that write reports the arm idle, so a skill
    that waits for ``done`` after its write can never see the idle state from before it.
    ``read_at`` is the station clock time of the read (or of the write) the value comes from.
    """

    known: bool = False
    busy: bool = False
    read_at: float = float("-inf")

    @property
    def done(self) -> bool:
        return self.known and not self.busy


@runtime_checkable
class SlaveArm(Protocol):
    """One slave arm controller (one Modbus unit id) on a shared RTU bus."""

    name: str     # the role skills use, e.g. ``conveyor_1``
    unit: int     # Modbus unit id (slave address) 1..247

    def write_angles(self, a1: float, a2: float, a3: float) -> OpStatus[BusExchange]:
        """Send the three joint angles in degrees (FC16); finishes when the slave acknowledges."""
        ...

    def write_type(self, code: str) -> OpStatus[BusExchange]:
        """Send the object type, one ASCII character (FC06); finishes when the slave acknowledges."""
        ...

    def status(self) -> SlaveStatus:
        """Latest polled motion status; never waits."""
        ...

    def proximity(self) -> bool:
        """Latest polled proximity sensor of this arm's conveyor (False until first read)."""
        ...

    def fault(self) -> DeviceFault | None:
        """The standing fault of this unit (or of the whole bus), None while it answers."""
        ...
