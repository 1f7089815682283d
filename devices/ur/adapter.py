"""The real UR arm through ur-rtde: `devices.interfaces.Robot` and `DigitalIO` for a station.

The ur-rtde objects live in a worker process (`devices.ur.worker`) behind a watchdog
(`devices.ur.link`), because the library can block or crash (issue 5: a silent peer blocks its
constructors forever, a ``moveL`` after a link loss can hang for a minute, a malformed pose once
segfaulted). So:

- every request has a bounded timeout; `connect(timeout_s)` returns or raises within its timeout;
- reads (`tcp_pose`, `read`, `state`) return the state the worker last reported: they never wait;
- the controller time must keep advancing: stale data, a lost link, a silent or dead worker, a
  protective stop, an e-stop or a stopped program become a `DeviceFault` whose reason carries the
  robot's own mode / safety / runtime words;
- every target is checked here with the UR5 model (finite, within the joint limits, reachable, a
  straight line that avoids singularities) before anything reaches the library;
- after a link fault the worker is killed (ur-rtde's own reconnect loop dies with it); the adapter
  reconnects only when the station calls `connect()` again.

Units at this interface are the cell's (mm, mm/s, rotation vectors, rad); the library gets metres.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from algo.geometry import Pose
from devices.base import Clock, DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.interfaces import DigitalIO, Direction, Robot, RobotState
from devices.kinds import DeviceKind
from devices.ur.kinematics import UR5_JOINT_LIMITS, URKinematics, joint_values, pose_error, rotation_between
from devices.ur.link import WorkerLink
from devices.ur.modes import fault_from_state, robot_mode_name, runtime_state_name, safety_mode_name
from devices.ur.sim import MotionLimits, ur_signals


@dataclass(frozen=True)
class URSettings:
    """How the adapter talks to one controller (every field has a station-TOML key, see `build`)."""

    host: str
    request_timeout_s: float = 1.0       # any request (move, stop, write) answered within this
    stale_after_s: float = 0.5           # controller time frozen this long = stale data = fault
    probe_timeout_s: float = 2.0         # plain TCP connect to port 30004 before the library starts
    frequency: float = -1.0              # RTDE rate; -1: the controller's (125 Hz CB3, 500 Hz e-Series)
    upper_range_registers: bool = False  # use RTDE registers 24..47 (leave 0..23 to a fieldbus)
    tcp_offset: Pose | None = None       # sent to the controller with setTcp on connect
    joint_limits: tuple[tuple[float, float], ...] = UR5_JOINT_LIMITS
    arrival_tolerance_mm: float = 1.0    # a finished move must end this close to its target
    arrival_tolerance_rad: float = 0.01
    state_period_s: float = 0.008        # how often the worker reports the robot state
    close_grace_s: float = 1.0
    limits: MotionLimits = field(default_factory=MotionLimits)


@dataclass
class _Move:
    status: OpStatus[None]
    kind: Literal["joints", "linear"]
    target: tuple[float, ...]            # joints (rad) or pose (mm, rad)
    accel_si: float
    operation: int | None = None
    ended_short_at: float | None = None  # controller time its operation was first seen ended short of the target


@dataclass
class _Write:
    status: OpStatus[None]
    signal: str
    value: bool
    deadline: float
    acknowledged: bool = False


# stopL deceleration (m/s^2) when the arm moves with no move of ours running (after a restart).
_DEFAULT_STOP_DECEL = 2.0
# A move's operation ends in the control interface's RTDE stream (the async word), its cause shows in the
# receive interface's (the safety mode): two connections, each read by its own thread, and a loaded run saw the
# first a package ahead, a protective stop read as "stopped short". A move that ended short waits this much
# controller time on the receive stream for a cause before it is failed as stopped (issue 18).
CAUSE_GRACE_S = 0.1


def _operation(word: int) -> tuple[int, bool]:
    """(operation id, running) from ur-rtde's async progress register (bits 24-30, bit 15)."""
    return (word >> 24) & 0x7F, bool(word & 0x8000)


