"""A simulated ClearCore running the SCARA firmware, on the far end of a real serial link.

`ClearCoreFirmware` is what the firmware does, frame in and frame out, with no port: it checks every
frame (a frame that fails its checksum is answered ``0 NK bad_frame`` and never executed), keeps
the arm's configuration, homes, moves the arm with the shared motion model
(`devices.scara.motion`), watches the host (a move stops when the host falls silent) and holds the
I/O. `SimulatedClearCore` runs it in real time on its own thread behind a pyserial port, so the real
adapter and the real pyserial code run against it over a `devices.nullmodem.NullModem` pty pair.

Fault injection: wire faults with `LineFaults` (a NullModem manipulator that drops, corrupts,
duplicates, re-sequences or replaces whole frames) plus the NullModem's own ``delay_s`` and
``silence()``; controller faults with the ``sim_*`` hooks (servo fault, inputs).

`build_simulated_link` is the ``clearcore_sim`` device kind: the real adapter, a NullModem and this
controller in one device, for ``--sim`` stations that should exercise the serial path.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Callable
from typing import Literal

import serial

from algo.geometry import Pose
from devices.base import Clock
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, Robot
from devices.kinds import DeviceKind
from devices.nullmodem import NullModem
from devices.scara import protocol as p
from devices.scara.adapter import ClearCoreScara, read_link_settings
from devices.scara.kinematics import AxisConfig, ScaraConfig, ScaraKinematics
from devices.scara.motion import MoveRefused, ScaraMotion

FIRMWARE_NAME = "cell-sim-clearcore"


class RealTimeClock:
    """Monotonic wall time from construction: the clock a simulated *real-time* controller runs on."""

    simulated = False

    def __init__(self) -> None:
        self._origin = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._origin


class ClearCoreFirmware:
    """The controller's behaviour, one frame at a time. Not thread-safe: its driver serialises calls.

    `start_counts` is where the motors physically are at power-up, in motor counts (before homing
    the controller does not know it; homing drives every motor to count 0).
    """

    def __init__(self, clock: Clock, *, start_counts: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0),
                 firmware: str = FIRMWARE_NAME) -> None:
        self.clock = clock
        self.firmware = firmware
        self._start_counts = start_counts
        self.arm: p.Configure | None = None
        self.axis_table: dict[int, p.ConfigureAxis] = {}
        self.kin: ScaraKinematics | None = None
        self.motion: ScaraMotion | None = None
        self.homed = False
        self.homing = False
        self.move_seq = 0
        self.move_state: p.MoveState = "-"
        self.servo_fault: int | None = None
        self.host_timeout = False
        self.protective_stop = False
        self._aborted = False             # the running move is being stopped by a fault, not by STOP
        self.inputs = 0
        self.outputs = 0
        self._last_line = b""
        self._last_reply = b""
        self._last_valid = clock.now()
        self.executed: list[tuple[int, str]] = []     # (seq, verb) of every request acted on

    # -- frames ---------------------------------------------------------------------------------------
    def handle_line(self, line: bytes) -> bytes:
        """Answer one received line (newline included or not) with one reply frame."""
        now = self.clock.now()
        try:
            message = p.decode(line)
        except p.FrameError as exc:
            return p.nak(p.UNREAD_SEQ, "bad_frame", f"{exc.kind}").encode()
        self._last_valid = now
        self.host_timeout = False
        if message.seq == p.UNREAD_SEQ:
            return p.nak(p.UNREAD_SEQ, "bad_args", "seq 0 is reserved for replies").encode()
        stripped = line.rstrip(b"\r\n")
        if stripped == self._last_line:
            # The host re-sent the same request (same seq, same bytes): answer again, do not act again.
            return self._last_reply
        try:
            request = p.parse_request(message)
            reply = self._execute(message.seq, request, now)
        except p.ArgsError as exc:
            reply = p.nak(message.seq, exc.code, str(exc))
        frame = reply.encode()
        self._last_line, self._last_reply = stripped, frame
        return frame

    def _execute(self, seq: int, request: p.Request, now: float) -> p.Reply:
        if isinstance(request, p.Hello):
            return self._done(seq, request, p.HelloInfo(p.PROTOCOL_VERSION, self.firmware).values())
        if isinstance(request, p.Status):
            self.tick(now)
            return p.ack(seq, self.report(now).values())
        if isinstance(request, p.Stop):
            if self.motion is not None:
                self.motion.stop(now)
            return self._done(seq, request)
        if isinstance(request, p.SetOutput):
            bit = 1 << request.pin
            self.outputs = (self.outputs | bit) if request.value else (self.outputs & ~bit)
            return self._done(seq, request)
        if isinstance(request, p.ResetFault):
            if self.inputs >> p.PROTECTIVE_STOP_PIN & 1:
                return p.nak(seq, "protective_stop", "the protective-stop input DI-6 is still asserted")
            self.protective_stop = False
            if self.servo_fault is not None:
                self.servo_fault = None
                self.homed = False      # a re-enabled step/direction servo has lost its reference
            return self._done(seq, request)
        if isinstance(request, p.Configure | p.ConfigureAxis):
            return self._configure(seq, request)
        # Motion: HOME, MJ, ML.
        refusal = self._motion_refusal(seq, homing=isinstance(request, p.Home))
        if refusal is not None:
            return refusal
        assert self.motion is not None and self.kin is not None
        try:
            if isinstance(request, p.Home):
                self.motion.plan_home(now)
                self.homing = True
            elif isinstance(request, p.MoveJoints):
                self.motion.plan_joints(request.joints, request.speed, request.accel, now)
            elif isinstance(request, p.MoveLinear):
                self.motion.plan_linear(Pose(request.x, request.y, request.z, 0.0, 0.0, request.yaw),
                                        request.speed, request.accel, now)
        except MoveRefused as exc:
            return p.nak(seq, exc.code, str(exc))
        self.move_seq = seq
        self.move_state = "run"
        self._aborted = False
        self.executed.append((seq, request.VERB))
        self.tick(now)
        return p.ack(seq)

    def _done(self, seq: int, request: p.Request, values: tuple[str, ...] = ()) -> p.Reply:
        self.executed.append((seq, request.VERB))
        return p.ack(seq, values)

    def _motion_refusal(self, seq: int, *, homing: bool) -> p.Reply | None:
        if self.motion is None:
            return p.nak(seq, "unconfigured", "send KIN and AXIS for every axis first")
        if self.servo_fault is not None:
            return p.nak(seq, "fault", f"servo fault on axis {self.servo_fault}: send RST")
        if self.protective_stop:
            return p.nak(seq, "protective_stop", "protective stop (DI-6): clear it, then send RST")
        if self.motion.moving:
            return p.nak(seq, "busy", "a move is running")
        if not homing and not self.homed:
            return p.nak(seq, "not_homed", "send HOME first")
        return None

    def _configure(self, seq: int, request: p.Configure | p.ConfigureAxis) -> p.Reply:
        if self.motion is not None and self.motion.moving:
            return p.nak(seq, "busy", "cannot reconfigure while moving")
        before = (self.arm, dict(self.axis_table))
        if isinstance(request, p.Configure):
            self.arm = request
        else:
            self.axis_table[request.index] = request
        if (self.arm, self.axis_table) == before:
            return self._done(seq, request)
        self._rebuild()
        return self._done(seq, request)

    def _rebuild(self) -> None:
        """Build the kinematics once the arm and all its axes are known; a changed config unhomes."""
        if self.arm is None or any(i not in self.axis_table for i in range(self.arm.axes)):
            return
        names = ("t1", "t2", "d3", "wrist")
        axes = tuple(AxisConfig(names[i], a.low, a.high, a.offset, a.steps_per_unit, a.max_speed, a.max_accel,
                                revolute=i != 2)
                     for i, a in ((i, self.axis_table[i]) for i in range(self.arm.axes)))
        try:
            config = ScaraConfig(l1=self.arm.l1, l2=self.arm.l2, singularity_margin=self.arm.margin,
                                 axes=axes)
        except ValueError:
            return
        if self.kin is not None and self.motion is not None:
            old_counts = self.kin.motor_counts(self.motion.joints)
        else:
            old_counts = self._start_counts[: len(axes)]
        self.kin = ScaraKinematics(config)
        counts = tuple(old_counts) + (0.0,) * (len(axes) - len(old_counts))
        self.motion = ScaraMotion(self.kin, self.kin.joints_from_counts(counts[: len(axes)]))
        self.homed = False

    # -- time ---------------------------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Advance the motion; run the host watchdog."""
        if self.motion is None:
            return
        watchdog = self.arm.watchdog_s if self.arm is not None else 0.0
        if (watchdog > 0 and self.motion.moving and not self.motion.stopping
                and now - self._last_valid > watchdog):
            # The host has not spoken for a whole watchdog period while the arm moves: stop it.
            self.host_timeout = True
            self._abort(now)
        if self.motion.advance(now):
            result = self.motion.result
            if self.homing:
                self.homing = False
                self.homed = result == "done"
            if self._aborted or result == "faulted":
                self.move_state = "fault"
            else:
                self.move_state = "done" if result == "done" else "stopped"

    def _abort(self, now: float) -> None:
        """Brake the running move because of a fault: it ends ``fault``, not ``stopped``."""
        if self.motion is not None and self.motion.moving:
            self._aborted = True
            self.motion.stop(now)

    def report(self, now: float) -> p.StatusReport:
        mode: p.Mode
        if self.motion is None:
            mode = "unconfigured"
        elif self.servo_fault is not None:
            mode = "fault"
        elif self.homing:
            mode = "homing"
        elif self.homed:
            mode = "ready"
        else:
            mode = "unhomed"
        fault = (f"servo_fault:{self.servo_fault}" if self.servo_fault is not None
                 else "protective_stop" if self.protective_stop
                 else "host_timeout" if self.host_timeout else "-")
        joints = self.motion.joints if self.motion is not None else ()
        return p.StatusReport(int(now * 1000), mode, self.motion is not None and self.motion.moving,
                              self.move_seq, self.move_state, fault, self.inputs, self.outputs, tuple(joints))

    # -- faults and inputs (test hooks) -----------------------------------------------------------------
    def servo_fault_on(self, axis: int) -> None:
        """A ClearPath reports a fault (HLFB): the drives disable, the arm stops dead, the move fails."""
        self.servo_fault = axis
        if self.motion is not None:
            was_moving = self.motion.moving
            self.motion.halt()
            if was_moving:
                self.move_state = "fault"
                self.homing = False
        self.homed = False

    def set_input(self, pin: int, value: bool) -> None:
        bit = 1 << pin
        self.inputs = (self.inputs | bit) if value else (self.inputs & ~bit)
        if pin == p.PROTECTIVE_STOP_PIN and value and not self.protective_stop:
            # The ClearCore's e-stop input (MotorDriver::EStopConnector): brake along the path and
            # refuse motion until the input clears and the host sends RST.
            self.protective_stop = True
            self._abort(self.clock.now())


