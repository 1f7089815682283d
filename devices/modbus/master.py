"""The Modbus RTU master for the sorting line's slave arm controllers, over pymodbus.

One `SlaveArmBus` owns one serial port (one RS485 bus) and the pymodbus `ModbusSerialClient` on it;
each configured unit id gets a `ModbusSlaveArm` that implements `SlaveArm`. All traffic runs on one
worker thread, because an RS485 bus is half-duplex and the master speaks one request at a time
(paper 002, section V): skills queue writes and get an `OpStatus` at once, and in the gaps the worker
polls each unit's status and proximity input, so `status()` and `proximity()` never wait.

Every failure is a `DeviceFault` whose reason names the unit id and the function code: no answer
(``timeout``; ``retries_exhausted`` when retries were allowed), a response that fails its CRC check
(``crc_error``), a Modbus exception response (``exception_response``), a unit that never answered
since the port was opened (``absent``), a serial port that cannot be opened or was lost
(``link_lost``). With ``fault_scope = "unit"`` (the default) a failing unit faults only its own arm,
and is polled less often so its timeouts do not starve the others; with ``"bus"`` any unit's fault
is every arm's fault and new commands are refused until it clears.

Framing and CRC are pymodbus' own (`FramerType.RTU`); this module only schedules requests, keeps the
3.5-character silence between frames and turns library results into the cell's faults.

Station TOML (kind ``modbus_slave_arms``)::

    [devices.slave_bus]
    kind = "modbus_slave_arms"
    port = "/dev/ttyUSB0"
    baud = 115200
    timeout_s = 0.1        # per attempt
    retries = 2            # attempts = retries + 1
    units = { conveyor_1 = 1, conveyor_2 = 2, conveyor_3 = 3 }
    [devices.slave_bus.registers]   # optional, see devices.modbus.registers
    type_address = 4
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import serial
from pymodbus.client import ModbusSerialClient
from pymodbus.constants import ExcCodes
from pymodbus.exceptions import ConnectionException, ModbusException, ModbusIOException
from pymodbus.framer import FramerRTU, FramerType
from pymodbus.pdu import ModbusPDU

from devices.base import Clock, DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.kinds import DeviceKind
from devices.modbus import line_timing
from devices.modbus.registers import (
    FC_READ_DISCRETE_INPUTS,
    FC_READ_HOLDING_REGISTERS,
    FC_WRITE_MULTIPLE_REGISTERS,
    FC_WRITE_SINGLE_REGISTER,
    FUNCTION_NAMES,
    ReadPoint,
    RegisterMap,
)
from devices.modbus.slave_arm import BusExchange, SlaveStatus
from devices.params import Params

FaultScope = Literal["unit", "bus"]

_EXCEPTION_NAMES = {code.value: code.name.lower().replace("_", " ") for code in ExcCodes}


@dataclass(frozen=True, slots=True)
class BusSettings:
    """Serial line and master behaviour for one RS485 bus."""

    port: str
    baud: int = 115200
    bytesize: int = 8
    parity: str = "N"
    stopbits: int = 1
    timeout_s: float = 0.1            # per attempt: how long to wait for a response
    retries: int = 2                  # further attempts after the first
    poll_interval_s: float = 0.05     # status/proximity poll period per unit; 0 = never poll
    fault_poll_s: float = 1.0         # poll period of a unit that is in fault
    fault_scope: FaultScope = "unit"
    probe: bool = True                # connect() checks every unit answers
    registers: RegisterMap = field(default_factory=RegisterMap)

    @property
    def bits_per_char(self) -> int:
        return line_timing.bits_per_char(self.bytesize, self.parity, self.stopbits)


@dataclass(eq=False)
class _Job:
    """One queued transaction (or a poll, which is two) for the worker."""

    arm: ModbusSlaveArm
    function: int
    what: str
    call: Callable[[ModbusSerialClient], ModbusPDU]
    status: OpStatus[BusExchange]
    on_ok: Callable[[ModbusPDU], None] | None = None


class ModbusSlaveArm:
    """One slave arm controller (one unit id) on a `SlaveArmBus`; implements `SlaveArm`."""

    def __init__(self, bus: SlaveArmBus, name: str, unit: int) -> None:
        self.bus = bus
        self.name = name
        self.unit = unit
        self._status = SlaveStatus()
        self._proximity = False
        self._fault: DeviceFault | None = None
        self._answered = False         # any frame (even an exception) came back since the port opened
        self._next_poll = 0.0          # time.monotonic() of the next poll

    @property
    def device_name(self) -> str:
        return f"{self.bus.name}.{self.name}"

    # -- SlaveArm ---------------------------------------------------------------------------------
    def write_angles(self, a1: float, a2: float, a3: float) -> OpStatus[BusExchange]:
        regs = self.bus.settings.registers
        what = f"unit {self.unit} FC16 ({FUNCTION_NAMES[FC_WRITE_MULTIPLE_REGISTERS]}: joint angles)"
        try:
            values = regs.encode_angles((a1, a2, a3))
        except ValueError as exc:
            return OpStatus.failed(DeviceFault(self.device_name, f"{what}: {exc}", code="bad_request"), what)

        def on_ok(_pdu: ModbusPDU) -> None:
            # The slave is moving from this moment on: until a status read issued after this write
            # answers, the arm counts as busy (see SlaveStatus).
            self._status = SlaveStatus(known=True, busy=True, read_at=self.bus.clock.now())

        return self.bus.submit(_Job(
            self, FC_WRITE_MULTIPLE_REGISTERS, what,
            lambda client: client.write_registers(regs.angles_address, values, device_id=self.unit),
            OpStatus(what), on_ok))

    def write_type(self, code: str) -> OpStatus[BusExchange]:
        regs = self.bus.settings.registers
        what = f"unit {self.unit} FC06 ({FUNCTION_NAMES[FC_WRITE_SINGLE_REGISTER]}: object type)"
        try:
            value = regs.encode_type(code)
        except ValueError as exc:
            return OpStatus.failed(DeviceFault(self.device_name, f"{what}: {exc}", code="bad_request"), what)
        return self.bus.submit(_Job(
            self, FC_WRITE_SINGLE_REGISTER, what,
            lambda client: client.write_register(regs.type_address, value, device_id=self.unit),
            OpStatus(what)))

    def status(self) -> SlaveStatus:
        return self._status

    def proximity(self) -> bool:
        return self._proximity

    def fault(self) -> DeviceFault | None:
        bus_fault = self.bus.port_fault()
        if bus_fault is not None:
            return bus_fault
        if self._fault is not None:
            return self._fault
        if self.bus.settings.fault_scope == "bus":
            return self.bus.first_unit_fault()
        return None

    # -- polling (worker thread) ------------------------------------------------------------------
    def _read_job(self, point: ReadPoint, label: str, apply: Callable[[bool], None]) -> _Job:
        what = f"unit {self.unit} FC{point.function:02d} ({FUNCTION_NAMES[point.function]}: {label})"

        def call(client: ModbusSerialClient) -> ModbusPDU:
            if point.function == FC_READ_DISCRETE_INPUTS:
                return client.read_discrete_inputs(point.address, count=1, device_id=self.unit)
            if point.function == FC_READ_HOLDING_REGISTERS:
                return client.read_holding_registers(point.address, count=1, device_id=self.unit)
            return client.read_input_registers(point.address, count=1, device_id=self.unit)

        def on_ok(pdu: ModbusPDU) -> None:
            raw = pdu.bits[0] if point.function == FC_READ_DISCRETE_INPUTS else pdu.registers[0]
            apply(point.value(raw))

        return _Job(self, point.function, what, call, OpStatus(what), on_ok)

    def _status_job(self) -> _Job:
        def apply(busy: bool) -> None:
            self._status = SlaveStatus(known=True, busy=busy, read_at=self.bus.clock.now())
        return self._read_job(self.bus.settings.registers.status, "status", apply)

    def _proximity_job(self) -> _Job:
        def apply(present: bool) -> None:
            self._proximity = present
        return self._read_job(self.bus.settings.registers.proximity, "proximity sensor", apply)

    def __repr__(self) -> str:
        return f"ModbusSlaveArm({self.device_name!r}, unit={self.unit})"


class SlaveArmBus:
    """One RS485 bus (serial port) with its slave arm controllers; a station device.

    `connect()` opens the port, starts the worker and (unless ``probe`` is off) checks that every unit
    answers; `arm(name)` gives the `SlaveArm` a skill uses. Nothing here blocks a tick except
    `connect` and `close`, which are bounded.
    """

    def __init__(self, name: str, settings: BusSettings, units: Mapping[str, int], clock: Clock) -> None:
        if not units:
            raise ValueError("a slave arm bus needs at least one unit")
        ids = list(units.values())
        if len(set(ids)) != len(ids):
            raise ValueError(f"unit ids must be different, got {ids}")
        for unit_name, unit in units.items():
            if not 1 <= unit <= 247:
                raise ValueError(f"unit {unit_name}: id must be 1..247 (Modbus serial line addresses), "
                                 f"got {unit}")
        self.name = name
        self.settings = settings
        self.clock = clock
        self._arms = {unit_name: ModbusSlaveArm(self, unit_name, unit) for unit_name, unit in units.items()}
        self._client: ModbusSerialClient | None = None
        self._port_fault: DeviceFault | None = None
        self._queue: deque[_Job] = deque()
        self._cond = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        self._attempts: list[tuple[bytes, bytearray, float]] = []   # (sent frame, received bytes, sent at)
        self._gap_s = line_timing.inter_frame_gap_s(settings.baud, settings.bits_per_char)

    # -- Device -----------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        if self._thread is not None:
            return
        s = self.settings
        client = ModbusSerialClient(
            s.port, framer=FramerType.RTU, baudrate=s.baud, bytesize=s.bytesize, parity=s.parity,
            stopbits=s.stopbits, timeout=s.timeout_s, retries=s.retries, name=self.name,
            trace_packet=self._trace_packet)
        if not client.connect():
            raise DeviceFault(self.name, f"cannot open serial port {s.port}: {_open_error(s.port)}",
                              code="link_lost")
        self._client = client
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=f"modbus master {s.port}", daemon=True)
        self._thread.start()
        if s.probe:
            self._probe(timeout_s)

    def close(self) -> None:
        thread, self._thread = self._thread, None
        with self._cond:
            self._stop = True
            pending = list(self._queue)
            self._queue.clear()
            self._cond.notify_all()
        if thread is not None:
            # The worker finishes the transaction on the wire (bounded by timeout x attempts).
            thread.join(timeout=self.settings.timeout_s * (self.settings.retries + 1) + 2.0)
        for job in pending:
            job.status.set_exception(DeviceFault(job.arm.device_name, f"{job.what}: bus closed",
                                                 code="closed"))
        client, self._client = self._client, None
        if client is not None:
            client.close()

    def fault(self) -> DeviceFault | None:
        if self._port_fault is not None:
            return self._port_fault
        faults = [arm._fault for arm in self._arms.values() if arm._fault is not None]
        if self.settings.fault_scope == "bus" and faults:
            return faults[0]
        if faults and len(faults) == len(self._arms):
            return DeviceFault(self.name, "no unit answers: " + "; ".join(f.reason for f in faults),
                               code=faults[0].code)
        return None

    # -- arms -------------------------------------------------------------------------------------
    def arm(self, name: str) -> ModbusSlaveArm:
        try:
            return self._arms[name]
        except KeyError:
            raise KeyError(f"{self.name} has no unit {name!r} (known: {', '.join(self._arms)})") from None

    def arms(self) -> Mapping[str, ModbusSlaveArm]:
        return dict(self._arms)

    def port_fault(self) -> DeviceFault | None:
        return self._port_fault

    def first_unit_fault(self) -> DeviceFault | None:
        for arm in self._arms.values():
            if arm._fault is not None:
                return arm._fault
        return None

    # -- queue ------------------------------------------------------------------------------------
    def submit(self, job: _Job) -> OpStatus[BusExchange]:
        """Queue one transaction; the status finishes on the worker thread."""
        if self._thread is None:
            job.status.set_exception(DeviceFault(job.arm.device_name, f"{job.what}: bus not connected",
                                                 code="not_connected"))
            return job.status
        if self.settings.fault_scope == "bus":
            other = self.first_unit_fault()
            if other is not None and other.device != job.arm.device_name:
                job.status.set_exception(DeviceFault(
                    job.arm.device_name, f"{job.what}: refused, the bus is held by {other}", code="held"))
                return job.status
        with self._cond:
            self._queue.append(job)
            self._cond.notify_all()
        return job.status

    def _probe(self, timeout_s: float) -> None:
        probes = {arm.name: self.submit(arm._status_job()) for arm in self._arms.values()}
        deadline = time.monotonic() + timeout_s
        for status in probes.values():
            while not status.done and time.monotonic() < deadline:
                time.sleep(0.005)
        silent: list[DeviceFault] = []
        for name, status in probes.items():
            if status.success:
                continue
            arm = self._arms[name]
            fault = status.error or DeviceFault(
                arm.device_name, f"unit {arm.unit}: no answer within {timeout_s:g} s of connecting",
                code="absent")
            arm._fault = arm._fault or fault
            silent.append(fault)
        if silent and (self.settings.fault_scope == "bus" or len(silent) == len(self._arms)):
            self.close()
            raise DeviceFault(self.name, f"slave arm units do not answer on {self.settings.port}: "
                                         + "; ".join(str(f) for f in silent), code=silent[0].code)

    # -- worker -----------------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            with self._cond:
                job = self._next_job()
                while job is None and not self._stop:
                    self._cond.wait(timeout=self._poll_wait())
                    job = self._next_job()
                if job is None:
                    return
            if isinstance(job, ModbusSlaveArm):
                self._poll(job)
            else:
                self._execute(job)

    def _next_job(self) -> _Job | ModbusSlaveArm | None:
        if self._stop:
            return None
        if self._queue:
            return self._queue.popleft()
        if self.settings.poll_interval_s <= 0:
            return None
        now = time.monotonic()
        due = min(self._arms.values(), key=lambda a: a._next_poll)
        return due if due._next_poll <= now else None

    def _poll_wait(self) -> float | None:
        if self.settings.poll_interval_s <= 0:
            return None
        soonest = min(arm._next_poll for arm in self._arms.values())
        return max(0.0, soonest - time.monotonic())

    def _poll(self, arm: ModbusSlaveArm) -> None:
        status = self._execute(arm._status_job())
        if status.success:
            self._execute(arm._proximity_job())
        period = self.settings.fault_poll_s if arm._fault is not None else self.settings.poll_interval_s
        arm._next_poll = time.monotonic() + period

    def _execute(self, job: _Job) -> OpStatus[BusExchange]:
        client = self._client
        arm = job.arm
        if client is None:
            job.status.set_exception(DeviceFault(arm.device_name, f"{job.what}: bus closed", code="closed"))
            return job.status
        self._attempts = []
        try:
            pdu = job.call(client)
        except ModbusIOException:
            self._fail(job, self._no_answer_fault(job))
            return job.status
        except ConnectionException as exc:
            fault = DeviceFault(self.name, f"serial port {self.settings.port} lost during {job.what}: {exc}",
                                code="link_lost")
            self._port_fault = fault
            self._fail(job, DeviceFault(arm.device_name, f"{job.what}: {fault.reason}", code="link_lost"))
            return job.status
        except (ModbusException, OSError, ValueError) as exc:
            self._fail(job, DeviceFault(arm.device_name, f"{job.what}: {exc}", code="fault"))
            return job.status
        finally:
            end = time.monotonic()
            # Silence between frames (Modbus serial line spec 2.5.1.1) before the next request.
            time.sleep(self._gap_s)
        self._port_fault = None
        arm._answered = True
        request, response, sent_at = self._last_attempt()
        exchange = BusExchange(arm.unit, job.function, request, response, max(1, len(self._attempts)),
                               end - sent_at)
        if pdu.isError():
            code = int(getattr(pdu, "exception_code", 0))
            name = _EXCEPTION_NAMES.get(code, "unknown exception")
            self._fail(job, DeviceFault(arm.device_name, f"{job.what}: exception response {code} ({name})",
                                        code="exception_response"))
            return job.status
        try:
            if job.on_ok is not None:
                job.on_ok(pdu)
        except (AttributeError, IndexError) as exc:
            self._fail(job, DeviceFault(arm.device_name, f"{job.what}: malformed response: {exc}"))
            return job.status
        arm._fault = None
        job.status.set_finished(exchange)
        return job.status

    def _fail(self, job: _Job, fault: DeviceFault) -> None:
        job.arm._fault = fault
        job.status.set_exception(fault)

    def _no_answer_fault(self, job: _Job) -> DeviceFault:
        arm = job.arm
        attempts = max(1, len(self._attempts))
        tries = f"{attempts} attempt{'s' if attempts > 1 else ''} of {self.settings.timeout_s:g} s"
        garbled = [bytes(rx) for _, rx, _ in self._attempts if rx]
        bad_crc = [rx for rx in garbled if not _crc_ok(rx)]
        if bad_crc:
            return DeviceFault(arm.device_name, f"{job.what}: response failed the CRC check after {tries} "
                                                f"(last received {bad_crc[-1].hex(' ')})", code="crc_error")
        if not arm._answered:
            return DeviceFault(arm.device_name, f"{job.what}: no answer from unit {arm.unit} since the "
                                                f"port was opened ({tries}): absent, or wrong unit id or "
                                                "baud rate", code="absent")
        if attempts > 1:
            return DeviceFault(arm.device_name, f"{job.what}: no response after {tries}, retries exhausted",
                               code="retries_exhausted")
        return DeviceFault(arm.device_name, f"{job.what}: no response within {self.settings.timeout_s:g} s",
                           code="timeout")

    def _trace_packet(self, sending: bool, data: bytes) -> bytes:
        # pymodbus hands every frame it sends and every receive buffer it decodes through here; we keep
        # them per attempt to report the frames and to tell a CRC error from silence.
        if sending:
            self._attempts.append((bytes(data), bytearray(), time.monotonic()))
        elif self._attempts:
            rx = self._attempts[-1][1]
            if len(data) >= len(rx):
                rx[:] = data
        return data

    def _last_attempt(self) -> tuple[bytes, bytes, float]:
        if not self._attempts:
            return b"", b"", time.monotonic()
        sent, rx, at = self._attempts[-1]
        return sent, bytes(rx), at


def _crc_ok(frame: bytes) -> bool:
    if len(frame) < 4:
        return False
    return FramerRTU.check_CRC(frame[:-2], int.from_bytes(frame[-2:], "big"))


def _open_error(port: str) -> str:
    """Why a serial port does not open (pymodbus only logs it): ask pyserial once, for the message."""
    if not os.path.exists(port) and "://" not in port:
        return "no such device"
    try:
        probe = serial.serial_for_url(port, do_not_open=True)
        probe.exclusive = True
        probe.open()
    except (serial.SerialException, OSError, ValueError) as exc:
        return str(exc)
    with contextlib.suppress(serial.SerialException, OSError):
        probe.close()
    return "the port opened on a second try; check it is not shared with another program"


# -- configuration ----------------------------------------------------------------------------------
def settings_from_params(params: Params) -> BusSettings:
    """Read a bus's table (without ``kind`` and ``units``)."""
    default = BusSettings(port="")
    registers = RegisterMap.from_params(params.table("registers") if "registers" in params else None)
    params.mark_read("registers")
    return BusSettings(
        port=params.get_str("port"),
        baud=params.get_int("baud", default.baud, min=300, max=4_000_000),
        bytesize=params.get_int("bytesize", default.bytesize, min=7, max=8),
        parity=params.get_str("parity", default.parity, choices=("N", "E", "O")),
        stopbits=params.get_int("stopbits", default.stopbits, min=1, max=2),
        timeout_s=params.get_float("timeout_s", default.timeout_s, positive=True, max=10.0),
        retries=params.get_int("retries", default.retries, min=0, max=10),
        poll_interval_s=params.get_float("poll_interval_s", default.poll_interval_s, min=0.0, max=60.0),
        fault_poll_s=params.get_float("fault_poll_s", default.fault_poll_s, positive=True, max=600.0),
        fault_scope=params.get_str("fault_scope", default.fault_scope, choices=("unit", "bus")),
        probe=params.get_bool("probe", default.probe),
        registers=registers,
    )