class URRobot:
    """A UR arm over ur-rtde. Build it with `build(ctx)`; the station calls `connect(timeout_s)`."""

    def __init__(self, name: str, settings: URSettings, clock: Clock | None = None) -> None:
        self.name = name
        self.settings = settings
        self.clock = clock
        self.kinematics = URKinematics(tcp_offset=settings.tcp_offset, joint_limits=settings.joint_limits)
        self._signals = ur_signals()
        self._lock = threading.RLock()
        self._link: WorkerLink | None = None
        self._link_fault: DeviceFault | None = None
        self._state: dict[str, Any] | None = None
        self._controller_time = -1.0
        self._controller_time_seen = 0.0
        self._move: _Move | None = None
        self._writes: list[_Write] = []
        self._connected = False

    # -- Device ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        """Start a worker and connect the three ur-rtde interfaces within `timeout_s`."""
        started = time.monotonic()
        self.close()
        with self._lock:
            self._link_fault = None
            self._state = None
            self._controller_time = -1.0
        link = WorkerLink(self.name, on_state=self._on_state, on_lost=self._on_lost,
                          period_s=self.settings.state_period_s, stale_after_s=self.settings.stale_after_s)
        self._link = link
        done = threading.Event()
        answer: dict[str, Any] = {}

        def on_reply(ok: bool, value: Any) -> None:
            answer.update(ok=ok, value=value)
            done.set()

        s = self.settings
        args = {"host": s.host, "frequency": s.frequency, "upper_range_registers": s.upper_range_registers,
                "probe_timeout_s": min(s.probe_timeout_s, timeout_s),
                "tcp_offset_m": None if s.tcp_offset is None else _pose_to_si(s.tcp_offset)}
        link.start()
        remaining = max(0.05, timeout_s - (time.monotonic() - started))
        if not link.request("connect", args, remaining, on_reply):
            self._give_up(link)
            raise DeviceFault(self.name, f"{s.host}: the ur-rtde worker did not start", code="link_lost")
        done.wait(remaining + 0.5)
        if not answer.get("ok"):
            value = answer.get("value") or {}
            message = value.get("message", f"no answer within {timeout_s:g} s") if isinstance(value, dict) \
                else str(value)
            code = value.get("kind", "timeout") if isinstance(value, dict) else "timeout"
            self._give_up(link)
            raise DeviceFault(self.name, message if s.host in message else f"{s.host}: {message}",
                              code=_connect_code(code))
        # The first state report proves the data flows; wait for it within what is left.
        deadline = started + timeout_s
        while self._state is None and time.monotonic() < deadline and link.lost is None:
            time.sleep(0.005)
        if self._state is None:
            reason = link.lost[0] if link.lost else f"no robot state within {timeout_s:g} s"
            self._give_up(link)
            raise DeviceFault(self.name, f"{s.host}: {reason}", code="timeout")
        self._connected = True

    def _give_up(self, link: WorkerLink) -> None:
        link.close(0.0)
        self._link = None

    def close(self) -> None:
        link, self._link = self._link, None
        self._connected = False
        with self._lock:
            move, self._move = self._move, None
            writes, self._writes = self._writes, []
        closed = DeviceFault(self.name, "the robot was closed", code="stopped")
        if move is not None:
            move.status.set_exception(closed)
        for write in writes:
            write.status.set_exception(closed)
        if link is not None:
            link.close(self.settings.close_grace_s)

    @property
    def worker_pid(self) -> int | None:
        """Process id of the ur-rtde worker while it runs, else None (for diagnostics and tests)."""
        link = self._link
        return link.pid if link is not None else None

    def fault(self) -> DeviceFault | None:
        with self._lock:
            if self._link_fault is not None:
                return self._link_fault
            if not self._connected or self._state is None:
                return DeviceFault(self.name, "not connected", code="not_connected")
            return fault_from_state(self.name, self._robot_state(), self._runtime_word())

    # -- Robot ----------------------------------------------------------------------------------
    def joint_count(self) -> int:
        return 6

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        return self.kinematics.joint_limits

    def reach_error(self, pose: Pose) -> str | None:
        return self.kinematics.reach_error(pose, self._known_joints())

    def _known_joints(self) -> tuple[float, ...] | None:
        q = self.joint_positions()
        return q if all(math.isfinite(v) for v in q) else None

    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        description = "move_joints"
        values = joint_values(joints)
        if values is None:
            return self._refuse(description, f"joint target {joints!r} is not a list of numbers", "bad_target")
        target = values
        limits = self.settings.limits
        refusal = self._speed_error(speed, accel, limits.joint_speed, limits.joint_accel, "rad/s", "rad/s^2")
        if refusal is None:
            error = self.kinematics.joints_error(target)
            if error is not None:
                refusal = (error, "joint_limit" if "limits" in error else "bad_target")
        if refusal is not None:
            return self._refuse(description, *refusal)
        return self._start(_Move(OpStatus(description), "joints", target, float(accel)), list(target),
                           float(speed), float(accel))

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        description = f"move_linear {pose}"
        limits = self.settings.limits
        refusal = self._speed_error(speed, accel, limits.linear_speed, limits.linear_accel, "mm/s", "mm/s^2")
        if refusal is None:
            error = pose_error(pose)
            if error is not None:
                refusal = (error, "bad_target")
        if refusal is None:
            q = self._known_joints()
            error = (self.kinematics.reach_error(pose) if q is None
                     else self.kinematics.linear_path_error(q, pose))
            if error is not None:
                refusal = (error, "unreachable")
        if refusal is not None:
            return self._refuse(description, *refusal)
        return self._start(_Move(OpStatus(description), "linear", tuple(pose), float(accel) / 1000.0),
                           _pose_to_si(pose), float(speed) / 1000.0, float(accel) / 1000.0)

    def stop(self) -> None:
        """Brake now (stopL / stopJ at the move's acceleration); never blocks."""
        with self._lock:
            move, self._move = self._move, None
            link = self._link
            running = self._state is not None and _operation(int(self._state.get("async", 0)))[1]
        if move is not None:
            move.status.set_exception(DeviceFault(self.name, "stopped on request", code="stopped"))
        if link is None or (move is None and not running):
            return
        kind = move.kind if move is not None else "linear"
        decel = move.accel_si if move is not None else _DEFAULT_STOP_DECEL
        link.request("stop", {"kind": kind, "decel": decel}, self.settings.request_timeout_s,
                     lambda ok, value: None)

    def tcp_pose(self) -> Pose:
        with self._lock:
            state = self._state
        if state is None:
            return Pose(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
        return _pose_from_si(state["tcp"])

    def joint_positions(self) -> tuple[float, ...]:
        with self._lock:
            state = self._state
        if state is None:
            return (math.nan,) * 6
        return tuple(float(v) for v in state["q"])

    def state(self) -> RobotState:
        with self._lock:
            return self._robot_state()

    def unlock_protective_stop(self) -> OpStatus[None]:
        """Ask the dashboard server to unlock a protective stop (after a person checked the cell)."""
        status: OpStatus[None] = OpStatus("unlock protective stop")

        def on_reply(ok: bool, value: Any) -> None:
            if ok:
                status.set_finished(None)
            else:
                status.set_exception(DeviceFault(self.name, _message(value), code="refused"))

        timeout = self.settings.request_timeout_s
        if self._link is None or not self._link.request("unlock_protective_stop", {"timeout_s": timeout},
                                                        timeout + 0.5, on_reply):
            status.set_exception(self.fault() or DeviceFault(self.name, "not connected", code="not_connected"))
        return status

    # -- DigitalIO ------------------------------------------------------------------------------
    def signals(self) -> Mapping[str, Direction]:
        return dict(self._signals)

    def read(self, signal: str) -> bool:
        if signal not in self._signals:
            raise KeyError(f"{self.name}: no signal {signal!r} (UR signals: digital_in0..7, "
                           "digital_out0..7, tool_in0..1, tool_out0..1)")
        with self._lock:
            state = self._state
        if state is None:
            return False
        return _bit(state, signal)

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        description = f"write {signal}={value}"
        direction = self._signals.get(signal)
        if direction is None:
            return self._refuse(description, f"no signal {signal!r}", "unknown_signal")
        if direction != "out":
            return self._refuse(description, f"{signal} is an input, it cannot be written", "not_an_output")
        link_fault = self._link_only_fault()
        if link_fault is not None:
            return OpStatus.failed(link_fault, description)
        write = _Write(OpStatus(description), signal, bool(value),
                       time.monotonic() + self.settings.request_timeout_s)
        with self._lock:
            self._writes.append(write)
            link = self._link

        def on_reply(ok: bool, answer: Any) -> None:
            if ok and answer:
                write.acknowledged = True
                return
            if not ok and isinstance(answer, dict) and answer.get("link"):
                return                     # the link ended: `_on_lost` fails the write with its fault
            self._finish_write(write, DeviceFault(self.name, f"writing {signal} failed: {_message(answer)}",
                                                  code=_reply_code(answer)))

        if link is None or not link.request("write", {"signal": signal, "value": bool(value)},
                                            self.settings.request_timeout_s, on_reply):
            self._finish_write(write, self.fault() or DeviceFault(self.name, "link down", code="link_lost"))
        return write.status

    # -- from the link's thread -----------------------------------------------------------------
    def _on_state(self, state: dict[str, Any]) -> None:
        if "error" in state:
            self._abort_link(f"ur-rtde failed to report the robot state: {state['error']}", "link_lost")
            return
        now = time.monotonic()
        with self._lock:
            self._state = state
            if state["timestamp"] != self._controller_time:
                self._controller_time = state["timestamp"]
                self._controller_time_seen = now
            stale_for = now - self._controller_time_seen
            healthy = state["connected"] and stale_for <= self.settings.stale_after_s
            if healthy:
                # The new state (which `fault()` reads) and the fate of the running move are one update:
                # whoever sees a protective stop also sees the move failed by it (issue 18).
                self._check_move(state)
        if not state["connected"]:
            self._abort_link(f"lost the RTDE link to {self.settings.host} (ur-rtde reports it disconnected; "
                             f"controller time stopped at {state['timestamp']:.3f} s)", "link_lost")
            return
        if stale_for > self.settings.stale_after_s:
            self._abort_link(f"RTDE data from {self.settings.host} is stale: controller time stuck at "
                             f"{state['timestamp']:.3f} s for {stale_for:.1f} s", "stale")
            return
        self._check_writes(state, now)

    def _on_lost(self, reason: str, code: str) -> None:
        where = "" if self.settings.host in reason else f"{self.settings.host}: "
        fault = DeviceFault(self.name, f"{where}{reason}; reconnect to retry", code=code)
        with self._lock:
            if self._link_fault is None:
                self._link_fault = fault
            fault = self._link_fault
            move, self._move = self._move, None
            writes, self._writes = self._writes, []
            # Failed under the same lock as the fault is latched: one update (issue 18).
            if move is not None:
                move.status.set_exception(fault)
            for write in writes:
                write.status.set_exception(fault)

    def _abort_link(self, reason: str, code: str) -> None:
        link = self._link
        if link is not None:
            link.abort(reason, code)
        else:
            self._on_lost(reason, code)

    def _check_move(self, state: dict[str, Any]) -> None:
        with self._lock:
            move = self._move
            if move is None:
                return
            fault = fault_from_state(self.name, self._robot_state(), self._runtime_word())
            if fault is None and move.operation is None:
                return
            operation, running = _operation(int(state["async"]))
            if fault is None and (operation != move.operation or running):
                return
            error = None if fault is not None else self._arrival_error(move, state)
            if error is not None:
                now = float(state["timestamp"])
                if move.ended_short_at is None:
                    move.ended_short_at = now
                if now - move.ended_short_at < CAUSE_GRACE_S:
                    return
            self._move = None
            if fault is not None:
                move.status.set_exception(DeviceFault(self.name, f"the move failed: {fault.reason}",
                                                      code=fault.code))
            elif error is None:
                move.status.set_finished(None)
            else:
                move.status.set_exception(DeviceFault(self.name, error, code="stopped"))

    def _arrival_error(self, move: _Move, state: dict[str, Any]) -> str | None:
        s = self.settings
        if move.kind == "joints":
            worst = max(abs(a - b) for a, b in zip(state["q"], move.target))
            if worst > s.arrival_tolerance_rad:
                return f"the arm stopped {math.degrees(worst):.2f} deg short of the joint target"
            return None
        pose, target = _pose_from_si(state["tcp"]), Pose(*move.target)
        if pose.distance_to(target) > s.arrival_tolerance_mm or \
                rotation_between(pose, target) > s.arrival_tolerance_rad:
            return f"the arm stopped {pose.distance_to(target):.1f} mm short of {target}"
        return None

    def _check_writes(self, state: dict[str, Any], now: float) -> None:
        with self._lock:
            writes = list(self._writes)
        for write in writes:
            if write.acknowledged and _bit(state, write.signal) == write.value:
                self._finish_write(write, None)
            elif now > write.deadline:
                self._finish_write(write, DeviceFault(
                    self.name, f"{write.signal} did not read back {write.value} within "
                               f"{self.settings.request_timeout_s:g} s", code="timeout"))

    def _finish_write(self, write: _Write, fault: DeviceFault | None) -> None:
        with self._lock:
            if write in self._writes:
                self._writes.remove(write)
        if fault is None:
            write.status.set_finished(None)
        else:
            write.status.set_exception(fault)

    # -- internals ------------------------------------------------------------------------------
    def _start(self, move: _Move, target_si: list[float], speed_si: float, accel_si: float) -> OpStatus[None]:
        with self._lock:
            fault = self.fault()
            if fault is not None:
                return OpStatus.failed(fault, move.status.description)
            if self._move is not None:
                return OpStatus.failed(DeviceFault(self.name, "a move is already running: stop it first",
                                                   code="busy"), move.status.description)
            self._move = move
            link = self._link
        op = "move_joints" if move.kind == "joints" else "move_linear"

        def on_reply(ok: bool, value: Any) -> None:
            if not ok and isinstance(value, dict) and value.get("link"):
                return                     # the link ended: `_on_lost` fails the move with its fault
            if ok and value.get("accepted") and value.get("started"):
                with self._lock:
                    if self._move is move:
                        move.operation = int(value["operation"])
                return
            if ok and value.get("accepted"):
                fault = DeviceFault(self.name, "the controller accepted the move but never started it",
                                    code="refused")
            elif ok:
                fault = self._refusal_fault(value.get("state"))
            else:
                fault = DeviceFault(self.name, f"the move was refused: {_message(value)}", code=_reply_code(value))
            with self._lock:
                if self._move is move:
                    self._move = None
            move.status.set_exception(fault)

        if link is None or not link.request(op, {"target": target_si, "speed": speed_si, "accel": accel_si},
                                            self.settings.request_timeout_s, on_reply):
            with self._lock:
                if self._move is move:
                    self._move = None
            move.status.set_exception(self.fault() or DeviceFault(self.name, "link down", code="link_lost"))
        return move.status

    def _refusal_fault(self, state: dict[str, Any] | None) -> DeviceFault:
        if state is not None:
            with self._lock:
                self._state = {**(self._state or {}), **state}
                fault = fault_from_state(self.name, self._robot_state(), self._runtime_word())
            if fault is not None:
                return DeviceFault(self.name, f"the move was refused: {fault.reason}", code=fault.code)
        return DeviceFault(self.name, "the controller refused the move (ur-rtde returned false)", code="refused")

    def _link_only_fault(self) -> DeviceFault | None:
        with self._lock:
            if self._link_fault is not None:
                return self._link_fault
            if not self._connected or self._link is None:
                return DeviceFault(self.name, "not connected", code="not_connected")
            return None

    def _robot_state(self) -> RobotState:
        state = self._state
        if state is None:
            return RobotState(mode="DISCONNECTED", safety="UNDEFINED_SAFETY_MODE", program_running=False)
        _, running = _operation(int(state.get("async", 0)))
        return RobotState(
            mode="DISCONNECTED" if self._link_fault is not None else robot_mode_name(state["robot_mode"]),
            safety=safety_mode_name(state["safety_mode"]),
            protective_stop=bool(state["protective_stop"]), emergency_stop=bool(state["emergency_stop"]),
            program_running=bool(state["program_running"]),
            # Moving once the controller runs the move (its async operation), not when it is only
            # requested: a stop injected before the controller took the move is a refusal.
            moving=running or (self._move is not None and self._move.operation is not None),
            timestamp=float(state["timestamp"]))

    def _runtime_word(self) -> str | None:
        state = self._state
        return None if state is None else runtime_state_name(int(state["runtime_state"]))

    def _refuse(self, description: str, reason: str, code: str) -> OpStatus[None]:
        return OpStatus.failed(DeviceFault(self.name, reason, code=code), description)

    @staticmethod
    def _speed_error(speed: float, accel: float, max_speed: float, max_accel: float, speed_unit: str,
                     accel_unit: str) -> tuple[str, str] | None:
        for label, value, top, unit in (("speed", speed, max_speed, speed_unit),
                                        ("acceleration", accel, max_accel, accel_unit)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
                    or not 0 < value <= top:
                return f"{label} {value!r} {unit} is not within (0, {top:g}]", "bad_speed"
        return None


def _bit(state: dict[str, Any], signal: str) -> bool:
    # actual_digital_*_bits (RTDE guide): bits 0-7 standard, 16-17 tool.
    if signal.startswith("digital_in"):
        return bool((state["din"] >> int(signal[10:])) & 1)
    if signal.startswith("digital_out"):
        return bool((state["dout"] >> int(signal[11:])) & 1)
    if signal.startswith("tool_in"):
        return bool((state["din"] >> (16 + int(signal[7:]))) & 1)
    return bool((state["dout"] >> (16 + int(signal[8:]))) & 1)


def _pose_to_si(pose: Pose) -> list[float]:
    return [pose.x / 1000.0, pose.y / 1000.0, pose.z / 1000.0, pose.rx, pose.ry, pose.rz]


def _pose_from_si(values: Sequence[float]) -> Pose:
    return Pose(values[0] * 1000.0, values[1] * 1000.0, values[2] * 1000.0, values[3], values[4], values[5])


def _message(value: Any) -> str:
    if isinstance(value, dict):
        return str(value.get("message", value))
    return str(value)


def _reply_code(value: Any) -> str:
    kind = value.get("kind", "refused") if isinstance(value, dict) else "refused"
    return {"library": "refused", "error": "refused"}.get(kind, kind)


def _connect_code(kind: str) -> str:
    return {"library": "connect_failed", "error": "connect_failed"}.get(kind, kind)


def build(ctx: BuildContext) -> URRobot:
    """Factory for ``kind = "ur_rtde"``: a UR arm and its I/O through ur-rtde.

    Keys: ``host`` (required), ``request_timeout_s``, ``stale_after_s``, ``probe_timeout_s``,
    ``frequency`` (Hz), ``upper_range_registers``, ``tcp_offset`` ([x, y, z, rx, ry, rz] in mm and
    rad), ``joint_limits_min`` / ``joint_limits_max`` (6 angles in rad), ``arrival_tolerance_mm``,
    ``arrival_tolerance_rad``.
    """
    p = ctx.params
    host = p.get_str("host")
    if not host.strip():
        raise p.error("host", "expected the controller's address, got an empty string")
    lows = p.get_floats("joint_limits_min", None, length=6)
    highs = p.get_floats("joint_limits_max", None, length=6)
    limits = list(UR5_JOINT_LIMITS)
    if lows is not None or highs is not None:
        lows = lows or [lo for lo, _ in UR5_JOINT_LIMITS]
        highs = highs or [hi for _, hi in UR5_JOINT_LIMITS]
        for i, (lo, hi) in enumerate(zip(lows, highs)):
            if not lo < hi:
                raise p.error("joint_limits_min", f"joint {i}: the low limit {lo:g} is not below the high {hi:g}")
        limits = list(zip(lows, highs))
    tcp = p.get_floats("tcp_offset", None, length=6)
    settings = URSettings(
        host=host.strip(),
        request_timeout_s=p.get_float("request_timeout_s", 1.0, positive=True),
        stale_after_s=p.get_float("stale_after_s", 0.5, positive=True),
        probe_timeout_s=p.get_float("probe_timeout_s", 2.0, positive=True),
        frequency=p.get_float("frequency", -1.0, max=500.0),
        upper_range_registers=p.get_bool("upper_range_registers", False),
        tcp_offset=Pose.from_seq(tcp) if tcp is not None else None,
        joint_limits=tuple(limits),
        arrival_tolerance_mm=p.get_float("arrival_tolerance_mm", 1.0, positive=True),
        arrival_tolerance_rad=p.get_float("arrival_tolerance_rad", 0.01, positive=True),
    )
    if settings.frequency != -1.0 and settings.frequency <= 0:
        raise p.error("frequency", f"expected a rate in Hz (or -1 for the controller's), got {settings.frequency:g}")
    p.finish()
    return URRobot(ctx.role, settings, ctx.clock)


KIND = DeviceKind("ur_rtde", build=build, simulated_as="simulate_ur5", provides=(Robot, DigitalIO))
