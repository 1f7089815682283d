"""Motion targets and the checks every target passes before a robot is commanded.

A target is a tool pose (``x;y;z;rx;ry;rz``, mm and rad), a joint position (``a;b;c;...``), or the
name of one in the station file::

    [poses]                       # tool poses in the robot base frame
    photo = "400;-150;420;3.1416;0;0"
    [joints]                      # joint positions, rad (mm for prismatic joints)
    home = [0, -1.5708, 1.5708, -1.5708, -1.5708, 0]
    [workspace]                   # every linear target must lie in this box (robot base frame, mm)
    x = [-800, 800]
    y = [-800, 800]
    z = [0, 900]
    [motion]                      # defaults for skills that do not say
    linear_speed = 250.0          # mm/s
    linear_accel = 1200.0         # mm/s^2
    joint_speed = 1.0             # rad/s
    joint_accel = 2.0             # rad/s^2

Out of the workspace, NaN, infinite, unreachable or outside a joint limit: the skill fails with the
reason and nothing moves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from algo.geometry import Pose
from cell.station.tables import EntryRef, StationTables, Table, station_table
from cell.tree.ports import FLOATS, PortType, parse_floats
from devices.interfaces import Robot
from devices.params import ConfigError, Params


@dataclass(frozen=True)
class NamedTarget(EntryRef):
    """A name to look up in the station's [poses] (or, for joint ports, [joints]) table; `cell validate`
    checks a literal one against the table (`cell.station.tables.reference_problems`)."""

    table: str = "poses"

    def __str__(self) -> str:
        return self.name


def _parse_pose_ref(text: str) -> Pose | NamedTarget:
    t = text.strip()
    if ";" in t:
        return Pose.parse(t)
    if t.isidentifier():
        return NamedTarget(t)
    raise ValueError(f"expected a pose 'x;y;z;rx;ry;rz' (mm, rad) or the name of one in [poses], got {text!r}")


def _coerce_pose_ref(value: Any) -> Pose | NamedTarget:
    if isinstance(value, Pose | NamedTarget):
        return value
    if isinstance(value, list | tuple):
        return Pose.from_seq([float(v) for v in value])
    raise TypeError(f"expected a pose, got {value!r}")


def _parse_joints_ref(text: str) -> list[float] | NamedTarget:
    t = text.strip()
    if t.isidentifier():
        return NamedTarget(t, "joints")
    return parse_floats(t)


def _coerce_joints_ref(value: Any) -> list[float] | NamedTarget:
    if isinstance(value, NamedTarget):
        return value
    return FLOATS.coerce(value)


POSE_REF = PortType("Pose", _parse_pose_ref, _coerce_pose_ref, to_text=str)
JOINTS_REF = PortType("std::vector<double>", _parse_joints_ref, _coerce_joints_ref,
                      to_text=lambda v: str(v) if isinstance(v, NamedTarget) else ";".join(f"{x:g}" for x in v))


@dataclass(frozen=True)
class Box:
    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]

    def violation(self, pose: Pose) -> str | None:
        for axis, (lo, hi) in (("x", self.x), ("y", self.y), ("z", self.z)):
            v = getattr(pose, axis)
            if not lo <= v <= hi:
                return f"{axis}={v:.1f} mm is outside the workspace {axis} [{lo:g}, {hi:g}]"
        return None


@dataclass(frozen=True)
class MotionDefaults:
    linear_speed: float = 250.0
    linear_accel: float = 1200.0
    joint_speed: float = 1.0
    joint_accel: float = 2.0


@dataclass
class StationTargets:
    """The named targets, workspace and motion defaults of one station (or empty outside a station)."""

    poses: dict[str, Pose]
    joints: dict[str, list[float]]
    workspace: Box | None
    motion: MotionDefaults

    @classmethod
    def empty(cls) -> StationTargets:
        return cls({}, {}, None, MotionDefaults())

    @classmethod
    def from_tables(cls, tables: StationTables) -> StationTargets:
        return cls(tables.get(POSES), tables.get(JOINTS), tables.get(WORKSPACE), tables.get(MOTION))

    def pose(self, ref: Pose | NamedTarget) -> Pose:
        if isinstance(ref, Pose):
            return ref
        if ref.name not in self.poses:
            raise KeyError(f"no pose '{ref.name}' in the station's [poses] (poses: "
                           f"{', '.join(sorted(self.poses)) or 'none'})")
        return self.poses[ref.name]

    def joint_target(self, ref: Sequence[float] | NamedTarget) -> list[float]:
        if isinstance(ref, NamedTarget):
            if ref.name not in self.joints:
                raise KeyError(f"no joint position '{ref.name}' in the station's [joints] (names: "
                               f"{', '.join(sorted(self.joints)) or 'none'})")
            return list(self.joints[ref.name])
        return list(ref)

    def check_pose(self, robot: Robot, pose: Pose) -> str | None:
        """Why `pose` must not be commanded, or None."""
        if not pose.is_finite():
            return f"target {pose} is not finite"
        if self.workspace is not None:
            problem = self.workspace.violation(pose)
            if problem:
                return problem
        return robot.reach_error(pose)

    @staticmethod
    def check_joints(robot: Robot, joints: Sequence[float]) -> str | None:
        if len(joints) != robot.joint_count():
            return f"{len(joints)} joint values for a robot with {robot.joint_count()} joints"
        if not all(math.isfinite(j) for j in joints):
            return f"joint target {list(joints)} is not finite"
        for i, (value, (lo, hi)) in enumerate(zip(joints, robot.joint_limits()), start=1):
            if not lo <= value <= hi:
                return f"joint {i} = {value:.4f} is outside its limits [{lo:.4f}, {hi:.4f}]"
        return None


def read_poses(table: Params, _: StationTables) -> dict[str, Pose]:
    """``[poses]``: name = "x;y;z;rx;ry;rz" (or a list of 6 numbers), finite."""
    poses: dict[str, Pose] = {}
    for name in list(table.keys()):
        value = table.raw(name)
        if isinstance(value, str):
            try:
                pose = Pose.parse(value)
            except ValueError as exc:
                raise table.error(name, str(exc)) from None
        elif isinstance(value, list):
            try:
                pose = Pose.from_seq(table.get_floats(name))   # its own error names file, line and key
            except ValueError as exc:
                if isinstance(exc, ConfigError):
                    raise
                raise table.error(name, str(exc)) from None
        else:
            raise table.error(name, f"expected a pose 'x;y;z;rx;ry;rz' (mm, rad) or a list of 6 numbers, "
                                    f"got {value!r}")
        if not pose.is_finite():
            raise table.error(name, f"expected finite numbers, got {value!r}")
        poses[name] = pose
    return poses


def read_joints(table: Params, _: StationTables) -> dict[str, list[float]]:
    """``[joints]``: name = [a, b, c, ...] (rad, mm for prismatic joints), finite."""
    return {name: table.get_floats(name) for name in list(table.keys())}


def read_workspace(ws: Params, _: StationTables) -> Box | None:
    """``[workspace]``: x, y, z = [min, max] (mm); absent: no box."""
    if not ws.data:
        return None

    def axis(key: str) -> tuple[float, float]:
        lo, hi = ws.get_floats(key, length=2)
        if lo >= hi:
            raise ws.error(key, f"expected [min, max] with min < max, got [{lo:g}, {hi:g}]")
        return (lo, hi)
    box = Box(axis("x"), axis("y"), axis("z"))
    ws.finish()
    return box


def read_motion(mt: Params, _: StationTables) -> MotionDefaults:
    """``[motion]``: default speeds and accelerations; an unknown key (``linear_sped``) is an error."""
    motion = MotionDefaults(
        linear_speed=mt.get_float("linear_speed", 250.0, positive=True),
        linear_accel=mt.get_float("linear_accel", 1200.0, positive=True),
        joint_speed=mt.get_float("joint_speed", 1.0, positive=True),
        joint_accel=mt.get_float("joint_accel", 2.0, positive=True),
    )
    mt.finish()
    return motion


POSES = Table("poses", read_poses, "named tool poses 'x;y;z;rx;ry;rz' (mm, rad)", entries=lambda p: p.keys(),
              what="pose")
JOINTS = Table("joints", read_joints, "named joint positions (rad / mm)", entries=lambda j: j.keys(),
               what="joint position")
WORKSPACE = Table("workspace", read_workspace, "the box every motion target must lie in: x, y, z = [min, max] mm")
MOTION = Table("motion", read_motion, "default speeds and accelerations")
# What a skill that moves a robot to targets declares (``TABLES = TARGET_TABLES``).
TARGET_TABLES: tuple[Table[Any], ...] = (POSES, JOINTS, WORKSPACE, MOTION)


def station_targets(node: Any) -> StationTargets:
    """The station's targets (parsed once, when the station was built); empty outside a station."""
    return StationTargets(station_table(node, POSES), station_table(node, JOINTS), station_table(node, WORKSPACE),
                          station_table(node, MOTION))


def announce_target(node: Any, robot: Robot, *, pose: Pose | None = None,
                    joints: Sequence[float] | None = None) -> None:
    """Tell the station's observers what a robot is about to be commanded to (the recorder draws it as
    ``cell/ROBOT/target`` or ``robot/ROBOT/target_joints``). Called right before the move command."""
    telemetry = node.ctx.services.telemetry
    if telemetry is None:
        return
    role = str(getattr(robot, "name", "robot"))
    if pose is not None:
        telemetry.publish("target", robot=role, pose=pose)
    elif joints is not None:
        telemetry.publish("target", robot=role, joints=[float(j) for j in joints])
