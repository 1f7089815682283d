"""Robot motion skills: MoveTo and MoveHome; WaitForStandstill and StopRobot for the lifecycle trees.

A motion never blocks a tick: ``initialise`` checks the target and starts the move, ``update`` polls
its status, ``terminate`` (halted) stops the robot. The target is checked against the station's
workspace box, the robot's reach and its joint limits before anything is commanded (`skills.targets`).

A halted move brakes for a moment (a stop category 2 ramp, IEC 60204-1 9.2.2) and the controller
refuses a new one until the arm stands still (the UR's "a move is already running", code ``busy``):
a Stopping or Holding tree that moves the arm after a halt starts with `WaitForStandstill`, which
also gives a part let go by a halted Place the time to fall where it was put. `StopRobot` is
"stop now", for an Aborting tree.
"""

from __future__ import annotations

from typing import Any, ClassVar

from algo.geometry import Pose
from cell.tree.ports import FLOAT, FLOATS, INT, DevicePort, InputPort, OutputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import IDLE, RUNNING, SUCCESS, Status
from devices.base import OpStatus
from devices.interfaces import Robot
from skills.targets import (
    JOINTS_REF,
    POSE_REF,
    TARGET_TABLES,
    NamedTarget,
    StationTargets,
    announce_target,
    station_targets,
)

_SPEED_HELP = "speed: mm/s for a linear move, rad/s for a joint move; 0 = the station's [motion] default"
_ACCEL_HELP = "acceleration: mm/s^2 or rad/s^2; 0 = the station's [motion] default"


