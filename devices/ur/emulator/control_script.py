"""ur-rtde's control script as the emulated controller runs it: on the register level, not URScript.

When ur-rtde's `RTDEControlInterface` starts, it uploads its URScript program ``rtde_control`` to
the script port and from then on commands it through RTDE registers (ur-rtde's
``scripts/rtde_control.script`` and ``RTDEControlInterface::sendCommand``):

- ``input_int_register_0`` carries the command number (1 movej, 2 movej_ik, 3 movel, 4 movel_fk,
  33 stopl, 34 stopj, 47 is_steady, 255 stop script, 0 nothing / clear), ``input_int_register_1``
  the ``async`` flag, ``input_double_register_0..7`` the target (q in rad or pose in m and a
  rotation vector), speed and acceleration;
- ``output_int_register_0`` is the handshake: 1 = ready for a command, 2 = done with it; the client
  waits for 1, writes the command, waits for 2, writes 0, and the script answers 1 again;
- ``output_int_register_1`` returns small results (``is_steady``), ``output_double_register_0..5``
  poses or joints (kinematics queries);
- ``output_int_register_2`` reports asynchronous operations: bits 24-30 an operation id incremented
  when one starts, bits 16-23 a write counter, bit 15 set while it runs, bits 0-14 its progress.

With the "upper range" flag every register number is offset by 24 (the script is uploaded with
``reg_offset_int = 24``). A command this emulator does not model (servo, speed, force mode) is
acknowledged and does nothing, as the script's own fall-through does.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from algo.geometry import Pose
from devices.base import OpStatus
from devices.motion import LinearMotion
from devices.ur.kinematics import matrix_to_pose

if TYPE_CHECKING:
    from devices.ur.emulator.controller import ControllerModel

READY = 1
DONE = 2

MOVEJ, MOVEJ_IK, MOVEL, MOVEL_FK = 1, 2, 3, 4
SPEED_STOP, SERVO_STOP = 15, 16
SET_TCP = 29
GET_INVERSE_KINEMATICS_ARGS = 30
PROTECTIVE_STOP = 31
STOPL, STOPJ = 33, 34
GET_FORWARD_KINEMATICS_DEFAULT, GET_FORWARD_KINEMATICS_ARGS = 43, 44
GET_INVERSE_KINEMATICS_DEFAULT = 46
IS_STEADY = 47
GET_ACTUAL_TOOL_FLANGE_POSE = 58
IK_HAS_SOLUTION_DEFAULT, IK_HAS_SOLUTION_ARGS = 60, 61
STOP_SCRIPT = 255

# Commands the script's main loop treats as real-time (process, then signal ready at once).
REALTIME_COMMANDS = frozenset({24, 11, 9, 10, 6, 25, 26, 27, 38, 58})

COMMAND_NAMES = {
    MOVEJ: "movej", MOVEJ_IK: "movej_ik", MOVEL: "movel", MOVEL_FK: "movel_fk", STOPL: "stopl",
    STOPJ: "stopj", IS_STEADY: "is_steady", STOP_SCRIPT: "stop_script", SET_TCP: "set_tcp",
    PROTECTIVE_STOP: "protective_stop", SPEED_STOP: "speed_stop", SERVO_STOP: "servo_stop",
}

_OFFSET = re.compile(r"reg_offset_int\s*=\s*(\d+)")


def register_offset(script_text: str) -> int:
    """The register offset ur-rtde injected into the uploaded script (0, or 24 for the upper range)."""
    match = _OFFSET.search(script_text)
    return int(match.group(1)) if match else 0


def _m_to_mm(values: list[float]) -> Pose:
    return Pose(values[0] * 1000.0, values[1] * 1000.0, values[2] * 1000.0, values[3], values[4], values[5])


def _mm_to_m(pose: Pose) -> list[float]:
    return [pose.x / 1000.0, pose.y / 1000.0, pose.z / 1000.0, pose.rx, pose.ry, pose.rz]


class ControlScript:
    """One run of the uploaded ``rtde_control`` program; `tick()` is its main loop's ``sync()``."""

    def __init__(self, model: ControllerModel, offset: int = 0) -> None:
        self.model = model
        self.offset = offset
        self.running = True
        self.executing = False
        self.commands_seen: list[int] = []
        self._blocking: Callable[[], bool] | None = None   # a synchronous command still running
        self._pending: Callable[[], None] | None = None    # a move waiting for the arm to come to rest
        self._async: str | None = None                     # "move" / "stop" while an async op runs
        self._async_status: OpStatus[None] | None = None
        self._write_count = 0
        self._operation_id = 0
        self._signal_async(-1)                              # reset_async_progress()
        self._set_out_int(0, READY)

    # -- registers ------------------------------------------------------------------------------
    def _in_int(self, i: int) -> int:
        return self.model.in_int[self.offset + i]

    def _in_double(self, i: int) -> float:
        return self.model.in_double[self.offset + i]

    def _in_doubles(self, first: int, count: int) -> list[float]:
        return [self._in_double(first + k) for k in range(count)]

    def _set_out_int(self, i: int, value: int) -> None:
        self.model.out_int[self.offset + i] = int(value)

    def _set_out_doubles(self, first: int, values: list[float]) -> None:
        for k, v in enumerate(values):
            self.model.out_double[self.offset + first + k] = float(v)

    def _signal_async(self, value: int) -> None:
        """write_async_progress_register(value): 0 starts an operation, < 0 ends it."""
        self._write_count = (self._write_count + 1) % 128
        if value == 0:
            self._operation_id = (self._operation_id + 1) % 128
        word = self._write_count * 65536 + self._operation_id * 16777216
        if value >= 0:
            word += min(value, 32767) + 32768
        self._set_out_int(2, word)

    # -- main loop ------------------------------------------------------------------------------
    def tick(self) -> None:
        if not self.running:
            return
        arm = self.model.arm
        if self._pending is not None and arm.sim_motion is None:
            start, self._pending = self._pending, None
            start()
        if self._async is not None and self._pending is None and arm.sim_motion is None:
            self._async = None
            self._async_status = None
            self._signal_async(-1)
        if self._blocking is not None:
            if not self._blocking():
                return
            self._blocking = None
            self._set_out_int(0, DONE)
            return
        cmd = self._in_int(0)
        if cmd in REALTIME_COMMANDS:
            self._process(cmd)
            self._set_out_int(0, READY)
        elif cmd == 0:
            self.executing = False
            self._set_out_int(0, READY)
        elif not self.executing:
            self.executing = True
            self.commands_seen.append(cmd)
            self._process(cmd)

    def halt(self) -> None:
        """The program stops (error, pendant stop, e-stop, stop-script command)."""
        self.running = False
        self._blocking = None
        self._pending = None
        if self._async is not None:
            self._async = None
            self._signal_async(-1)

    def pause(self) -> None:
        """A protective stop pauses the program: running operations are abandoned."""
        self._blocking = None
        self._pending = None
        if self._async is not None:
            self._async = None
            self._signal_async(-1)
        self.executing = False

    # -- commands -------------------------------------------------------------------------------
    def _process(self, cmd: int) -> None:
        arm = self.model.arm
        done = True
        if cmd in (MOVEJ, MOVEJ_IK, MOVEL, MOVEL_FK):
            done = self._move(cmd)
        elif cmd in (STOPL, STOPJ):
            done = self._stop(cmd)
        elif cmd == IS_STEADY:
            self._set_out_int(1, 1 if arm.sim_motion is None else 0)
        elif cmd == STOP_SCRIPT:
            self.model.script_finished("received stop script")
            return
        elif cmd == PROTECTIVE_STOP:
            self.model.protective_stop("triggered by the control script")
            return
        elif cmd in (SPEED_STOP, SERVO_STOP):
            arm.stop()
        elif cmd == SET_TCP:
            error = self.model.set_tcp(_m_to_mm(self._in_doubles(0, 6)))
            if error is not None:
                self.model.program_error(f"set_tcp: {error}")
                return
        elif cmd == GET_FORWARD_KINEMATICS_DEFAULT:
            self._set_out_doubles(0, _mm_to_m(arm.tcp_pose()))
        elif cmd == GET_FORWARD_KINEMATICS_ARGS:
            self._set_out_doubles(0, _mm_to_m(arm.kinematics.forward(self._in_doubles(0, 6))))
        elif cmd in (GET_INVERSE_KINEMATICS_DEFAULT, GET_INVERSE_KINEMATICS_ARGS):
            near = self._in_doubles(6, 6) if cmd == GET_INVERSE_KINEMATICS_ARGS else arm.joint_positions()
            q = arm.kinematics.inverse(_m_to_mm(self._in_doubles(0, 6)), near)
            if q is None:
                self.model.program_error("get_inverse_kin(): no solution")
                return
            self._set_out_doubles(0, [float(v) for v in q])
        elif cmd in (IK_HAS_SOLUTION_DEFAULT, IK_HAS_SOLUTION_ARGS):
            q = arm.kinematics.inverse(_m_to_mm(self._in_doubles(0, 6)), arm.joint_positions())
            self._set_out_int(1, 0 if q is None else 1)
        elif cmd == GET_ACTUAL_TOOL_FLANGE_POSE:
            flange = arm.kinematics.flange_matrix(arm.joint_positions())
            self._set_out_doubles(0, _mm_to_m(matrix_to_pose(flange)))
        if done:
            self._set_out_int(0, DONE)

    def _stop_async_move(self) -> None:
        """Kill a running async move (its operation ends now) and brake the arm."""
        if self._async == "move":
            self._async = None
            self._async_status = None
            self._signal_async(-1)
        self._pending = None
        self.model.arm.stop()

    def _move(self, cmd: int) -> bool:
        values = self._in_doubles(0, 6)
        speed, accel = self._in_double(6), self._in_double(7)
        asynchronous = self._in_int(1) == 1
        arm = self.model.arm
        kinematics = arm.kinematics

        def start() -> OpStatus[None] | str:
            if cmd == MOVEJ:
                return arm.move_joints(values, speed, accel)
            if cmd == MOVEJ_IK:
                q = kinematics.inverse(_m_to_mm(values), arm.joint_positions())
                if q is None:
                    return "get_inverse_kin(): no solution"
                return arm.move_joints([float(v) for v in q], speed, accel)
            if cmd == MOVEL:
                return arm.move_linear(_m_to_mm(values), speed * 1000.0, accel * 1000.0)
            return arm.move_linear(kinematics.forward(np.asarray(values)), speed * 1000.0, accel * 1000.0)

        name = COMMAND_NAMES.get(cmd, str(cmd))

        def launch(on_started: Callable[[OpStatus[None]], None]) -> None:
            # A target the controller cannot follow is a runtime error of the script: the program
            # stops, as URScript stops on an IK failure or a joint limit.
            status = start()
            if isinstance(status, str):
                self.model.program_error(f"{name}: {status}")
                return
            if status.done and status.error is not None:
                self.model.program_error(f"{name}: {status.error.reason}")
                return
            on_started(status)

        self._stop_async_move()
        if asynchronous:
            self._async = "move"
            self._signal_async(0)

            def started(status: OpStatus[None]) -> None:
                self._async_status = status

            self._run_when_idle(lambda: launch(started))
            return True

        holder: list[OpStatus[None]] = []
        self._run_when_idle(lambda: launch(holder.append))

        def finished() -> bool:
            return bool(holder) and holder[0].done

        self._blocking = finished
        return False

    def _stop(self, cmd: int) -> bool:
        decel = self._in_double(0)
        asynchronous = self._in_int(1) == 1
        arm = self.model.arm
        motion = arm.sim_motion
        if self._async == "stop":
            self._async = None
            self._signal_async(-1)
        if self._async == "move":
            self._async = None
            self._async_status = None
            self._signal_async(-1)
        self._pending = None
        if motion is not None:
            linear = isinstance(motion, LinearMotion)
            # stopl's deceleration is m/s^2 along the tool path, stopj's rad/s^2 of the joints.
            if cmd == STOPL and linear:
                arm.stop(decel * 1000.0 if decel > 0 else None)
            elif cmd == STOPJ and not linear:
                arm.stop(decel if decel > 0 else None)
            else:
                arm.stop()
        if asynchronous:
            self._async = "stop"
            self._signal_async(0)
            return True
        self._blocking = lambda: arm.sim_motion is None
        return False

    def _run_when_idle(self, start: Callable[[], None]) -> None:
        if self.model.arm.sim_motion is None:
            start()
        else:
            self._pending = start
