"""The SCARA behind a Teknic ClearCore, over a serial line (pyserial): `Robot` and `DigitalIO`.

The paper's cell sends joint targets from MATLAB to the ClearCore at 9600 baud (seed 000, section
2.6); here the cell speaks the line protocol of ``docs/clearcore-protocol.md`` (`devices.scara.protocol`)
and does the kinematics itself (`devices.scara.kinematics`).

One worker thread owns the port. It sends queued requests (moves, outputs, stop first) and, in
between, polls ``ST`` every ``poll_s``; the tick thread only reads the cached status and queues
requests, so nothing here blocks a tick. A long operation returns an `OpStatus` that the worker
finishes when the controller reports the move with that sequence number done, stopped or faulted.

Line faults are never retried and never guessed around: garbage, a wrong checksum, a reply with the
wrong sequence number (out of order or duplicated), no reply within ``reply_timeout_s`` and a port
that fails (unplugged) each latch a `DeviceFault` naming the cause. The worker then sends a
best-effort ``STOP``, fails every pending operation with that fault and ends; the controller's own
watchdog stops the arm if the host stays silent. `connect()` again to resume.

The transport is handed in (a pyserial port, or a port name / pyserial URL such as
``/dev/ttyACM0``, ``socket://host:port``), so tests run the real code over a pty null modem.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import serial

from algo.geometry import Pose
from devices.arm_model import KinematicArm
from devices.base import DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, Direction, Robot, RobotState
from devices.kinds import DeviceKind
from devices.params import Params
from devices.scara import protocol as p
from devices.scara.kinematics import ScaraConfig, ScaraKinematics
from devices.scara.motion import MoveRefused, check_joint_target, check_linear_target, check_rates

_READ_SLICE_S = 0.02     # one pyserial read waits at most this long, so every wait is bounded
_MODES = {"ready": "RUNNING", "unhomed": "NOT_HOMED", "homing": "HOMING", "unconfigured": "UNCONFIGURED",
          "fault": "FAULT"}
# The controller's NK codes as fault codes: most are the same word (the firmware refuses with the
# codes of `devices.scara.motion.MoveRefused`).
_NK_CODES = {"joint_limit": "joint_limit", "unreachable": "unreachable", "bad_target": "bad_target",
             "bad_speed": "bad_speed", "busy": "busy", "not_homed": "not_homed", "fault": "servo_fault",
             "protective_stop": "protective_stop", "unconfigured": "not_configured", "bad_args": "rejected",
             "unknown_command": "rejected", "bad_frame": "rejected_frame"}


class ClearCoreLink:
    """One request, one reply, over an open pyserial port; every reply is checked before use.

    Raises `DeviceFault` for every line fault: ``timeout`` (silent controller), ``garbage``,
    ``bad_checksum``, ``out_of_order``, ``duplicate_reply``, ``rejected_frame`` (the controller could
    not read our frame), ``link_lost`` (the port failed). A controller's ``NK`` is not a line fault:
    it comes back as a `Reply` with ``ok`` false.
    """

    def __init__(self, port: serial.SerialBase, *, device: str, reply_timeout_s: float,
                 last_seq: int = 0) -> None:
        self.port = port
        self.device = device
        self.reply_timeout_s = reply_timeout_s
        self._seq = last_seq      # a new link goes on counting, so no old reply can match a new request
        self._previous: int | None = None
        self._buffer = bytearray()
        self.last_frame_bytes = (0, 0)        # (request, reply) sizes of the last exchange

    def request(self, request: p.Request, timeout_s: float | None = None) -> p.Reply:
        seq = p.next_seq(self._seq)
        self._seq = seq
        frame = p.encode_request(seq, request)
        self.send(frame)
        try:
            reply = self._await(seq, request, timeout_s if timeout_s is not None else self.reply_timeout_s)
        finally:
            self._previous = seq
        return reply

    def resync(self, request: p.Request, timeout_s: float) -> p.Reply:
        """Send `request` and wait for its reply, skipping whatever else arrives first: at connect,
        replies to a previous connection's last requests (or the tail of a frame) may still be on
        the line. Only used for the opening HI; every later exchange is strict."""
        seq = p.next_seq(self._seq)
        self._seq = seq
        self.send(p.encode_request(seq, request))
        deadline = time.monotonic() + timeout_s
        while True:
            line = self._read_line(deadline, seq, request)
            try:
                reply = p.parse_reply(p.decode(line))
            except p.FrameError:
                continue
            if reply.seq == seq:
                self._previous = seq
                return reply

    @property
    def seq(self) -> int:
        return self._seq

    def send(self, frame: bytes) -> None:
        try:
            self.port.write(frame)
        except (serial.SerialException, OSError) as exc:
            raise self._lost(exc) from None

    def send_stop_unchecked(self) -> None:
        """Best effort, after a fault: a STOP frame, no reply awaited, errors ignored."""
        self._seq = p.next_seq(self._seq)
        with contextlib.suppress(Exception):
            self.port.write(p.encode_request(self._seq, p.Stop()))

    def _await(self, seq: int, request: p.Request, timeout_s: float) -> p.Reply:
        deadline = time.monotonic() + timeout_s
        line = self._read_line(deadline, seq, request)
        try:
            reply = p.parse_reply(p.decode(line))
        except p.FrameError as exc:
            code = "bad_checksum" if exc.kind == "checksum" else "garbage"
            what = "a reply with a wrong checksum" if code == "bad_checksum" else "garbage on the line"
            raise DeviceFault(self.device, f"{what} while waiting for the reply to {request.VERB} "
                              f"(request {seq}): {exc}", code=code) from None
        self.last_frame_bytes = (len(p.encode_request(seq, request)), len(line))
        if reply.seq == seq:
            return reply
        if reply.seq == p.UNREAD_SEQ and not reply.ok:
            raise DeviceFault(self.device, f"the controller could not read request {seq} ({request.VERB}) "
                              f"and discarded it ({reply.code}: {reply.reason}): the frame was corrupted on "
                              "the way to the controller", code="rejected_frame")
        if reply.seq == self._previous:
            raise DeviceFault(self.device, f"duplicated reply: got a second reply to request {reply.seq} "
                              f"while waiting for request {seq} ({request.VERB})", code="duplicate_reply")
        raise DeviceFault(self.device, f"out-of-order reply: got the reply to request {reply.seq} while "
                          f"waiting for request {seq} ({request.VERB})", code="out_of_order")

    def _read_line(self, deadline: float, seq: int, request: p.Request) -> bytes:
        while True:
            end = self._buffer.find(b"\n")
            if end >= 0:
                line = bytes(self._buffer[: end + 1])
                del self._buffer[: end + 1]
                return line
            if len(self._buffer) > p.MAX_FRAME:
                junk = bytes(self._buffer[:48])
                self._buffer.clear()
                raise DeviceFault(self.device, f"garbage on the line: {p.MAX_FRAME}+ bytes without a "
                                  f"frame end while waiting for request {seq} ({request.VERB}): {junk!r}",
                                  code="garbage")
            if time.monotonic() >= deadline:
                partial = f" (got {bytes(self._buffer)[:48]!r} so far)" if self._buffer else ""
                self._buffer.clear()
                raise DeviceFault(self.device, f"no reply to {request.VERB} (request {seq}) within "
                                  f"{self.reply_timeout_s:g} s{partial}: the controller is silent or the "
                                  "cable is disconnected", code="timeout")
            try:
                waiting = self.port.in_waiting
                chunk = self.port.read(waiting if waiting else 1)
            except (serial.SerialException, OSError) as exc:
                raise self._lost(exc) from None
            self._buffer.extend(chunk)

    def _lost(self, exc: BaseException) -> DeviceFault:
        return DeviceFault(self.device, f"serial port {self.port.port or self.port!r} failed ({exc}): "
                           "the cable or USB adapter is unplugged", code="link_lost")


@dataclass
class _Job:
    request: p.Request
    kind: Literal["motion", "io", "stop", "reset"]
    status: OpStatus[None] | None
    description: str
    created: float


@dataclass
class _Active:
    seq: int
    status: OpStatus[None]
    description: str


class ClearCoreScara(KinematicArm):
    """A SCARA on a ClearCore controller, over a serial line. Implements `Robot` and `DigitalIO`.

    Signals (ClearCore connector names): outputs ``io0``..``io5``, inputs ``di6``..``di8`` and
    ``a9``..``a12``. Extra operations: `home()` and `reset_fault()`.
    """

    kinematics: ScaraKinematics

    def __init__(self, transport: serial.SerialBase | str, *, name: str = "robot",
                 config: ScaraConfig | None = None, baud: int = 9600, reply_timeout_s: float = 0.5,
                 poll_s: float = 0.05, watchdog_s: float = 1.0, home_on_connect: bool = True,
                 busy_timeout_s: float = 10.0, on_connect: Callable[[], object] | None = None,
                 on_close: Callable[[], object] | None = None) -> None:
        self.name = name
        self.kinematics = ScaraKinematics(config)
        self.baud = baud
        self.reply_timeout_s = reply_timeout_s
        self.poll_s = poll_s
        self.watchdog_s = watchdog_s
        self.home_on_connect = home_on_connect
        self.busy_timeout_s = busy_timeout_s
        self._transport = transport
        self._on_connect = on_connect
        self._on_close = on_close
        self._port: serial.SerialBase | None = None
        self._link: ClearCoreLink | None = None
        self._thread: threading.Thread | None = None
        self._cond = threading.Condition()
        self._jobs: deque[_Job] = deque()
        self._in_flight: _Job | None = None
        self._active: _Active | None = None
        self._report: p.StatusReport | None = None
        self._home = self.kinematics.home_joints()
        self._link_fault: DeviceFault | None = None
        self._connected = False
        self._closing = False
        self._last_seq = 0
        self.firmware = ""

    # -- lifecycle -------------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        if self._connected and self._link_fault is None:
            return
        self._shutdown(DeviceFault(self.name, "reconnecting", code="not_connected"))
        deadline = time.monotonic() + timeout_s
        if self._on_connect is not None:
            try:
                self._on_connect()
            except Exception as exc:   # the far end could not start: say so as the link's fault
                raise DeviceFault(self.name, f"the link could not be started: {exc}", code="link_lost") from None
        port = self._open_port()
        link = ClearCoreLink(port, device=self.name, reply_timeout_s=self.reply_timeout_s,
                             last_seq=self._last_seq)
        try:
            self._handshake(link, deadline)
        except DeviceFault:
            self._last_seq = link.seq
            with contextlib.suppress(Exception):
                port.close()
            raise
        with self._cond:
            self._port, self._link = port, link
            self._link_fault = None
            self._connected = True
            self._closing = False
        self._thread = threading.Thread(target=self._run, name=f"clearcore {self.name}", daemon=True)
        self._thread.start()

    def _open_port(self) -> serial.SerialBase:
        try:
            if isinstance(self._transport, str):
                port = serial.serial_for_url(self._transport, baudrate=self.baud, timeout=_READ_SLICE_S,
                                             write_timeout=self.reply_timeout_s)
            else:
                port = self._transport
                port.timeout = _READ_SLICE_S
                port.write_timeout = self.reply_timeout_s
                if not port.is_open:
                    port.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise DeviceFault(self.name, f"cannot open serial port {self._transport!r}: {exc}",
                              code="link_lost") from None
        with contextlib.suppress(serial.SerialException, OSError):
            port.reset_input_buffer()   # bytes from before we opened the port belong to nobody
        return port

    def _exchange(self, link: ClearCoreLink, request: p.Request, deadline: float) -> p.Reply:
        left = deadline - time.monotonic()
        if left <= 0:
            raise DeviceFault(self.name, f"connect timed out before {request.VERB}", code="timeout")
        return link.request(request, min(self.reply_timeout_s, left))

    def _handshake(self, link: ClearCoreLink, deadline: float) -> None:
        hello = link.resync(p.Hello(), min(self.reply_timeout_s, max(0.0, deadline - time.monotonic())))
        try:
            info = p.HelloInfo.parse(hello.values)
        except p.ArgsError as exc:
            raise DeviceFault(self.name, f"the controller's HI reply is not understood: {exc}",
                              code="protocol") from None
        if info.version != p.PROTOCOL_VERSION:
            raise DeviceFault(self.name, f"controller firmware {info.firmware!r} speaks protocol "
                              f"{info.version}, this cell speaks {p.PROTOCOL_VERSION}", code="protocol")
        self.firmware = info.firmware
        c = self.kinematics.config
        requests: list[p.Request] = [
            p.Configure(len(c.axes), c.l1, c.l2, c.singularity_margin, self.watchdog_s),
            *(p.ConfigureAxis(i, a.steps_per_unit, a.offset, a.low, a.high, a.max_speed, a.max_accel)
              for i, a in enumerate(c.axes))]
        for request in requests:
            reply = self._exchange(link, request, deadline)
            if not reply.ok:
                raise DeviceFault(self.name, f"the controller refused its configuration ({request.VERB}): "
                                  f"{reply.code}: {reply.reason}", code="not_configured")
        report = self._status(link, deadline)
        if self.home_on_connect and report.mode == "unhomed":
            reply = self._exchange(link, p.Home(), deadline)
            if not reply.ok:
                raise DeviceFault(self.name, f"homing refused: {reply.code}: {reply.reason}",
                                  code="not_homed")
            while report.mode != "ready":
                if report.move_seq == reply.seq and report.move_state in ("stopped", "fault"):
                    raise DeviceFault(self.name, f"homing failed ({report.move_state}, fault {report.fault})",
                                      code="not_homed")
                if time.monotonic() > deadline:
                    raise DeviceFault(self.name, "homing did not finish within the connect timeout",
                                      code="timeout")
                time.sleep(min(self.poll_s, 0.01))
                report = self._status(link, deadline)

    def _status(self, link: ClearCoreLink, deadline: float | None = None, *, publish: bool = True) -> p.StatusReport:
        reply = link.request(p.Status()) if deadline is None else self._exchange(link, p.Status(), deadline)
        if not reply.ok:
            raise DeviceFault(self.name, f"the controller refused ST: {reply.code}: {reply.reason}",
                              code="protocol")
        try:
            report = p.StatusReport.parse(reply.values)
        except p.ArgsError as exc:
            raise DeviceFault(self.name, f"status reply not understood: {exc}", code="protocol") from None
        if report.mode != "unconfigured" and len(report.joints) != self.kinematics.joint_count:
            raise DeviceFault(self.name, f"controller reports {len(report.joints)} joints, the station "
                              f"configures {self.kinematics.joint_count}", code="protocol")
        if publish:
            with self._cond:
                self._report = report    # one object: joints, time and flags are always read together
        return report

    def close(self) -> None:
        self._shutdown(DeviceFault(self.name, "the robot was closed", code="not_connected"))
        if self._on_close is not None:
            self._on_close()

    def _shutdown(self, fault: DeviceFault) -> None:
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=2.0 + self.reply_timeout_s)
            self._thread = None
        with self._cond:
            pending = self._take_pending()
            self._connected = False
            if self._link is not None:
                self._last_seq = self._link.seq
            port, self._port, self._link = self._port, None, None
        if port is not None:
            with contextlib.suppress(Exception):
                port.close()
        for status in pending:
            status.set_exception(fault)

    def fault(self) -> DeviceFault | None:
        if self._link_fault is not None:
            return self._link_fault
        if not self._connected:
            return DeviceFault(self.name, "not connected", code="not_connected")
        report = self._report
        if report is not None and report.fault != "-":
            return self._controller_fault(report.fault)
        return None

    def _controller_fault(self, word: str) -> DeviceFault:
        if word.startswith("servo_fault"):
            _, _, index = word.partition(":")
            axis = self._axis_name(index)
            return DeviceFault(self.name, f"ClearPath servo fault on axis {axis}: the drives are disabled; "
                               "clear the cause, then reset_fault() and home()", code="servo_fault")
        if word == "protective_stop":
            return DeviceFault(self.name, "protective stop: the safety input DI-6 is asserted (light curtain "
                               "or door); the arm braked; clear it, then reset_fault()", code="protective_stop")
        if word == "host_timeout":
            return DeviceFault(self.name, "the controller stopped the arm: it heard nothing from the cell "
                               f"for {self.watchdog_s:g} s (watchdog)", code="host_timeout")
        return DeviceFault(self.name, f"controller fault {word!r}", code="fault")

    def _axis_name(self, index: str) -> str:
        axes = self.kinematics.config.axes
        return axes[int(index)].name if index.isdigit() and int(index) < len(axes) else index

    # -- the worker ---------------------------------------------------------------------------------------
    def _run(self) -> None:
        link = self._link
        assert link is not None
        next_poll = 0.0
        fresh = True          # the cached status was read after the last command
        while True:
            expired: list[tuple[OpStatus[None], DeviceFault | None]] = []
            with self._cond:
                while not self._closing and not self._jobs and time.monotonic() < next_poll:
                    self._cond.wait(timeout=max(0.0, next_poll - time.monotonic()))
                if self._closing:
                    return
                job = self._jobs.popleft() if self._jobs else None
                report = self._report
                if job is not None and job.kind == "motion" and (not fresh or (report is not None
                                                                               and report.moving)):
                    # A move is sent only on a status read after the last command, and only with the
                    # arm at rest: one asked for while the arm brakes from a stop starts at rest.
                    if fresh and time.monotonic() - job.created > self.busy_timeout_s:
                        assert job.status is not None
                        expired.append((job.status, DeviceFault(
                            self.name, f"{job.description}: the arm did not come to rest within "
                            f"{self.busy_timeout_s:g} s", code="busy")))
                    else:
                        self._jobs.appendleft(job)
                    job = None
                self._in_flight = job
            _apply(expired)
            try:
                if job is None:
                    self._on_status(self._status(link, publish=False))
                    fresh = True
                    next_poll = time.monotonic() + self.poll_s
                    continue
                reply = link.request(job.request)
            except DeviceFault as fault:
                self._latch(fault, link)
                return
            self._on_reply(job, reply)
            fresh = False
            next_poll = 0.0   # see what the request did at once

    def _on_reply(self, job: _Job, reply: p.Reply) -> None:
        finish: list[tuple[OpStatus[None], DeviceFault | None]] = []
        with self._cond:
            self._in_flight = None
            if job.kind == "motion":
                if not reply.ok:
                    assert job.status is not None
                    finish.append((job.status, DeviceFault(
                        self.name, f"the controller refused {job.description}: {reply.reason or reply.code}",
                        code=_NK_CODES.get(reply.code, "rejected"))))
                elif job.status is not None and job.status.done:
                    # Stopped while the request was on the wire: the controller has started it, so stop it.
                    self._queue_stop_locked()
                elif job.status is not None:
                    self._active = _Active(reply.seq, job.status, job.description)
            elif job.kind in ("io", "reset") and job.status is not None:
                if reply.ok:
                    if isinstance(job.request, p.SetOutput) and self._report is not None:
                        bit, old = 1 << job.request.pin, self._report.outputs
                        self._report = replace(self._report, outputs=old | bit if job.request.value else old & ~bit)
                    finish.append((job.status, None))
                else:
                    finish.append((job.status, DeviceFault(
                        self.name, f"the controller refused {job.description}: {reply.code}: {reply.reason}",
                        code=_NK_CODES.get(reply.code, "rejected"))))
        _apply(finish)

    def _on_status(self, report: p.StatusReport) -> None:
        # The report (which `fault()` reads) and the fate of the running move are one update, under the
        # lock: whoever sees the controller's fault also sees the move failed by it (issue 18).
        finish: list[tuple[OpStatus[None], DeviceFault | None]] = []
        with self._cond:
            self._report = report        # one object: joints, time and flags are always read together
            active = self._active
            if active is None:
                return
            if report.move_seq != active.seq:
                self._active = None
                finish.append((active.status, DeviceFault(
                    self.name, f"{active.description}: the controller reports move {report.move_seq}, "
                    f"not ours ({active.seq})", code="protocol")))
            elif report.move_state == "done":
                self._active = None
                finish.append((active.status, None))
            elif report.move_state == "stopped":
                self._active = None
                finish.append((active.status, DeviceFault(self.name, f"{active.description} was stopped",
                                                          code="stopped")))
            elif report.move_state == "fault":
                self._active = None
                cause = self._controller_fault(report.fault if report.fault != "-" else "unknown")
                finish.append((active.status, DeviceFault(
                    self.name, f"{active.description} failed: {cause.reason}", code=cause.code)))
            _apply(finish)

    def _latch(self, fault: DeviceFault, link: ClearCoreLink) -> None:
        # The latched fault and the failure of every pending operation are one update, under the lock:
        # nobody can see the fault with a move still unfinished (statuses' callbacks run under it too).
        with self._cond:
            if self._link_fault is None:
                self._link_fault = fault
            for status in self._take_pending():
                status.set_exception(fault)
        if fault.code != "link_lost":
            link.send_stop_unchecked()

    def _take_pending(self) -> list[OpStatus[None]]:
        """Every unfinished operation, removed from the queue (call under the lock)."""
        pending = [j.status for j in self._jobs if j.status is not None]
        if self._in_flight is not None and self._in_flight.status is not None:
            pending.append(self._in_flight.status)
        if self._active is not None:
            pending.append(self._active.status)
        self._jobs.clear()
        self._in_flight = None
        self._active = None
        return pending

    def _queue_stop_locked(self) -> None:
        if not any(j.kind == "stop" for j in self._jobs):
            self._jobs.appendleft(_Job(p.Stop(), "stop", None, "stop", time.monotonic()))
        self._cond.notify_all()

    def _submit(self, job: _Job) -> OpStatus[None]:
        assert job.status is not None
        with self._cond:
            refusal = self._refusal()
            if refusal is not None:
                job.status.set_exception(refusal)
                return job.status
            moving = (self._active is not None or any(j.kind == "motion" for j in self._jobs)
                      or (self._in_flight is not None and self._in_flight.kind == "motion"))
            if job.kind == "motion" and moving:
                job.status.set_exception(DeviceFault(
                    self.name, f"{job.description}: another move is running (stop it or wait)", code="busy"))
                return job.status
            self._jobs.append(job)
            self._cond.notify_all()
        return job.status

    def _refusal(self) -> DeviceFault | None:
        if self._link_fault is not None:
            return self._link_fault
        if not self._connected:
            return DeviceFault(self.name, "not connected: call connect() first", code="not_connected")
        return None

    # -- Robot (joint_count, joint_limits, reach_error: KinematicArm) ---------------------------------------
    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        target = tuple(float(q) for q in joints)
        description = "move_joints to (" + ", ".join(f"{q:.4f}" for q in target) + ")"
        status: OpStatus[None] = OpStatus(description)
        try:
            check_rates(speed, accel, linear=False)
            check_joint_target(self.kinematics, target)
        except MoveRefused as exc:
            status.set_exception(DeviceFault(self.name, f"{description}: {exc}", code=exc.code))
            return status
        return self._submit(_Job(p.MoveJoints(target, speed, accel), "motion", status, description,
                                 time.monotonic()))

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        description = f"move_linear to {pose}"
        status: OpStatus[None] = OpStatus(description)
        try:
            check_rates(speed, accel, linear=True)
            check_linear_target(self.kinematics, self.joint_positions(), pose)
        except MoveRefused as exc:
            status.set_exception(DeviceFault(self.name, f"{description}: {exc}", code=exc.code))
            return status
        request = p.MoveLinear(pose.x, pose.y, pose.z, pose.rz, speed, accel)
        return self._submit(_Job(request, "motion", status, description, time.monotonic()))

    def home(self) -> OpStatus[None]:
        """Home every axis (motors to count 0); finishes when the controller reports it done."""
        return self._submit(_Job(p.Home(), "motion", OpStatus("home"), "home", time.monotonic()))

    def reset_fault(self) -> OpStatus[None]:
        """Clear a latched servo fault; home() again afterwards."""
        return self._submit(_Job(p.ResetFault(), "reset", OpStatus("reset_fault"), "reset_fault",
                                 time.monotonic()))

    def stop(self) -> None:
        fault = DeviceFault(self.name, "stopped by stop()", code="stopped")
        with self._cond:
            cancelled = [j.status for j in self._jobs if j.kind == "motion" and j.status is not None]
            self._jobs = deque(j for j in self._jobs if j.kind != "motion")
            if self._in_flight is not None and self._in_flight.kind == "motion" and self._in_flight.status:
                cancelled.append(self._in_flight.status)
            if self._active is not None:
                cancelled.append(self._active.status)
                self._active = None
            if self._connected and self._link_fault is None:
                self._queue_stop_locked()
        for status in cancelled:
            status.set_exception(fault)

    def tcp_pose(self) -> Pose:
        return self.kinematics.forward(self.joint_positions())

    def joint_positions(self) -> tuple[float, ...]:
        """The last reported joints (the home joints before the first report)."""
        report = self._report
        return report.joints if report is not None and report.joints else self._home

    def state(self) -> RobotState:
        report = self._report
        if not self._connected or self._link_fault is not None or report is None:
            return RobotState("DISCONNECTED", "UNKNOWN", program_running=False,
                              timestamp=report.time_ms / 1000.0 if report is not None else 0.0)
        protective = report.fault == "protective_stop"
        safety = ("FAULT" if report.fault.startswith("servo_fault") else
                  "PROTECTIVE_STOP" if protective else "NORMAL")
        return RobotState(_MODES.get(report.mode, report.mode.upper()), safety, protective_stop=protective,
                          program_running=True, moving=report.moving, timestamp=report.time_ms / 1000.0)

    # -- DigitalIO ------------------------------------------------------------------------------------------
    def signals(self) -> Mapping[str, Direction]:
        return p.signal_directions()

    def read(self, signal: str) -> bool:
        if signal in p.OUTPUT_PINS:
            bit, mask = p.OUTPUT_PINS[signal], "outputs"
        elif signal in p.INPUT_PINS:
            bit, mask = p.INPUT_PINS[signal], "inputs"
        else:
            raise KeyError(f"{self.name}: unknown signal {signal!r} (known: {', '.join(self.signals())})")
        report = self._report
        return bool(report is not None and getattr(report, mask) >> bit & 1)

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        description = f"write {signal} = {int(bool(value))}"
        status: OpStatus[None] = OpStatus(description)
        if signal not in p.OUTPUT_PINS:
            known = signal in p.INPUT_PINS
            reason = "is an input" if known else "is not a signal of this controller"
            status.set_exception(DeviceFault(self.name, f"{description}: {signal!r} {reason} (outputs: "
                                             f"{', '.join(p.OUTPUT_PINS)})",
                                             code="not_an_output" if known else "unknown_signal"))
            return status
        return self._submit(_Job(p.SetOutput(p.OUTPUT_PINS[signal], bool(value)), "io", status, description,
                                 time.monotonic()))


def _apply(finish: list[tuple[OpStatus[None], DeviceFault | None]]) -> None:
    for status, fault in finish:
        if fault is None:
            status.set_finished()
        else:
            status.set_exception(fault)


# -- configuration ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkSettings:
    """What a ``clearcore`` device table says (see `read_link_settings`)."""

    port: str | None
    baud: int
    reply_timeout_s: float
    poll_s: float
    watchdog_s: float
    home_on_connect: bool
    config: ScaraConfig


def read_link_settings(params: Params, *, need_port: bool = True) -> LinkSettings:
    """Read ``port`` (device or pyserial URL), ``baud`` (9600, as the paper), ``reply_timeout_s``,
    ``poll_s``, ``watchdog_s`` (0 turns the controller's host watchdog off), ``home_on_connect`` and
    the ``kinematics`` table (`ScaraConfig.from_params`). The caller calls ``params.finish()``."""
    port = params.get_str("port") if need_port else params.get_str("port", None)
    baud = params.get_int("baud", 9600, min=300, max=4_000_000)
    reply_timeout_s = params.get_float("reply_timeout_s", 0.5, positive=True)
    poll_s = params.get_float("poll_s", 0.05, positive=True)
    watchdog_s = params.get_float("watchdog_s", 1.0, min=0.0)
    home_on_connect = params.get_bool("home_on_connect", True)
    if 0 < watchdog_s <= reply_timeout_s:
        raise params.error("watchdog_s", f"must be longer than reply_timeout_s ({reply_timeout_s:g} s), "
                           "or 0 for off")
    table = params.table("kinematics", {})
    config = ScaraConfig.from_params(table)
    table.finish()
    return LinkSettings(port, baud, reply_timeout_s, poll_s, watchdog_s, home_on_connect, config)


def build(ctx: BuildContext) -> ClearCoreScara:
    """The ``clearcore`` device kind: ``robot = { kind = "clearcore", port = "/dev/ttyACM0" }``."""
    settings = read_link_settings(ctx.params)
    ctx.params.finish()
    assert settings.port is not None
    return ClearCoreScara(settings.port, name=ctx.role, config=settings.config, baud=settings.baud,
                          reply_timeout_s=settings.reply_timeout_s, poll_s=settings.poll_s,
                          watchdog_s=settings.watchdog_s, home_on_connect=settings.home_on_connect)


KIND = DeviceKind("clearcore", build=build, simulated_as="simulate_scara", provides=(Robot, DigitalIO))