def units_from_params(params: Params) -> dict[str, int]:
    table = params.table("units")
    units: dict[str, int] = {}
    seen: dict[int, str] = {}
    for unit_name in list(table.keys()):
        unit = table.get_int(unit_name, min=1, max=247)
        if unit in seen:
            raise table.error(unit_name, f"unit id {unit} is already {seen[unit]!r}")
        seen[unit] = unit_name
        units[unit_name] = unit
    if not units:
        raise params.error("units", "expected at least one unit, e.g. units = { conveyor_1 = 1 }")
    return units


def build(ctx: BuildContext) -> SlaveArmBus:
    """Device factory for ``kind = "modbus_slave_arms"`` (entry point group ``cell.devices``)."""
    settings = settings_from_params(ctx.params)
    units = units_from_params(ctx.params)
    ctx.params.finish()
    return SlaveArmBus(ctx.role, settings, units, ctx.clock)


def describe(exchange: BusExchange) -> dict[str, Any]:
    """A JSON-ready view of one exchange (for the CLI and the benchmark)."""
    return {
        "unit": exchange.unit,
        "function": exchange.function,
        "sent": exchange.request.hex(" "),
        "received": exchange.response.hex(" "),
        "attempts": exchange.attempts,
        "round_trip_ms": round(exchange.round_trip_s * 1000.0, 3),
    }


KIND = DeviceKind("modbus_slave_arms", build=build, simulated_as="simulate_slave_arms", provides=(SlaveArmBus,))
