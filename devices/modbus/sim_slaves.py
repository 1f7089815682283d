"""Simulated slave arm controllers: real pymodbus RTU servers on the far end of a null-modem cable.

`SimSlaveArm` is the state of one controller (paper 002, section III: three stepper joints, a
conveyor proximity sensor): the joints move towards the last angles written, at a joint speed, on
the injected clock. `SimSlaveBus` is one pymodbus `ModbusSerialServer` on one serial port that
serves several arms as unit ids, as the devices on one RS485 line answer only their own address; its
registers follow the same `RegisterMap` as the master, so the real master code, the real framer and
the real serial port code run in tests. `SimSlaveLine` puts a `NullModem` between the two and adds
fault injection on the wire: delay, drop or corrupt a frame, and a unit that goes silent.

Time for the arms comes only from the injected clock; the wire (ptys, pymodbus' timeouts) runs in
wall time, as a real bus does.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerType
from pymodbus.server import ModbusSerialServer
from pymodbus.simulator import DataType, SimData, SimDevice

from devices.base import Clock
from devices.modbus.registers import (
    FC_READ_DISCRETE_INPUTS,
    FC_READ_HOLDING_REGISTERS,
    FC_READ_INPUT_REGISTERS,
    JOINTS,
    ReadPoint,
    RegisterMap,
)
from devices.nullmodem import NullModem

REQUESTS = "a>b"    # master (port_a) to slaves (port_b)
RESPONSES = "b>a"

# pymodbus' simulator hands the action the block a function code addresses (SimDevice with four blocks).
_BLOCK_OF_FUNCTION = {1: "c", 5: "c", 15: "c", 2: "d", 3: "h", 6: "h", 16: "h", 23: "h", 4: "i"}
_BLOCK_OF_POINT = {FC_READ_DISCRETE_INPUTS: "d", FC_READ_HOLDING_REGISTERS: "h", FC_READ_INPUT_REGISTERS: "i"}


@dataclass(frozen=True, slots=True)
class ReceivedCommand:
    """A write the simulated controller accepted, for tests and the world to check."""

    at: float                      # clock time
    kind: str                      # "angles" or "type"
    angles_deg: tuple[float, ...] = ()
    type_code: str = ""


class SimSlaveArm:
    """One simulated slave arm controller: joint motion over time, busy/done, a proximity input.

    Joints move together (synchronised point-to-point) at ``joint_speed_deg_s`` on the slowest joint.
    A target outside ``joint_limits_deg`` is refused with Modbus exception 3 (illegal data value), and
    with ``reject_while_busy`` a new target during a move is refused with exception 6 (device busy).
    Thread-safe: the server thread reads it while a test or the world sets the proximity input.
    """

    def __init__(self, unit: int, clock: Clock, *, joint_speed_deg_s: float = 90.0,
                 joint_limits_deg: Sequence[tuple[float, float]] = ((-180.0, 180.0),) * JOINTS,
                 start_deg: Sequence[float] = (0.0,) * JOINTS, reject_while_busy: bool = False) -> None:
        if not 1 <= unit <= 247:
            raise ValueError(f"unit id must be 1..247, got {unit}")
        if not joint_speed_deg_s > 0:
            raise ValueError(f"joint speed must be positive, got {joint_speed_deg_s!r}")
        if len(joint_limits_deg) != JOINTS or len(start_deg) != JOINTS:
            raise ValueError(f"a slave arm has {JOINTS} joints")
        self.unit = unit
        self.clock = clock
        self.joint_speed_deg_s = float(joint_speed_deg_s)
        self.joint_limits_deg = tuple((float(lo), float(hi)) for lo, hi in joint_limits_deg)
        self.reject_while_busy = reject_while_busy
        self._lock = threading.Lock()
        self._from = tuple(float(a) for a in start_deg)
        self._to = self._from
        self._t0 = clock.now()
        self._t1 = self._t0
        self._type = ""
        self._proximity = False
        self._refusals: tuple[int, ExcCodes] = (0, ExcCodes.DEVICE_FAILURE)   # sim_refuse_commands
        self._commands: list[ReceivedCommand] = []

    # -- what the controller knows ----------------------------------------------------------------
    def angles(self) -> tuple[float, ...]:
        """Joint angles now (deg)."""
        with self._lock:
            return self._angles_at(self.clock.now())

    def target(self) -> tuple[float, ...]:
        with self._lock:
            return self._to

    def busy(self) -> bool:
        with self._lock:
            return self.clock.now() < self._t1

    def type_code(self) -> str:
        with self._lock:
            return self._type

    def proximity(self) -> bool:
        with self._lock:
            return self._proximity

    def commands(self) -> list[ReceivedCommand]:
        with self._lock:
            return list(self._commands)

    # -- test and world hooks ---------------------------------------------------------------------
    def sim_set_proximity(self, present: bool) -> None:
        """The conveyor's proximity sensor: an object arrived (True) or was taken (False)."""
        with self._lock:
            self._proximity = bool(present)

    def sim_refuse_commands(self, count: int = 1, code: int = int(ExcCodes.DEVICE_FAILURE)) -> None:
        """Answer the next `count` writes (angles or type) with Modbus exception `code` (4: slave device
        failure, 6: busy, ...), as a controller whose drive reports a fault would; 0 stops refusing."""
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count!r}")
        try:
            exc = ExcCodes(int(code))
        except ValueError:
            raise ValueError(f"{code!r} is not a Modbus exception code") from None
        with self._lock:
            self._refusals = (int(count), exc)

    def _refused(self) -> ExcCodes | None:
        with self._lock:
            count, exc = self._refusals
            if count <= 0:
                return None
            self._refusals = (count - 1, exc)
            return exc

    def step(self, now: float) -> None:
        """Nothing to integrate: motion is a function of the clock, computed when read."""

    # -- commands from the bus (server thread) ----------------------------------------------------
    def command_angles(self, degrees: Sequence[float]) -> ExcCodes | None:
        refused = self._refused()
        if refused is not None:
            return refused
        now = self.clock.now()
        for (lo, hi), deg in zip(self.joint_limits_deg, degrees, strict=True):
            if not lo <= deg <= hi:
                return ExcCodes.ILLEGAL_VALUE
        with self._lock:
            if self.reject_while_busy and now < self._t1:
                return ExcCodes.DEVICE_BUSY
            start = self._angles_at(now)
            target = tuple(float(d) for d in degrees)
            travel = max(abs(b - a) for a, b in zip(start, target, strict=True))
            self._from, self._to = start, target
            self._t0, self._t1 = now, now + travel / self.joint_speed_deg_s
            self._commands.append(ReceivedCommand(now, "angles", angles_deg=target))
        return None

    def command_type(self, code: str) -> ExcCodes | None:
        refused = self._refused()
        if refused is not None:
            return refused
        with self._lock:
            self._type = code
            self._commands.append(ReceivedCommand(self.clock.now(), "type", type_code=code))
        return None

    def _angles_at(self, now: float) -> tuple[float, ...]:
        if now >= self._t1 or self._t1 <= self._t0:
            return self._to
        s = (now - self._t0) / (self._t1 - self._t0)
        return tuple(a + (b - a) * s for a, b in zip(self._from, self._to, strict=True))


