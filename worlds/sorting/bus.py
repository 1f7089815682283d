"""The slave arms' RS485 line in ``--sim``: real pymodbus on both ends, kept in step with the world.

The world builds a `SimSlaveLine` (pymodbus RTU servers for the three slave controllers on the far
end of a pty null modem) and hands the station the real master, `SlaveArmBus`, on its near end, so
the master adapter, pymodbus' RTU framer and the serial port code all run in a simulated run.

The wire works in wall time and the station in simulated time, and a simulated run ticks as fast as
the CPU allows, so left alone the number of ticks a transaction takes would depend on the machine
and the same seed would not give the same run. `LockstepSlaveBus` keeps the two in step, once per
world step, without changing what the master does on the wire:

1. `settle_writes`: every write queued during the last tick is answered (or has failed) before the
   world's time moves, so the simulated controllers see each command at the time of the tick that
   sent it (their clock is `WorldTime`, which moves only in the world's step);
2. the world's time moves and the world updates the controllers (proximity sensors);
3. `settle_reads`: the master's polled view of every answering unit (busy, proximity) agrees with
   the controller's state at that time; a unit the world has silenced is waited for until the master
   reports its fault.

So a skill sees a write acknowledged on the tick after it sent it, and a slave's state change on the
tick it happens, on every machine. Each wait is bounded (``settle_limit_s``); a wait that runs out is
counted (`settle_timeouts`, in the world's summary) and the run goes on.

`FrameFaults` corrupts the next responses of one unit and one function code on the wire (a CRC error
the master must report with the unit and the function), on top of the line's own `LineFaults`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from typing import Any

from devices.base import Clock, OpStatus
from devices.modbus.master import BusSettings, SlaveArmBus
from devices.modbus.sim_slaves import RESPONSES, LineFaults, SimSlaveLine
from devices.modbus.slave_arm import BusExchange


class WorldTime:
    """The simulated controllers' clock: the world's time, moved only by the world's step."""

    simulated = True

    def __init__(self, start_s: float = 0.0) -> None:
        self.t = float(start_s)

    def now(self) -> float:
        return self.t


class FrameFaults:
    """The null modem's manipulator: the line's `LineFaults`, plus corruption by unit and function."""

    def __init__(self, inner: LineFaults) -> None:
        self.inner = inner
        self._lock = threading.Lock()
        self._corrupt: list[tuple[int, int, str]] = []     # (unit, function, direction), one per frame
        self.corrupted = 0

    def corrupt_next(self, unit: int, function: int, count: int = 1, direction: str = RESPONSES) -> None:
        """Flip bits in the middle of the next `count` frames of `unit` with `function` in `direction`."""
        with self._lock:
            self._corrupt.extend([(unit, function, direction)] * count)

    def __call__(self, direction: str, data: bytes) -> bytes:
        out = self.inner(direction, data)
        if len(out) < 4:
            return out
        with self._lock:
            for i, (unit, function, d) in enumerate(self._corrupt):
                # An exception response carries the function code with bit 7 set.
                if d == direction and out[0] == unit and out[1] & 0x7F == function:
                    del self._corrupt[i]
                    self.corrupted += 1
                    frame = bytearray(out)
                    frame[len(frame) // 2] ^= 0x5A
                    return bytes(frame)
        return out


class LockstepSlaveBus(SlaveArmBus):
    """The real master (`SlaveArmBus`) on a simulated line, kept in step with the world (module doc).

    It owns the line: `close()` closes the master, then the simulated controllers and the null modem.
    """

    def __init__(self, name: str, settings: BusSettings, units: Mapping[str, int], clock: Clock,
                 line: SimSlaveLine, *, settle_limit_s: float = 2.0) -> None:
        super().__init__(name, settings, units, clock)
        self.line = line
        self.settle_limit_s = settle_limit_s
        self.settle_timeouts = 0
        self._pending: list[OpStatus[BusExchange]] = []

    def submit(self, job: Any) -> OpStatus[BusExchange]:
        status = super().submit(job)
        if not status.done:
            self._pending.append(status)
        return status

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.line.close()

    # -- lockstep ---------------------------------------------------------------------------------
    def settle_writes(self) -> bool:
        """Wait until every queued transaction has finished; False if the bound ran out."""
        s = self.settings
        limit = s.timeout_s * (s.retries + 1) * max(1, len(self._pending)) + self.settle_limit_s
        ok = self._wait(lambda: all(status.done for status in self._pending), limit)
        self._pending = [status for status in self._pending if not status.done]
        return ok

    def settle_reads(self) -> bool:
        """Wait until the master's view of each unit matches its simulated controller; False if the
        bound ran out. Units in fault are not waited for, except a silenced one, until its fault shows."""
        s = self.settings
        limit = s.timeout_s * (s.retries + 1) + s.fault_poll_s + self.settle_limit_s
        ok = True
        for arm in self.arms().values():
            sim = self.line.arms.get(arm.unit)
            if sim is None:
                continue
            if not self.line.bus.answering(arm.unit):
                ok = self._wait(lambda a=arm: a.fault() is not None, limit) and ok
                continue

            def agrees(a: Any = arm, controller: Any = sim) -> bool:
                if a.fault() is not None:
                    return True            # faulted by the wire: it recovers on its own poll schedule
                status = a.status()
                return bool(status.known and status.busy == controller.busy()
                            and a.proximity() == controller.proximity())

            ok = self._wait(agrees, limit) and ok
        return ok

    def _wait(self, condition: Any, limit_s: float) -> bool:
        if self._thread is None:
            return True
        deadline = time.monotonic() + limit_s
        while not condition():
            if time.monotonic() >= deadline:
                self.settle_timeouts += 1
                return False
            time.sleep(0.0003)
        return True
