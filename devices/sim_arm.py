"""One simulated arm: connect, faults and the move queue on the station clock, over a motion model.

Every simulated robot of the cell (the SCARA, the sorting line's parallel arm, the gantry and the
mobile robot built on it) behaves the same way as a device; only its kinematics and motion model
differ. `SimArm` owns what they share, so the robot contract (``tests/contract/robot_contract.py``)
holds for each by construction:

- ``connect`` / ``close``; `fault()` is the injected fault, else ``not_connected`` until connected;
- one move at a time: a move asked for during another is refused with ``busy``; one asked for while
  the arm still brakes from a `stop()` starts once it is at rest;
- `stop()` brakes along the path and fails the running (and any waiting) move with ``stopped``;
- ``sim_protective_stop`` brakes, fails the move with ``protective_stop`` and refuses moves until
  ``sim_clear_fault``.

A configuration supplies the model: `_check` (refuse a target, with the contract's code, before
anything moves: joint limits and reach from its kinematics), `_plan` (start the motion), `_advance`
(move to `now`; tell when the motion ended and whether it reached its target), `_brake`, `_braking`,
`tcp_pose` and `joint_positions`. Nothing here reads a wall clock or draws a random number: the same
commands at the same ticks give the same run.
"""

from __future__ import annotations

from collections.abc import Sequence

from algo.geometry import Pose
from devices.arm_model import ArmKinematics, KinematicArm
from devices.base import Clock, DeviceFault, MoveRefused, OpStatus
from devices.interfaces import RobotState

Target = Pose | tuple[float, ...]


class SimArm(KinematicArm):
    """The device side of a simulated arm (see the module docstring). Call `step(now)` every tick."""

    protective_stop_reason = "protective stop: the safety circuit opened"

    def __init__(self, clock: Clock, kinematics: ArmKinematics, *, name: str) -> None:
        self.name = name
        self.clock = clock
        self.kinematics = kinematics
        self._connected = False
        self._fault: DeviceFault | None = None
        self._active: OpStatus[None] | None = None
        self._waiting: tuple[OpStatus[None], Target, float, float] | None = None

    # -- the model a configuration supplies --------------------------------------------------------------
    def _check(self, target: Target, speed: float, accel: float) -> Target:
        """The target to move to, or MoveRefused (code and reason) before anything moves."""
        raise NotImplementedError

    def _plan(self, target: Target, speed: float, accel: float, now: float) -> None:
        """Start the motion (MoveRefused if it cannot start after all)."""
        raise NotImplementedError

    def _advance(self, now: float) -> bool | None:
        """Move to `now`. None while a motion runs (or none does); when it ends, whether it reached its
        target (False: it was braked to a stop)."""
        raise NotImplementedError

    def _brake(self, now: float) -> None:
        """Brake the running motion along its path."""
        raise NotImplementedError

    def _braking(self) -> bool:
        """The arm is still in motion (a new move waits until it is at rest)."""
        raise NotImplementedError

    def tcp_pose(self) -> Pose:
        raise NotImplementedError

    def joint_positions(self) -> tuple[float, ...]:
        raise NotImplementedError

    # -- Device -------------------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        self._connected = True

    def close(self) -> None:
        self.stop()
        self._connected = False

    def fault(self) -> DeviceFault | None:
        if self._fault is not None:
            return self._fault
        if not self._connected:
            return DeviceFault(self.name, "not connected", code="not_connected")
        return None

    # -- Steppable ----------------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        reached = self._advance(now)
        if reached is not None and self._active is not None:
            active, self._active = self._active, None
            if reached:
                active.set_finished(None)
            else:
                active.set_exception(DeviceFault(self.name, f"{active.description} was stopped", code="stopped"))
        if self._waiting is not None and not self._braking():
            status, target, speed, accel = self._waiting
            self._waiting = None
            self._start(status, target, speed, accel, now)

    # -- Robot --------------------------------------------------------------------------------------------
    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        target = tuple(float(q) for q in joints)
        return self._request("move_joints to (" + ", ".join(f"{q:.4f}" for q in target) + ")", target,
                             speed, accel)

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        return self._request(f"move_linear to {pose}", pose, speed, accel)

    def stop(self) -> None:
        self._halt(DeviceFault(self.name, "stopped by stop()", code="stopped"))

    @property
    def moving(self) -> bool:
        return self._braking()

    def state(self) -> RobotState:
        now = self.clock.now()
        if not self._connected:
            return RobotState("DISCONNECTED", "UNKNOWN", program_running=False, timestamp=now)
        code = self._fault.code if self._fault is not None else None
        safety = {"servo_fault": "FAULT", "protective_stop": "PROTECTIVE_STOP"}.get(code or "", "NORMAL")
        return RobotState("FAULT" if code == "servo_fault" else "RUNNING", safety,
                          protective_stop=code == "protective_stop", program_running=True,
                          moving=self._braking(), timestamp=now)

    # -- test hooks ---------------------------------------------------------------------------------------
    def sim_protective_stop(self) -> None:
        """The safety circuit opens: the arm brakes along its path, the move fails with
        ``protective_stop`` and every move is refused until `sim_clear_fault`."""
        self._fault = DeviceFault(self.name, self.protective_stop_reason, code="protective_stop")
        self._halt(self._fault)

    def sim_clear_fault(self) -> None:
        self._fault = None

    # -- the queue ----------------------------------------------------------------------------------------
    def _halt(self, fault: DeviceFault) -> None:
        """Brake, and fail the running and the waiting move with `fault`."""
        self._brake(self.clock.now())
        cancelled = [s for s in (self._active, self._waiting[0] if self._waiting else None) if s is not None]
        self._active, self._waiting = None, None
        for status in cancelled:
            status.set_exception(fault)

    def _fail_active(self, fault: DeviceFault) -> None:
        """Fail the running move only (a move waiting to start is left to the fault's refusal)."""
        active, self._active = self._active, None
        if active is not None:
            active.set_exception(fault)

    def _request(self, description: str, target: Target, speed: float, accel: float) -> OpStatus[None]:
        status: OpStatus[None] = OpStatus(description)
        refusal = self.fault()
        if refusal is None and (self._active is not None or self._waiting is not None):
            refusal = DeviceFault(self.name, f"{description}: another move is running (stop it or wait)",
                                  code="busy")
        if refusal is not None:
            status.set_exception(refusal)
            return status
        try:
            target = self._check(target, speed, accel)
        except MoveRefused as exc:
            status.set_exception(DeviceFault(self.name, f"{description}: {exc}", code=exc.code))
            return status
        if self._braking():
            self._waiting = (status, target, speed, accel)   # still braking from a stop: start at rest
            return status
        self._start(status, target, speed, accel, self.clock.now())
        return status

    def _start(self, status: OpStatus[None], target: Target, speed: float, accel: float, now: float) -> None:
        try:
            self._plan(target, speed, accel, now)
        except MoveRefused as exc:
            status.set_exception(DeviceFault(self.name, f"{status.description}: {exc}", code=exc.code))
            return
        self._active = status
        self.step(now)   # a move of zero length ends at once
