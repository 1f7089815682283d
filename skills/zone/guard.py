"""A station's robot behind its collision zones: a move that would carry any part of the robot into a
zone the station does not hold is refused before it starts.

`GuardedRobot` stands in for the robot device (the ``zones`` service puts it under the robot's role
when the station is built, before the trees bind their devices), so every skill that moves the arm
goes through it, whatever it is. Each move is sampled along the path the controller will take
(joint-interpolated: every joint in step; linear: the tool's straight line, solved on the arm's
branch) and the arm's volumes (`devices.collision.arms`: links, tool, a held part) are checked at
every sample against every zone of the station that is not held (held: INSIDE or LEAVING). A robot
already in a zone it does not hold (stopped inside on a fault, brought out by a Stopping tree) may
only move to a place out of it. The refusal is a failed move with code ``zone_path``, naming the
link, the point and how far along the path it would have entered.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from algo.geometry import Pose
from devices.base import DeviceFault, OpStatus
from devices.collision.arms import ArmBody, pose_at
from devices.collision.distance import lerp
from devices.collision.shapes import Capsule, ZoneVolume
from devices.interfaces import DigitalIO, Direction
from devices.robot_proxy import RobotProxy


def _entry_point(capsule: Capsule, volume: ZoneVolume) -> tuple[float, float, float]:
    """The point of the link's axis nearest the zone (to 1/20 of the link): the point named in the alarm."""
    points = [lerp(capsule.a, capsule.b, i / 20) for i in range(21)]
    return min(points, key=volume.point_distance)


def _clearance(body: ArmBody, volume: ZoneVolume, q: Sequence[float],
               tcp: Pose) -> tuple[float, Capsule | None, list[Capsule]]:
    """The arm's smallest clearance to the zone at joints `q` (<= 0: inside), the capsule nearest it,
    and all its capsules."""
    caps = body.capsules(q, pose_at(body, q, tcp))
    best, nearest = float("inf"), None
    for c in caps:
        d = volume.capsule_distance(c)
        if d < best:
            best, nearest = d, c
    return best, nearest, caps


def _moved_by(first: Sequence[Capsule], second: Sequence[Capsule]) -> float:
    """How far any capsule's end moved between two samples (mm)."""
    return max((max(math.dist(a.a, b.a), math.dist(a.b, b.b)) for a, b in zip(first, second)), default=0.0)


def _first_entry(body: ArmBody, volume: ZoneVolume, samples: Sequence[Sequence[float]], tcp: Pose,
                 resolution_mm: float = 1.0) -> tuple[Capsule, float] | None:
    """The first capsule to enter the zone along the path through `samples` (the first one out of the
    zone), with how far along the path (0..1); None when the whole path stays out.

    Between two samples where the arm's ends move by at most d mm, no point of the arm comes nearer the
    zone than (c1 + c2 - d) / 2 for the clearances c1, c2 at the two samples (each point is within
    about d / 2 of where it is at one of them). Where that bound is not positive the step is halved, down
    to `resolution_mm` of movement: the path is sampled finely only where it passes near the zone."""
    n = len(samples) - 1
    qa = [float(v) for v in samples[0]]
    ca, _, caps_a = _clearance(body, volume, qa, tcp)
    for i in range(1, n + 1):
        qb = [float(v) for v in samples[i]]
        cb, near_b, caps_b = _clearance(body, volume, qb, tcp)
        hit = _search(body, volume, tcp, (qa, ca, caps_a), (qb, cb, caps_b, near_b), resolution_mm, 0)
        if hit is not None:
            return hit[0], (i - 1 + hit[1]) / n
        qa, ca, caps_a = qb, cb, caps_b
    return None


def _search(body: ArmBody, volume: ZoneVolume, tcp: Pose, a: tuple[list[float], float, list[Capsule]],
            b: tuple[list[float], float, list[Capsule], Capsule | None], resolution_mm: float,
            depth: int) -> tuple[Capsule, float] | None:
    """`_first_entry` between two samples, `a` out of the zone: the capsule and the fraction (0..1)."""
    qa, ca, caps_a = a
    qb, cb, caps_b, near_b = b
    moved = _moved_by(caps_a, caps_b)
    if (ca + cb - moved) / 2.0 > 0.0:
        return None
    if moved <= resolution_mm or depth >= 24:
        return (near_b, 1.0) if cb <= 0.0 and near_b is not None else None
    qm = [x + (y - x) * 0.5 for x, y in zip(qa, qb)]
    cm, near_m, caps_m = _clearance(body, volume, qm, tcp)
    first = _search(body, volume, tcp, a, (qm, cm, caps_m, near_m), resolution_mm, depth + 1)
    if first is not None:
        return first[0], 0.5 * first[1]
    if cm <= 0.0 and near_m is not None:
        return near_m, 0.5
    second = _search(body, volume, tcp, (qm, cm, caps_m), b, resolution_mm, depth + 1)
    return (second[0], 0.5 + 0.5 * second[1]) if second is not None else None


