"""A simulated UR5 arm with the UR controller's digital I/O, stepped on the station clock.

It implements `devices.interfaces.Robot` and `DigitalIO` (UR signal names) and `devices.base.
Steppable`: the station calls `step(now)` once per tick and the arm advances along trapezoidal
joint or linear profiles (`devices.motion`) at the commanded speed and acceleration. Targets are
checked with the UR5 kinematics (`devices.ur.kinematics`) before anything moves: a NaN, an
unreachable pose, a joint outside its limits or a straight line through a singularity is refused at
once with the reason, as the real adapter refuses it before it reaches ur-rtde.

Faults a test (or the QC world) injects through ``sim_*`` hooks: protective stop (the arm brakes
along its path, the move fails, the safety mode reads PROTECTIVE_STOP), emergency stop (a faster
stop, then the arm is powered off), a program stopped on the pendant, and a lost link
(`sim_link_lost` / `sim_restore_link`), which the simulator reports as the real adapter
(`devices.ur.adapter`) does: the fault stands until the station calls `connect()` again. The same
model runs inside the UR controller emulator (`devices.ur.emulator`), there on the emulator's own
wall clock.

Units: joints in rad, tool poses in mm and rotation vectors, linear speed mm/s, acceleration mm/s^2.
Everything is a function of the injected clock: the same commands at the same times give the same
trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from algo.geometry import Pose
from devices.base import Clock, DeviceFault, OpStatus
from devices.interfaces import Direction, RobotState
from devices.motion import Braking, JointMotion, LinearMotion
from devices.ur.kinematics import UR5_JOINT_LIMITS, URKinematics, joint_values, pose_error
from devices.ur.modes import fault_from_state

# A typical UR5 "home" (arm up, tool pointing down), rad.
UR5_HOME: tuple[float, ...] = (0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """What the controller accepts (ur-rtde refuses anything outside these, `rtde_control_interface.h`)."""

    joint_speed: float = 3.14          # rad/s
    joint_accel: float = 40.0          # rad/s^2
    linear_speed: float = 3000.0       # mm/s
    linear_accel: float = 150_000.0    # mm/s^2
    # Braking for a protective stop (stop category 2) and an e-stop (category 1), as multiples of
    # the running move's acceleration: both stops are faster than a normal deceleration.
    protective_stop_factor: float = 2.0
    emergency_stop_factor: float = 4.0


# The codes the real adapter gives a lost link: the link ended (``link_lost``), the controller time
# froze (``stale``), a request or the worker went unanswered (``timeout``).
LINK_FAULT_CODES = ("link_lost", "stale", "timeout")


def ur_signals() -> dict[str, Direction]:
    """The UR controller's digital signals: 8 standard inputs/outputs and 2 tool inputs/outputs."""
    signals: dict[str, Direction] = {}
    for i in range(8):
        signals[f"digital_in{i}"] = "in"
    for i in range(8):
        signals[f"digital_out{i}"] = "out"
    for i in range(2):
        signals[f"tool_in{i}"] = "in"
    for i in range(2):
        signals[f"tool_out{i}"] = "out"
    return signals