class SimulatedClearCore:
    """`ClearCoreFirmware` behind a pyserial port, advanced in real time on its own thread.

    Open with `start()` (or as a context manager), end with `close()`. `port` is the controller's
    end of the link (a NullModem's ``port_b``) or an already built pyserial port.
    """

    def __init__(self, port: str | serial.SerialBase, *, baud: int = 9600, clock: Clock | None = None,
                 start_counts: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0), period_s: float = 0.002,
                 name: str = "clearcore") -> None:
        self._port_spec = port
        self.baud = baud
        self.clock: Clock = clock if clock is not None else RealTimeClock()
        self.firmware = ClearCoreFirmware(self.clock, start_counts=start_counts)
        self.name = name
        self._period = period_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._port: serial.SerialBase | None = None
        self.frames_received = 0

    def start(self) -> SimulatedClearCore:
        if self._thread is not None:
            return self
        if isinstance(self._port_spec, str):
            self._port = serial.serial_for_url(self._port_spec, baudrate=self.baud, timeout=self._period,
                                               write_timeout=1.0)
        else:
            self._port = self._port_spec
            if not self._port.is_open:
                self._port.open()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"sim clearcore {self.name}", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self._port is not None:
            with contextlib.suppress(Exception):
                self._port.close()
            self._port = None

    def __enter__(self) -> SimulatedClearCore:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _run(self) -> None:
        port = self._port
        assert port is not None
        buffer = bytearray()
        overflow = False
        while not self._stop.is_set():
            try:
                waiting = port.in_waiting
                data = port.read(waiting if waiting else 1)
            except (serial.SerialException, OSError, TypeError):
                return   # the cable is gone: a real controller would sit there, deaf, until it returns
            replies: list[bytes] = []
            if data:
                buffer.extend(data)
                while True:
                    end = buffer.find(b"\n")
                    if end < 0:
                        break
                    line = bytes(buffer[: end + 1])
                    del buffer[: end + 1]
                    if overflow:
                        overflow = False
                        line = b"\x00" * (p.MAX_FRAME + 1)    # the tail of an over-long line: refuse it
                    self.frames_received += 1
                    with self._lock:
                        replies.append(self.firmware.handle_line(line))
                if len(buffer) > p.MAX_FRAME:
                    buffer.clear()
                    overflow = True
            with self._lock:
                self.firmware.tick(self.clock.now())
            for reply in replies:
                try:
                    port.write(reply)
                except (serial.SerialException, OSError):
                    return

    # -- test hooks ------------------------------------------------------------------------------------
    def sim_servo_fault(self, axis: int) -> None:
        with self._lock:
            self.firmware.servo_fault_on(axis)

    def sim_protective_stop(self) -> None:
        """Assert the protective-stop input DI-6 (a light curtain or a door switch opens)."""
        with self._lock:
            self.firmware.set_input(p.PROTECTIVE_STOP_PIN, True)

    def sim_set_input(self, signal: str, value: bool) -> None:
        with self._lock:
            self.firmware.set_input(p.INPUT_PINS[signal], value)

    def sim_joints(self) -> tuple[float, ...]:
        with self._lock:
            return self.firmware.motion.joints if self.firmware.motion is not None else ()

    def sim_moving(self) -> bool:
        with self._lock:
            return self.firmware.motion is not None and self.firmware.motion.moving

    def sim_executed(self) -> list[tuple[int, str]]:
        """(seq, verb) of every request the controller acted on, oldest first."""
        with self._lock:
            return list(self.firmware.executed)

    def sim_outputs(self) -> int:
        with self._lock:
            return self.firmware.outputs