class GuardedRobot(RobotProxy):
    """The robot device of a station with zones, each move checked against the zones it does not hold.
    Everything else is the robot's own (test hooks such as ``sim_protective_stop`` included)."""

    def __init__(self, robot: Any, sides: Sequence[Any]) -> None:
        self.robot = robot
        self.sides = list(sides)          # ZoneSide of this robot, each with its body and volume
        self.name: str = robot.name
        self.refusals = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.robot, name)

    # -- the check ------------------------------------------------------------------------------------
    def path_refusal(self, samples: Sequence[Sequence[float]]) -> str | None:
        """Why the move through joint `samples` (the first is where the robot is) must not start."""
        if len(samples) < 2:
            return None
        tcp = self.robot.tcp_pose()
        for side in self.sides:
            body: ArmBody | None = side.body
            volume: ZoneVolume | None = side.spec.box
            if body is None or volume is None or side.held():
                continue
            state = side.requester.state.value if side.requester is not None else "no requester"
            start_inside = side.volume_inside()
            if start_inside is not None:
                end = samples[-1]
                caught = volume.intrudes(body.capsules(end, pose_at(body, end, tcp)))
                if caught is not None:
                    x, y, z = _entry_point(caught, volume)
                    return (f"not moving: its {caught.name} would still be in zone {side.name} at ({x:.0f}, {y:.0f}, "
                            f"{z:.0f}) mm at the end of the move, and the zone is not held ({state}): only a move "
                            "out of it is allowed")
                continue
            found = _first_entry(body, volume, samples, tcp)
            if found is not None:
                caught, fraction = found
                x, y, z = _entry_point(caught, volume)
                return (f"not moving: its {caught.name} would enter zone {side.name} near ({x:.0f}, {y:.0f}, "
                        f"{z:.0f}) mm, {int(100 * fraction)}% along the move, and the zone is not held ({state})")
        return None

    def _refused(self, description: str, reason: str) -> OpStatus[None]:
        self.refusals += 1
        return OpStatus.failed(DeviceFault(self.name, reason, code="zone_path"), description)

    def _body(self) -> ArmBody | None:
        return next((s.body for s in self.sides if s.body is not None), None)

    # -- Robot ----------------------------------------------------------------------------------------
    def move_joints(self, joints: Sequence[float], speed: float, accel: float) -> OpStatus[None]:
        body = self._body()
        if body is not None and len(joints) == self.robot.joint_count():
            reason = self.path_refusal(body.joint_path(self.robot.joint_positions(), [float(j) for j in joints]))
            if reason is not None:
                return self._refused("move_joints", reason)
        status: OpStatus[None] = self.robot.move_joints(joints, speed, accel)
        return status

    def move_linear(self, pose: Pose, speed: float, accel: float) -> OpStatus[None]:
        body = self._body()
        if body is not None and isinstance(pose, Pose) and pose.is_finite():
            reason = self.path_refusal(body.linear_path(self.robot.joint_positions(), pose))
            if reason is not None:
                return self._refused("move_linear", reason)
        status: OpStatus[None] = self.robot.move_linear(pose, speed, accel)
        return status


class GuardedRobotIO(GuardedRobot):
    """`GuardedRobot` for a robot device that also carries the station's digital I/O (the UR controller)."""

    def signals(self) -> Mapping[str, Direction]:
        signals: Mapping[str, Direction] = self.robot.signals()
        return signals

    def read(self, signal: str) -> bool:
        return bool(self.robot.read(signal))

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        status: OpStatus[None] = self.robot.write(signal, value)
        return status


def guard(robot: Any, sides: Sequence[Any]) -> GuardedRobot:
    """`robot` behind the zones of `sides` (keeping its digital I/O when it has some)."""
    cls = GuardedRobotIO if isinstance(robot, DigitalIO) else GuardedRobot
    return cls(robot, sides)


__all__ = ["GuardedRobot", "GuardedRobotIO", "guard"]