class MoveTo(Skill):
    """Move the robot: linear to a tool `pose` (a pose, {key} or a name in [poses]), or joint-interpolated
    to `joints` (a list or a name in [joints]). Fails with the reason, without moving, for a target outside
    the workspace, unreachable, outside a joint limit, NaN or infinite."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("pose", POSE_REF, None, "tool pose x;y;z;rx;ry;rz (mm, rad), {key}, or a name in [poses]"),
        InputPort("joints", JOINTS_REF, None, "joint position a;b;c;... (rad), {key}, or a name in [joints]"),
        InputPort("offset", FLOATS, [], "dx;dy;dz in mm added to the pose (an approach above a part)"),
        InputPort("speed", FLOAT, 0.0, _SPEED_HELP),
        InputPort("accel", FLOAT, 0.0, _ACCEL_HELP),
        InputPort("timeout_ms", INT, 60000, "fail if the move has not finished after this long"),
        OutputPort("target", Pose, None, "the tool pose commanded (linear moves)"),
    )
    DEVICES = (DevicePort("robot", Robot, "the robot to move"),)
    TABLES = TARGET_TABLES

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.motion: OpStatus[None] | None = None
        self.problem: str | None = None
        self.deadline = 0.0
        self.targets = StationTargets.empty()

    def setup(self, **kwargs: Any) -> None:
        self.targets = station_targets(self)

    def initialise(self) -> None:
        super().initialise()
        self.motion = None
        self.problem = None
        robot: Robot = self.dev("robot")
        standing = robot.fault()
        if standing is not None:
            self.problem = f"{standing.device}: {standing.reason}"
            self.raise_alarm(standing.device, standing.reason, code=standing.code)
            return
        self.deadline = self.clock.now() + self.get_input("timeout_ms") / 1000.0
        try:
            self.motion = self.start(robot)
        except (KeyError, ValueError) as exc:
            self.problem = str(exc.args[0] if exc.args else exc)

    def start(self, robot: Robot) -> OpStatus[None] | None:
        pose_ref = self.get_input("pose")
        joints_ref = self.get_input("joints")
        if (pose_ref is None) == (joints_ref is None):
            raise ValueError("give exactly one of 'pose' and 'joints'")
        speed = self.get_input("speed")
        accel = self.get_input("accel")
        defaults = self.targets.motion
        if pose_ref is not None:
            pose = self.targets.pose(pose_ref)
            offset = self.get_input("offset")
            if offset:
                if len(offset) != 3:
                    raise ValueError(f"offset is dx;dy;dz (3 numbers), got {len(offset)}")
                pose = pose.moved(*offset)
            problem = self.targets.check_pose(robot, pose)
            if problem:
                raise ValueError(f"not moving: {problem}")
            self.set_output("target", pose)
            self.log(f"move linear to {pose}")
            announce_target(self, robot, pose=pose)
            return robot.move_linear(pose, speed or defaults.linear_speed, accel or defaults.linear_accel)
        joints = self.targets.joint_target(joints_ref)
        problem = StationTargets.check_joints(robot, joints)
        if problem:
            raise ValueError(f"not moving: {problem}")
        self.log(f"move joints to {';'.join(f'{j:.4f}' for j in joints)}")
        announce_target(self, robot, joints=joints)
        return robot.move_joints(joints, speed or defaults.joint_speed, accel or defaults.joint_accel)

    def update(self) -> Status:
        if self.problem is not None:
            return self.fail(self.problem)
        motion = self.motion
        assert motion is not None
        if not motion.done:
            if self.clock.now() > self.deadline:
                self.dev("robot").stop()
                return self.fail(f"move not finished after {self.get_input('timeout_ms')} ms")
            return RUNNING
        if motion.error is not None:
            return self.fault(motion.error) if motion.error.code != "stopped" else self.fail(motion.error.reason)
        return SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status is IDLE and self.motion is not None and not self.motion.done:
            # Halted (Stop, Abort, a reactive condition, a Timeout): stop the robot now.
            self.dev("robot").stop()
            self.log("halted: robot stopped")


class MoveHome(MoveTo):
    """Move the robot to its home: the joint position named `joints` (default "home" in [joints])."""

    PORTS = tuple(p if p.name != "joints" else InputPort(
        "joints", JOINTS_REF, NamedTarget("home", "joints"), "joint position, {key}, or a name in [joints]")
        for p in MoveTo.PORTS)


class WaitForStandstill(Skill):
    """RUNNING until the robot stands still (a halted move has braked to rest), then `settle_ms` more;
    commands nothing. FAILURE with the reason after `timeout_ms`. A robot in a protective stop that has
    come to rest counts as still: this waits for motion, not for the fault to go. With the link to the robot
    down nothing can be seen: FAILURE at once, with that reason."""

    PORTS = (
        InputPort("settle_ms", INT, 0, "time to wait once the arm is still (a part let go falls, a cup releases)"),
        InputPort("timeout_ms", INT, 10000, "fail if the arm still moves after this long"),
    )
    DEVICES = (DevicePort("robot", Robot, "the robot to watch"),)
    ASYNC = False   # it starts nothing in the outside world

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.started = 0.0
        self.still_since: float | None = None

    def initialise(self) -> None:
        super().initialise()
        self.started = self.clock.now()
        self.still_since = None

    def update(self) -> Status:
        now = self.clock.now()
        state = self.dev("robot").state()
        if state.mode == "DISCONNECTED":
            # The last report may say "moving" and nothing refreshes it: waiting would only time out.
            return self.fail("cannot see whether the arm is at rest: the link to the robot is down")
        if state.moving:
            self.still_since = None
            if (now - self.started) * 1000.0 >= self.get_input("timeout_ms"):
                return self.fail(f"the robot still moves {self.get_input('timeout_ms')} ms after it was asked "
                                 "to be at rest")
            return RUNNING
        if self.still_since is None:
            self.still_since = now
        if (now - self.still_since) * 1000.0 + 1e-6 < self.get_input("settle_ms"):
            return RUNNING
        return SUCCESS


class StopRobot(WaitForStandstill):
    """Stop the robot now (whatever move it runs, whoever started it), then wait until it stands still;
    the first thing an Aborting tree does. The vacuum and every output are left as they are."""

    def initialise(self) -> None:
        super().initialise()
        self.dev("robot").stop()
        self.log("robot stopped")


def register(registry: Any) -> None:
    for cls in (MoveTo, MoveHome, WaitForStandstill, StopRobot):
        registry.register(cls, origin="skills.motion")