Direction = Literal["a>b", "b>a"]
HOST_TO_CONTROLLER: Direction = "a>b"     # the adapter on a NullModem's port_a, the controller on port_b
CONTROLLER_TO_HOST: Direction = "b>a"

_Action = Callable[[bytes], bytes]


class LineFaults:
    """A NullModem manipulator that damages whole frames, once per armed fault.

    Bytes are passed on line by line (a frame always ends in a newline), so each armed action hits
    exactly one frame in its direction: the next one, or with ``match`` the next one containing
    those bytes (``match=b" MJ "`` hits the next joint move). Arm with `corrupt_next`, `drop_next`,
    `duplicate_next`, `garbage_next`, `resequence_next`; `hits` counts the frames damaged.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._armed: dict[str, list[tuple[bytes | None, _Action]]] = {"a>b": [], "b>a": []}
        self._buffers: dict[str, bytearray] = {"a>b": bytearray(), "b>a": bytearray()}
        self.hits = 0

    def __call__(self, direction: str, data: bytes) -> bytes:
        with self._lock:
            buffer = self._buffers[direction]
            buffer.extend(data)
            out = bytearray()
            while True:
                end = buffer.find(b"\n")
                if end < 0:
                    break
                line = bytes(buffer[: end + 1])
                del buffer[: end + 1]
                armed = self._armed[direction]
                for i, (match, action) in enumerate(armed):
                    if match is None or match in line:
                        del armed[i]
                        self.hits += 1
                        line = action(line)
                        break
                out.extend(line)
            if len(buffer) > 4 * p.MAX_FRAME:
                out.extend(buffer)
                buffer.clear()
            return bytes(out)

    def armed(self) -> int:
        """How many armed faults have not hit a frame yet."""
        with self._lock:
            return sum(len(a) for a in self._armed.values())

    def _arm(self, direction: Direction, action: _Action, match: bytes | None) -> None:
        with self._lock:
            self._armed[direction].append((match, action))

    def corrupt_next(self, direction: Direction = CONTROLLER_TO_HOST, *, match: bytes | None = None,
                     index: int = 3) -> None:
        """Flip a bit of one byte of the next frame (default: its fourth byte), as line noise would."""
        def corrupt(line: bytes) -> bytes:
            i = min(index, len(line) - 2)
            return line[:i] + bytes([line[i] ^ 0x04]) + line[i + 1:]
        self._arm(direction, corrupt, match)

    def drop_next(self, direction: Direction = CONTROLLER_TO_HOST, *, match: bytes | None = None) -> None:
        self._arm(direction, lambda line: b"", match)

    def duplicate_next(self, direction: Direction = CONTROLLER_TO_HOST, *,
                       match: bytes | None = None) -> None:
        self._arm(direction, lambda line: line + line, match)

    def garbage_next(self, direction: Direction = CONTROLLER_TO_HOST, *, match: bytes | None = None,
                     noise: bytes = b"\xff\x00\x13~#@ noise \xfe") -> None:
        """Replace the next frame by noise bytes (ending in a newline)."""
        self._arm(direction, lambda line: noise + b"\n", match)

    def resequence_next(self, direction: Direction = CONTROLLER_TO_HOST, *, match: bytes | None = None,
                        delta: int = 7) -> None:
        """Re-sign the next frame with another sequence number (valid checksum): a reply that
        belongs to some other request."""
        def resequence(line: bytes) -> bytes:
            try:
                message = p.decode(line)
            except p.FrameError:
                return line
            seq = (message.seq + delta - 1) % p.SEQ_MAX + 1
            return p.Message(seq, message.verb, message.args).encode()
        self._arm(direction, resequence, match)


def build_simulated_link(ctx: BuildContext) -> ClearCoreScara:
    """The ``clearcore_sim`` device kind: the real adapter talking to `SimulatedClearCore` over a
    NullModem at the configured baud rate (line time included), with the same keys as
    ``clearcore`` (``port`` is accepted and unused). Closing the robot ends the controller and the
    link."""
    settings = read_link_settings(ctx.params, need_port=False)
    ctx.params.finish()
    modem = NullModem(baud=settings.baud)
    controller = SimulatedClearCore(modem.port_b, baud=settings.baud, name=ctx.role)

    def close_link() -> None:
        controller.close()
        modem.close()

    robot = ClearCoreScara(modem.port_a, name=ctx.role, config=settings.config, baud=settings.baud,
                           reply_timeout_s=settings.reply_timeout_s, poll_s=settings.poll_s,
                           watchdog_s=settings.watchdog_s, home_on_connect=settings.home_on_connect,
                           on_connect=controller.start, on_close=close_link)
    return robot


# The real adapter over a pty against the simulated controller, as a kind of its own: deprecated, since
# the SCARA cell's ``[sim] link = "serial"`` does the same under --sim.
KIND = DeviceKind("clearcore_sim", build=build_simulated_link, simulated_as="simulate_scara",
                  replaced_by='write kind = "clearcore" and run with --sim (the SCARA cell\'s [sim] link = "serial" '
                              'puts the adapter on the simulated controller)', provides=(Robot, DigitalIO))
