"""A simulated Cartesian robot (a three-axis gantry), stepped on the station clock: cheap to tick.

It implements `devices.interfaces.Robot` and `devices.base.Steppable` with no kinematics to solve:
the joints are the tool's x, y, z in mm, a move (linear or joint) is a straight line with the
trapezoidal profile of `devices.sim.motion`, and a stop brakes along it. Targets outside the axis
limits are refused at once with the reason. The tool's orientation is carried as commanded (a
gantry's tool does not turn).

It stands in for an arm wherever what matters is *where the tool is when* (collision zones, hand-off
timing, thousands of simulated schedules in a property test), and it is the base of the simulated
mobile robot (`devices.sim.amr`).
"""

from __future__ import annotations

from collections.abc import Sequence

from devices.base import Clock, DeviceFault, OpStatus
from devices.geometry import Pose
from devices.interfaces import RobotState
from devices.sim.motion import PathMotion

Limits = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]


class _StraightMotion(PathMotion):
    """A straight line between two tool positions."""

    def __init__(self, start: Pose, target: Pose, speed: float, accel: float, now: float) -> None:
        self.start_pose = start
        self.target = target
        self.delta = (target.x - start.x, target.y - start.y, target.z - start.z)
        length = (self.delta[0] ** 2 + self.delta[1] ** 2 + self.delta[2] ** 2) ** 0.5
        super().__init__(length, speed, accel, now)

    def pose_at(self, t: float) -> Pose:
        f = self.fraction(t)
        s, d = self.start_pose, self.delta
        return Pose(s.x + f * d[0], s.y + f * d[1], s.z + f * d[2], self.target.rx, self.target.ry, self.target.rz)


class SimCartesianRobot:
    """A gantry on `clock`: joints (x, y, z) in mm. Call `step(now)` every tick."""

    AXES = ("x", "y", "z")

    def __init__(self, clock: Clock, *, name: str = "robot",
                 limits: Limits = ((-1000.0, 1000.0), (-1000.0, 1000.0), (0.0, 500.0)),
                 start: Pose | None = None, max_speed: float = 3000.0, max_accel: float = 30000.0) -> None:
        self.name = name
        self.clock = clock
        self.limits = limits
        self.max_speed = max_speed
        self.max_accel = max_accel
        self._pose = start or Pose(*(0.5 * (lo + hi) for lo, hi in limits))
        problem = self.reach_error(self._pose)
        if problem is not None:
            raise ValueError(f"start pose: {problem}")
        self._now = clock.now()
        self._motion: _StraightMotion | None = None
        self._status: OpStatus[None] | None = None
        self._waiting: tuple[OpStatus[None], Pose, float, float] | None = None
        self._connected = False

    # -- Device ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        self._connected = True

    def close(self) -> None:
        self.stop()
        self._connected = False

    def fault(self) -> DeviceFault | None:
        return None

    # -- Robot ----------------------------------------------------------------------------------
    def joint_count(self) -> int:
        return 3

    def joint_limits(self) -> Sequence[tuple[float, float]]:
        return self.limits

    def reach_error(self, pose: Pose) -> str | None:
        if not pose.is_finite():
            return f"target {pose} is not finite"
        for axis, value, (lo, hi) in zip(self.AXES, (pose.x, pose.y, pose.z), self.limits):
            if not lo <= value <= hi:
                return f"{axis} = {value:.1f} mm is outside the axis travel [{lo:g}, {hi:g}]"
        return None

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        return self._move(f"move_linear {pose}", pose, speed, accel)

    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        if len(joints) != 3:
            return OpStatus.failed(DeviceFault(self.name, f"{len(joints)} joint values for 3 axes",
                                               code="bad_target"), "move_joints")
        p = self._pose
        x, y, z = (float(j) for j in joints)
        return self._move("move_joints", Pose(x, y, z, p.rx, p.ry, p.rz), speed, accel)

    def _move(self, description: str, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        problem, code = self.reach_error(pose), "unreachable"
        if problem is None and not (0 < speed <= self.max_speed and 0 < accel <= self.max_accel):
            problem, code = (f"speed {speed:g} / accel {accel:g} outside (0, {self.max_speed:g}] mm/s, "
                             f"(0, {self.max_accel:g}] mm/s^2"), "bad_speed"
        if problem is None and (self._status is not None or self._waiting is not None):
            problem, code = "another move is running (stop it or wait)", "busy"
        if problem is not None:
            return OpStatus.failed(DeviceFault(self.name, f"{description}: {problem}", code=code), description)
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "not connected", code="not_connected"), description)
        status: OpStatus[None] = OpStatus(description)
        if self._motion is not None:
            self._waiting = (status, pose, speed, accel)   # still braking from a stop: start at rest
        else:
            self._start(status, pose, speed, accel, self.clock.now())
        return status

    def _start(self, status: OpStatus[None], pose: Pose, speed: float, accel: float, now: float) -> None:
        self._motion = _StraightMotion(self._pose, pose, speed, accel, now)
        self._status = status
        self.step(now)   # a move of zero length ends at once

    def stop(self) -> None:
        motion, status = self._motion, self._status
        waiting, self._waiting = self._waiting, None
        self._status = None
        if motion is not None and not motion.stopping:
            motion.stop(self.clock.now())
        for cancelled in (status, waiting[0] if waiting is not None else None):
            if cancelled is not None:
                cancelled.set_exception(DeviceFault(self.name, "stopped by stop()", code="stopped"))

    def tcp_pose(self) -> Pose:
        return self._pose

    def joint_positions(self) -> tuple[float, ...]:
        return (self._pose.x, self._pose.y, self._pose.z)

    def state(self) -> RobotState:
        return RobotState("RUNNING" if self._connected else "DISCONNECTED", "NORMAL",
                          program_running=self._connected, moving=self._motion is not None, timestamp=self._now)

    @property
    def moving(self) -> bool:
        return self._motion is not None

    # -- Steppable ------------------------------------------------------------------------------
    def step(self, now: float) -> None:
        if now < self._now:
            return
        self._now = now
        motion = self._motion
        if motion is None:
            return
        self._pose = motion.pose_at(now)
        if motion.done(now):
            self._motion = None
            status, self._status = self._status, None
            if status is not None:
                status.set_finished(None)
            if self._waiting is not None:
                waiting, self._waiting = self._waiting, None
                self._start(*waiting, now)

    # -- sim hooks ------------------------------------------------------------------------------
    def sim_set_pose(self, pose: Pose) -> None:
        """Put the tool at `pose` at once (a test's starting point); any move is dropped."""
        self.stop()
        self._motion = None
        self._waiting = None
        self._pose = pose