class SimUR5:
    """A UR5 and its controller I/O, simulated on `clock`. Call `step(now)` every tick."""

    def __init__(self, clock: Clock, *, name: str = "robot", home: Sequence[float] = UR5_HOME,
                 joint_limits: Sequence[tuple[float, float]] = UR5_JOINT_LIMITS,
                 tcp_offset: Pose | None = None, limits: MotionLimits | None = None) -> None:
        self.name = name
        self.clock = clock
        self.kinematics = URKinematics(tcp_offset=tcp_offset, joint_limits=joint_limits)
        self.limits = limits or MotionLimits()
        error = self.kinematics.joints_error(list(home))
        if error is not None:
            raise ValueError(f"home position: {error}")
        self._q = np.asarray(home, dtype=float)
        self._pose = self.kinematics.forward(self._q)
        self._joints_fresh = True
        self._branch: tuple[float, float, float] | None = None   # IK branch followed during linear moves
        self._line_q0 = self._q.copy()                             # joints at the start of that move
        self._now = clock.now()
        self._motion: JointMotion | LinearMotion | None = None
        self._status: OpStatus[None] | None = None
        self._signals = ur_signals()
        self._values = dict.fromkeys(self._signals, False)
        self._connected = False
        self._mode = "RUNNING"
        self._safety = "NORMAL"
        self._program_running = True
        # A lost link (sim_link_lost): the fault the adapter would report, the robot state it last
        # heard, and whether the cable is still out.
        self._link_fault: DeviceFault | None = None
        self._last_state: RobotState | None = None
        self._link_down = False

    # -- Device ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        """Connect (again): after a lost link this is what clears its fault, once the link is back."""
        if self._link_down:
            # The link fault stays (the real adapter would then say not_connected: same refusals).
            raise DeviceFault(self.name, "the controller refused the connection (the link is still down)",
                              code="refused")
        if self._mode == "RUNNING" and self._safety in ("NORMAL", "REDUCED"):
            # ur-rtde uploads its control script on connect, unless the arm is stopped or powered off
            # (`devices.ur.worker.Session`): a stopped program runs again.
            self._program_running = True
        self._link_fault = None
        self._last_state = None
        self._connected = True

    def close(self) -> None:
        if self._motion is not None:
            self._brake(self._motion.accel, "the robot was closed", code="stopped")
        self._connected = False

    def fault(self) -> DeviceFault | None:
        if self._link_fault is not None:
            return self._link_fault
        return fault_from_state(self.name, self._live_state())

    # -- Robot ----------------------------------------------------------------------------------
    def joint_count(self) -> int:
        return 6

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        return self.kinematics.joint_limits

    def reach_error(self, pose: Pose) -> str | None:
        return self.kinematics.reach_error(pose, self.joint_positions())

    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        description = "move_joints"
        values = joint_values(joints)
        if values is None:
            return self._refuse(description, f"joint target {joints!r} is not a list of numbers", "bad_target")
        target = list(values)
        refusal = (self._busy_or_faulted()
                   or self._speed_error(speed, accel, self.limits.joint_speed, self.limits.joint_accel,
                                        "rad/s", "rad/s^2"))
        if refusal is not None:
            return self._refuse(description, *refusal)
        error = self.kinematics.joints_error(target)
        if error is not None:
            return self._refuse(description, error, "bad_target" if "finite" in error or "joints" in error
                                else "joint_limit")
        return self._start(JointMotion(self.joint_positions(), target, speed, accel, self.clock.now()),
                           description)

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        description = f"move_linear {pose}"
        refusal = (self._busy_or_faulted()
                   or self._speed_error(speed, accel, self.limits.linear_speed, self.limits.linear_accel,
                                        "mm/s", "mm/s^2"))
        if refusal is not None:
            return self._refuse(description, *refusal)
        error = pose_error(pose)
        if error is not None:
            return self._refuse(description, error, "bad_target")
        error = self.kinematics.linear_path_error(self.joint_positions(), pose)
        if error is not None:
            return self._refuse(description, error, "unreachable")
        return self._start(LinearMotion(self._pose, pose, speed, accel, self.clock.now()), description)

    def stop(self, decel: float | None = None) -> None:
        """Decelerate to a stop (at `decel`, default the move's acceleration); the move fails ``stopped``."""
        if self._motion is not None:
            self._brake(decel if decel is not None else self._motion.accel, "stopped on request",
                        code="stopped")

    def tcp_pose(self) -> Pose:
        return self._pose

    def joint_positions(self) -> tuple[float, ...]:
        if not self._joints_fresh:
            # Linear moves keep the exact tool pose; joints come from IK on demand (cheaper per tick),
            # always from the joints the move started with on the branch it started on, so whether and
            # how often someone reads them (the recorder) cannot change the trajectory that follows.
            q = self.kinematics.follow(self._pose, self._line_q0, self._branch)
            if q is not None:
                self._q = q
            self._joints_fresh = True
        return tuple(float(v) for v in self._q)

    def state(self) -> RobotState:
        """The robot's condition; after a lost link the last one reported, in mode DISCONNECTED (as the
        real adapter: its controller time stops advancing) until a reconnect."""
        return self._last_state if self._last_state is not None else self._live_state()

    def _live_state(self) -> RobotState:
        return RobotState(mode=self._mode, safety=self._safety,
                          protective_stop=self._safety == "PROTECTIVE_STOP",
                          emergency_stop=self._safety in ("ROBOT_EMERGENCY_STOP", "SYSTEM_EMERGENCY_STOP"),
                          program_running=self._program_running, moving=self._motion is not None,
                          timestamp=self._now)

    def set_tcp_offset(self, offset: Pose) -> None:
        """Change the tool centre point (URScript ``set_tcp``): the joints stay, the tool pose moves."""
        if self._motion is not None:
            raise RuntimeError("cannot change the TCP while the arm moves")
        q = self.joint_positions()
        self.kinematics = URKinematics(tcp_offset=offset, joint_limits=self.kinematics.joint_limits)
        self._pose = self.kinematics.forward(q)

    # -- DigitalIO ------------------------------------------------------------------------------
    def signals(self) -> Mapping[str, Direction]:
        return dict(self._signals)

    def read(self, signal: str) -> bool:
        if signal not in self._values:
            raise KeyError(f"{self.name}: no signal {signal!r} (UR signals: digital_in0..7, "
                           "digital_out0..7, tool_in0..1, tool_out0..1)")
        return self._values[signal]

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        description = f"write {signal}={value}"
        direction = self._signals.get(signal)
        if direction is None:
            return OpStatus.failed(DeviceFault(self.name, f"no signal {signal!r}", code="unknown_signal"),
                                   description)
        if direction != "out":
            return OpStatus.failed(DeviceFault(self.name, f"{signal} is an input, it cannot be written",
                                               code="not_an_output"), description)
        if self._link_fault is not None:
            return OpStatus.failed(self._link_fault, description)
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "not connected", code="not_connected"), description)
        self._values[signal] = bool(value)
        return OpStatus.finished(None, description)

    # -- Steppable ------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        """Advance the arm to station time `now` (never backwards)."""
        if now < self._now:
            return
        self._now = now
        motion = self._motion
        if motion is None:
            return
        if isinstance(motion, JointMotion):
            self._q = motion.joints_at(now)
            self._pose = self.kinematics.forward(self._q)
            self._joints_fresh = True
            self._branch = None
        else:
            self._pose = motion.pose_at(now)
            self._joints_fresh = False
        if motion.done(now):
            if not isinstance(motion, JointMotion):
                self.joint_positions()   # the joints at rest, whatever was read on the way
            self._motion = None
            status, self._status = self._status, None
            if status is not None and not motion.stopping:
                status.set_finished(None)

    # -- sim hooks ------------------------------------------------------------------------------
    def sim_set_input(self, name: str, value: bool) -> None:
        """Drive an input as the cell's wiring would (a sensor, a neighbour's output)."""
        if self._signals.get(name) != "in":
            raise KeyError(f"{self.name}: {name!r} is not an input")
        self._values[name] = bool(value)

    def sim_protective_stop(self, reason: str = "protective stop injected") -> None:
        """A protective stop (stop category 2): brake along the path; the running move fails."""
        self._safety = "PROTECTIVE_STOP"
        if self._motion is not None:
            self._brake(self._motion.accel * self.limits.protective_stop_factor,
                        f"protective stop during the move: {reason}", code="protective_stop")

    def sim_emergency_stop(self, reason: str = "emergency stop pressed") -> None:
        """An emergency stop (category 1): brake hard, then the arm is powered off."""
        self._safety = "ROBOT_EMERGENCY_STOP"
        self._program_running = False
        if self._motion is not None:
            self._brake(self._motion.accel * self.limits.emergency_stop_factor,
                        f"emergency stop during the move: {reason}", code="emergency_stop")
        self._mode = "POWER_OFF"

    def sim_program_stopped(self, reason: str = "program stopped on the pendant") -> None:
        """The program on the controller stops (pendant Stop button); the arm brakes."""
        self._program_running = False
        if self._motion is not None:
            self._brake(self._motion.accel, f"the program stopped during the move: {reason}",
                        code="program_stopped")

    def sim_unlock_protective_stop(self) -> None:
        if self._safety == "PROTECTIVE_STOP":
            self._safety = "NORMAL"

    def sim_clear_faults(self) -> None:
        """Everything back to normal: e-stop released, arm powered, program running."""
        self._safety = "NORMAL"
        self._mode = "RUNNING"
        self._program_running = True

    def sim_link_lost(self, reason: str = "lost the RTDE link to the controller", code: str = "link_lost") -> None:
        """The link to the controller goes (cable pulled, controller silent): what the real adapter sees.

        The controller's program loses its client and brakes the arm along its path; the running move
        fails with the adapter's link fault (`code`: ``link_lost``, or ``stale`` / ``timeout`` for a
        controller that stopped answering); `fault()` reports it, moves and output writes are refused
        with it, and `state()` keeps what the controller last reported, in mode DISCONNECTED. Nothing
        reconnects by itself: after `sim_restore_link` the station must call `connect()`.

        Unlike the adapter, the pose, joints and inputs keep reading the simulated arm (the real one
        freezes them at the last report): the simulated worlds use these reads as their physics.
        """
        if code not in LINK_FAULT_CODES:
            raise ValueError(f"link fault code {code!r}: expected one of {', '.join(LINK_FAULT_CODES)}")
        self._link_down = True
        if self._link_fault is not None:
            return                               # the first loss stands, as in the adapter
        self._last_state = replace(self._live_state(), mode="DISCONNECTED")
        fault = DeviceFault(self.name, f"{reason}; reconnect to retry", code=code)
        self._link_fault = fault
        self._program_running = False            # the control script lost its client
        if self._motion is not None:
            self._brake(self._motion.accel, fault.reason, code=code)

    def sim_restore_link(self) -> None:
        """The link is back. The fault stays until the station calls `connect()` (no hidden reconnect)."""
        self._link_down = False

    def sim_set_joints(self, joints: Sequence[float]) -> None:
        """Put the arm at `joints` at once (test setup; refused while moving)."""
        if self._motion is not None:
            raise RuntimeError("cannot teleport a moving arm")
        error = self.kinematics.joints_error(list(joints))
        if error is not None:
            raise ValueError(error)
        self._q = np.asarray(joints, dtype=float)
        self._pose = self.kinematics.forward(self._q)
        self._joints_fresh = True
        self._branch = None

    @property
    def sim_motion(self) -> JointMotion | LinearMotion | None:
        """The move in progress (its profile tells the commanded speed and acceleration), or None."""
        return self._motion

    # -- internals ------------------------------------------------------------------------------
    def _busy_or_faulted(self) -> tuple[str, str] | None:
        if self._link_fault is not None:
            return self._link_fault.reason, self._link_fault.code
        if not self._connected:
            return "not connected", "not_connected"
        fault = self.fault()
        if fault is not None:
            return fault.reason, fault.code
        if self._motion is not None:
            return "a move is already running: stop it first", "busy"
        return None

    @staticmethod
    def _speed_error(speed: float, accel: float, max_speed: float, max_accel: float, speed_unit: str,
                     accel_unit: str) -> tuple[str, str] | None:
        for label, value, top, unit in (("speed", speed, max_speed, speed_unit),
                                        ("acceleration", accel, max_accel, accel_unit)):
            if not isinstance(value, int | float) or not math.isfinite(value) or not 0 < value <= top:
                return f"{label} {value!r} {unit} is not within (0, {top:g}]", "bad_speed"
        return None

    def _refuse(self, description: str, reason: str, code: str) -> OpStatus[None]:
        return OpStatus.failed(DeviceFault(self.name, reason, code=code), description)

    def _start(self, motion: JointMotion | LinearMotion, description: str) -> OpStatus[None]:
        status: OpStatus[None] = OpStatus(description)
        if isinstance(motion, LinearMotion):
            self._line_q0 = np.asarray(self.joint_positions(), dtype=float)
            self._branch = self.kinematics.branch_of(self._line_q0)
        self._motion = motion
        self._status = status
        if motion.length == 0.0:
            self.step(max(self._now, self.clock.now()))
        return status

    def _brake(self, decel: float, reason: str, *, code: str) -> None:
        motion = self._motion
        if motion is None:
            return
        at = max(self._now, self.clock.now())
        braking = motion.profile
        # A second, harder stop (a protective stop while braking on request) brakes harder.
        if not motion.stopping or (isinstance(braking, Braking) and decel > braking.decel):
            motion.stop(at, decel)
        status, self._status = self._status, None
        if status is not None:
            status.set_exception(DeviceFault(self.name, reason, code=code))