class _UnitRegisters:
    """The pymodbus simulator action of one unit: keeps its registers and its `SimSlaveArm` in step."""

    def __init__(self, arm: SimSlaveArm, registers: RegisterMap) -> None:
        self.arm = arm
        self.map = registers

    async def on_access(self, function_code: int, start_address: int, address: int, count: int,
                        registers: list[int], set_values: list[int] | list[bool] | None) -> ExcCodes | None:
        block = _BLOCK_OF_FUNCTION.get(function_code)
        if block is None:
            return ExcCodes.ILLEGAL_FUNCTION
        self._refresh(block, start_address, registers)
        if set_values is None or block != "h":
            return None
        written = {address + i: int(v) for i, v in enumerate(set_values)}
        first = self.map.angles_address
        angle_regs = range(first, first + JOINTS)
        touched = [a for a in angle_regs if a in written]
        if touched and len(touched) != JOINTS:
            return ExcCodes.ILLEGAL_VALUE            # joint angles are only written together
        if touched:
            result = self.arm.command_angles(self.map.decode_angles([written[a] for a in angle_regs]))
            if result is not None:
                return result
        if self.map.type_address in written:
            code = self.map.decode_type(written[self.map.type_address])
            if code is None:
                return ExcCodes.ILLEGAL_VALUE
            return self.arm.command_type(code)
        return None

    def _refresh(self, block: str, start_address: int, registers: list[int]) -> None:
        for point, value in ((self.map.status, self.arm.busy()), (self.map.proximity, self.arm.proximity())):
            if _BLOCK_OF_POINT[point.function] != block:
                continue
            if block == "d":
                # Bit blocks come packed 16 to a register (pymodbus simulator, bit addressing).
                index, bit = point.address // 16 - start_address, point.address % 16
                if 0 <= index < len(registers):
                    registers[index] = registers[index] | (1 << bit) if value else registers[index] & ~(1 << bit)
            else:
                index = point.address - start_address
                if 0 <= index < len(registers):
                    registers[index] = (registers[index] & ~point.mask) | (point.mask if value else 0)


def _device(unit: int, registers: RegisterMap, action: _UnitRegisters | None) -> SimDevice:
    """The four register blocks of one controller, exactly the addresses the map names."""
    points: dict[str, dict[int, ReadPoint]] = {"d": {}, "h": {}, "i": {}}
    for point in (registers.status, registers.proximity):
        points[_BLOCK_OF_POINT[point.function]].setdefault(point.address, point)
    coils = [SimData(0, values=False, datatype=DataType.BITS)]
    inputs = [SimData(a, values=False, datatype=DataType.BITS) for a in sorted(points["d"])] or [
        SimData(0, values=False, datatype=DataType.BITS)]
    holding = [SimData(registers.angles_address, values=[0] * JOINTS, datatype=DataType.REGISTERS),
               SimData(registers.type_address, values=0, datatype=DataType.REGISTERS)]
    holding += [SimData(a, values=0, datatype=DataType.REGISTERS, readonly=True) for a in sorted(points["h"])]
    input_regs = [SimData(a, values=0, datatype=DataType.REGISTERS, readonly=True)
                  for a in sorted(points["i"])] or [SimData(0, datatype=DataType.INVALID)]
    return SimDevice(unit, simdata=(coils, inputs, holding, input_regs),
                     action=action.on_access if action is not None else None)


class SimSlaveBus:
    """A pymodbus RTU server on one serial port, serving several simulated arms (one RS485 line).

    Units not in `arms` and units made silent with `sim_silence` do not answer at all, as on a real
    line (pymodbus would answer an unknown id with an exception; we drop that response on its way out).
    The server runs its own asyncio loop on a thread; `start` and `close` are bounded.
    """

    def __init__(self, port: str, arms: Iterable[SimSlaveArm], clock: Clock, *,
                 registers: RegisterMap | None = None, baud: int = 115200) -> None:
        self.port = port
        self.clock = clock
        self.registers = registers or RegisterMap()
        self.arms = {arm.unit: arm for arm in arms}
        self.baud = baud
        self._silent_until: dict[int, float] = {}
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: ModbusSerialServer | None = None
        self._thread: threading.Thread | None = None
        self.requests_seen: dict[int, int] = {}

    # -- fault hooks ------------------------------------------------------------------------------
    def sim_silence(self, unit: int, duration_s: float = math.inf) -> None:
        """Unit `unit` stops answering for `duration_s` seconds of the clock (until `sim_restore`)."""
        with self._lock:
            self._silent_until[unit] = self.clock.now() + duration_s

    def sim_restore(self, unit: int | None = None) -> None:
        with self._lock:
            if unit is None:
                self._silent_until.clear()
            else:
                self._silent_until.pop(unit, None)

    def answering(self, unit: int) -> bool:
        with self._lock:
            if unit not in self.arms:
                return False
            return self.clock.now() >= self._silent_until.get(unit, -math.inf)

    # -- lifecycle --------------------------------------------------------------------------------
    def start(self, timeout_s: float = 5.0) -> None:
        if self._thread is not None:
            return
        devices = [_device(unit, self.registers, _UnitRegisters(arm, self.registers))
                   for unit, arm in sorted(self.arms.items())]
        # Id 0 is pymodbus' catch-all for unknown unit ids; its answers are dropped in _trace_packet.
        devices.append(_device(0, self.registers, None))
        ready = threading.Event()
        failure: list[BaseException] = []
        loop = asyncio.new_event_loop()

        def run() -> None:
            asyncio.set_event_loop(loop)

            async def serve() -> None:
                self._server = ModbusSerialServer(devices, framer=FramerType.RTU, port=self.port,
                                                  baudrate=self.baud, trace_packet=self._trace_packet)
                await self._server.serve_forever(background=True)

            try:
                loop.run_until_complete(serve())
            except (OSError, RuntimeError) as exc:
                failure.append(exc)
                ready.set()
                loop.close()
                return
            ready.set()
            try:
                loop.run_forever()
            finally:
                loop.close()

        self._loop = loop
        self._thread = threading.Thread(target=run, name=f"modbus sim slaves {self.port}", daemon=True)
        self._thread.start()
        if not ready.wait(timeout_s) or failure:
            self.close()
            reason = failure[0] if failure else f"no answer within {timeout_s:g} s"
            raise RuntimeError(f"simulated slave bus on {self.port} did not start: {reason}")

    def close(self) -> None:
        thread, loop, server = self._thread, self._loop, self._server
        self._thread = self._loop = self._server = None
        if thread is None or loop is None:
            return
        if server is not None and loop.is_running():
            with contextlib.suppress(Exception):
                asyncio.run_coroutine_threadsafe(server.shutdown(), loop).result(timeout=2.0)
        if loop.is_running():
            loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout=3.0)

    def __enter__(self) -> SimSlaveBus:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _trace_packet(self, sending: bool, data: bytes) -> bytes:
        if not data:
            return data
        unit = data[0]
        if not sending:
            with self._lock:
                self.requests_seen[unit] = self.requests_seen.get(unit, 0) + 1
            return data
        return data if self.answering(unit) else b""


class LineFaults:
    """The null modem's manipulator: records every byte on the wire and injects frame faults.

    One chunk the bridge reads is one frame in practice (pymodbus writes a frame in one call); a
    fault applies to the next `count` chunks in a direction, optionally only those for one unit id.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._wire = {REQUESTS: bytearray(), RESPONSES: bytearray()}
        self._drop: dict[str, list[int | None]] = {REQUESTS: [], RESPONSES: []}
        self._corrupt: dict[str, list[tuple[int | None, int | None, int]]] = {REQUESTS: [], RESPONSES: []}

    def __call__(self, direction: str, data: bytes) -> bytes:
        with self._lock:
            self._wire[direction] += data
            unit = data[0] if data else None
            for i, want in enumerate(self._drop[direction]):
                if want is None or want == unit:
                    del self._drop[direction][i]
                    return b""
            for i, (want, index, xor) in enumerate(self._corrupt[direction]):
                if want is None or want == unit:
                    del self._corrupt[direction][i]
                    out = bytearray(data)
                    at = len(out) // 2 if index is None else index
                    if 0 <= at < len(out):
                        out[at] ^= xor
                    return bytes(out)
        return data

    def drop_next(self, direction: str = RESPONSES, count: int = 1, *, unit: int | None = None) -> None:
        with self._lock:
            self._drop[direction].extend([unit] * count)

    def corrupt_next(self, direction: str = RESPONSES, count: int = 1, *, unit: int | None = None,
                     index: int | None = None, xor: int = 0x5A) -> None:
        """Flip bits (`xor`) of byte `index` (default: the middle byte) of the next frames."""
        with self._lock:
            self._corrupt[direction].extend([(unit, index, xor)] * count)

    def wire(self, direction: str) -> bytes:
        """Every byte sent in `direction` so far, as it left the sender."""
        with self._lock:
            return bytes(self._wire[direction])

    def clear(self) -> None:
        with self._lock:
            for buf in self._wire.values():
                buf.clear()
            for drops in self._drop.values():
                drops.clear()
            for corrupts in self._corrupt.values():
                corrupts.clear()


class SimSlaveLine:
    """A whole simulated RS485 line: master port, null modem, slave server, arms and fault hooks.

    The master opens `master_port` (a real ``/dev/pts/N``). ``baud`` throttles the null modem to a real
    UART's line time (None: as fast as the ptys go). Use as a context manager or call `close()`.
    """

    def __init__(self, clock: Clock, *, units: Sequence[int] = (1, 2, 3), registers: RegisterMap | None = None,
                 baud: int | None = None, delay_s: float = 0.0, joint_speed_deg_s: float = 90.0,
                 joint_limits_deg: Sequence[tuple[float, float]] = ((-180.0, 180.0),) * JOINTS,
                 reject_while_busy: bool = False) -> None:
        self.clock = clock
        self.registers = registers or RegisterMap()
        self.faults = LineFaults()
        self.arms = {unit: SimSlaveArm(unit, clock, joint_speed_deg_s=joint_speed_deg_s,
                                       joint_limits_deg=joint_limits_deg, reject_while_busy=reject_while_busy)
                     for unit in units}
        self.nullmodem = NullModem(baud=baud, delay_s=delay_s, manipulator=self.faults)
        self.bus = SimSlaveBus(self.nullmodem.port_b, self.arms.values(), clock, registers=self.registers,
                               baud=baud or 115200)
        try:
            self.bus.start()
        except RuntimeError:
            self.nullmodem.close()
            raise

    @property
    def master_port(self) -> str:
        return self.nullmodem.port_a

    def sim_delay(self, delay_s: float, direction: str | None = None) -> None:
        """Extra latency on the wire (both directions unless one is named)."""
        for d in (REQUESTS, RESPONSES) if direction is None else (direction,):
            self.nullmodem.delay_s[d] = delay_s

    def sim_silence(self, unit: int, duration_s: float = math.inf) -> None:
        self.bus.sim_silence(unit, duration_s)

    def sim_restore(self, unit: int | None = None) -> None:
        self.bus.sim_restore(unit)

    def close(self) -> None:
        self.bus.close()
        self.nullmodem.close()

    def __enter__(self) -> SimSlaveLine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
