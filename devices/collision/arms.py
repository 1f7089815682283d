"""The volumes of a robot: a capsule per link from the arm's own kinematics, plus its tool and a held
part, in the robot's base frame (mm). docs/zone-handshake.md draws them.

Radii (mm) are envelopes of the links, rounded up, so that "no capsule in the zone" means no metal in
it. Where they come from:

- UR5 (UR5 CB2/CB3 technical specifications and the arm's outline drawing in its user manual): the
  base is the datasheet's footprint, diameter 149 mm, so 75; the three large joints (base, shoulder,
  elbow) and the upper arm tube are drawn at about 110 mm across, so 60; the forearm tube and the three
  wrist joints at about 75 mm, so 40. The capsules hang on the DH frames of devices.ur.kinematics
  (UR's published DH table), offset along the joint axes by the arm's shoulder and elbow offsets
  (135.85 mm to the upper arm, 16.15 mm to the forearm, from the same UR drawing: d4 = 135.85 - 119.7
  + 93 = 109.15 mm).
- SCARA (OMRON i4-550L datasheet, the seed 004 neighbour; the simulated stand-in has the cell's own
  250 + 220 mm links): column 80, inner link 60, outer link 45, the quill (ball-screw spline) 15; the
  links swing in a plane `arm_height_mm` above the base (default 350: above the 200 mm of tool stroke
  and the quill's top).
- A gantry (or any robot of unknown kind): its tool alone.

The tool is a capsule from the TCP back up its axis (`tool_length_mm`, `tool_radius_mm`, none by
default: the QC station's cup is its flange); a held part a ball of `part_radius_mm` just beyond the
TCP. A station file (`[zones.NAME.volumes]`) or a line file (`[sim.volumes.STATION]`) overrides
radii by link name and adds the tool (`read_arm_volumes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from algo.geometry import Pose, rotvec_to_matrix
from devices.collision.distance import Vec
from devices.collision.shapes import Capsule
from devices.params import Params
from devices.scara.kinematics import ScaraKinematics
from devices.ur.kinematics import URKinematics

UR5_RADII: dict[str, float] = {"base": 75.0, "shoulder": 60.0, "upper_arm": 60.0, "elbow": 60.0,
                               "forearm": 40.0, "wrist_1": 40.0, "wrist_2": 40.0, "wrist_3": 40.0}
# Along each joint axis from the DH frame, to the tube it carries (UR5 drawing, see the module docstring).
UR5_SHOULDER_OFFSET = 135.85
UR5_FOREARM_OFFSET = 16.15

SCARA_RADII: dict[str, float] = {"column": 80.0, "inner_link": 60.0, "outer_link": 45.0, "quill": 15.0}
SCARA_ARM_HEIGHT = 350.0


@dataclass(frozen=True)
class ArmVolumes:
    """How big the links, tool and part are (mm); the radii override the arm kind's defaults by name."""

    radii: dict[str, float] = field(default_factory=dict)
    tool_length_mm: float = 0.0
    tool_radius_mm: float = 0.0
    part_radius_mm: float = 0.0
    arm_height_mm: float | None = None     # SCARA: the plane the links swing in


def read_arm_volumes(p: Params | None) -> ArmVolumes:
    """A ``volumes`` table: ``radii = { forearm = 50, ... }``, ``tool_length_mm``, ``tool_radius_mm``,
    ``part_radius_mm``, ``arm_height_mm``; unknown keys and link names are errors at their line."""
    if p is None or not p.data:
        return ArmVolumes()
    radii: dict[str, float] = {}
    if "radii" in p:
        t = p.table("radii")
        known = set(UR5_RADII) | set(SCARA_RADII)
        for name in list(t.keys()):
            if name not in known:
                raise t.error(name, f"no link {name!r} (UR5: {', '.join(UR5_RADII)}; SCARA: "
                                    f"{', '.join(SCARA_RADII)})")
            radii[name] = t.get_float(name, positive=True)
        t.finish()
    volumes = ArmVolumes(radii=radii, tool_length_mm=p.get_float("tool_length_mm", 0.0, min=0.0),
                         tool_radius_mm=p.get_float("tool_radius_mm", 0.0, min=0.0),
                         part_radius_mm=p.get_float("part_radius_mm", 0.0, min=0.0),
                         arm_height_mm=p.get_float("arm_height_mm", None, positive=True))
    p.finish()
    return volumes


def _v(a: Any) -> Vec:
    return (float(a[0]), float(a[1]), float(a[2]))


class ArmBody:
    """The capsules of one robot from its joints and tool pose; a kind per subclass."""

    kind = "tool"

    def __init__(self, volumes: ArmVolumes) -> None:
        self.volumes = volumes

    def links(self, joints: Sequence[float]) -> list[Capsule]:
        return []

    def approach(self, tcp: Pose) -> Vec:
        """The direction the tool points, out of it: straight down for a SCARA or a gantry (their tool
        poses turn about z only)."""
        return (0.0, 0.0, -1.0)

    def capsules(self, joints: Sequence[float], tcp: Pose, *, holding: bool = True) -> list[Capsule]:
        """Every volume in the base frame: the links, the tool, and the part when `holding`."""
        out = self.links(joints)
        v = self.volumes
        tip = (tcp.x, tcp.y, tcp.z)
        axis = self.approach(tcp)
        back = (tip[0] - axis[0] * v.tool_length_mm, tip[1] - axis[1] * v.tool_length_mm,
                tip[2] - axis[2] * v.tool_length_mm)
        out.append(Capsule("tool", back, tip, v.tool_radius_mm))
        if holding and v.part_radius_mm > 0.0:
            r = v.part_radius_mm
            centre = (tip[0] + axis[0] * r, tip[1] + axis[1] * r, tip[2] + axis[2] * r)
            out.append(Capsule("part", centre, centre, r))
        return out

    def linear_path(self, start: Sequence[float], target: Pose, spacing_mm: float = 20.0) -> list[tuple[float, ...]]:
        """Joint values along a straight tool move from joints `start` to `target`, both ends included."""
        raise NotImplementedError

    def joint_path(self, start: Sequence[float], end: Sequence[float], step: float = 0.05) -> list[tuple[float, ...]]:
        """Joint values along a joint-interpolated move (every joint in step, as the controllers do),
        at most `step` rad (or mm) apart, both ends included."""
        span = max((abs(b - a) for a, b in zip(start, end)), default=0.0)
        n = int(min(200, max(1, math.ceil(span / step))))
        return [tuple(a + (b - a) * i / n for a, b in zip(start, end)) for i in range(n + 1)]


class UR5Body(ArmBody):
    kind = "ur5"

    def __init__(self, kinematics: URKinematics, volumes: ArmVolumes) -> None:
        super().__init__(volumes)
        self.kinematics = kinematics
        self.radii = {**UR5_RADII, **volumes.radii}

    def approach(self, tcp: Pose) -> Vec:
        return _v(rotvec_to_matrix((tcp.rx, tcp.ry, tcp.rz))[:, 2])   # the TCP's z, out of the flange

    def links(self, joints: Sequence[float]) -> list[Capsule]:
        f = self.kinematics.link_frames(joints)
        r = self.radii

        def at(i: int, along_z: float) -> Vec:
            m = f[i]
            return _v(m[:3, 3] + m[:3, 2] * along_z)

        shoulder, elbow = at(1, UR5_SHOULDER_OFFSET), at(2, UR5_SHOULDER_OFFSET)
        forearm0, forearm1 = at(2, UR5_FOREARM_OFFSET), at(3, UR5_FOREARM_OFFSET)
        return [Capsule("base", (0.0, 0.0, 0.0), at(1, 0.0), r["base"]),
                Capsule("shoulder", at(1, 0.0), shoulder, r["shoulder"]),
                Capsule("upper_arm", shoulder, elbow, r["upper_arm"]),
                Capsule("elbow", elbow, forearm0, r["elbow"]),
                Capsule("forearm", forearm0, forearm1, r["forearm"]),
                Capsule("wrist_1", forearm1, at(4, 0.0), r["wrist_1"]),
                Capsule("wrist_2", at(4, 0.0), at(5, 0.0), r["wrist_2"]),
                Capsule("wrist_3", at(5, 0.0), at(6, 0.0), r["wrist_3"])]

    def linear_path(self, start: Sequence[float], target: Pose, spacing_mm: float = 20.0) -> list[tuple[float, ...]]:
        """Joint values along a straight tool move, following the start's IK branch (as the simulated
        and the real controller do); stops at the first sample with no solution."""
        from devices.motion import LinearPath
        kin = self.kinematics
        path = LinearPath(kin.forward(start), target)
        count = int(min(100, max(2, math.ceil(max(path.distance / spacing_mm, path.angle / 0.05)))))
        q = np.asarray(start, dtype=float)
        branch = kin.branch_of(q)
        out = [tuple(float(v) for v in q)]
        for pose in path.samples(count)[1:]:
            nxt = kin.follow(pose, q, branch)
            if nxt is None:
                break
            q = nxt
            out.append(tuple(float(v) for v in q))
        return out


class ScaraBody(ArmBody):
    kind = "scara"

    def __init__(self, kinematics: ScaraKinematics, volumes: ArmVolumes) -> None:
        super().__init__(volumes)
        self.kinematics = kinematics
        self.radii = {**SCARA_RADII, **volumes.radii}
        self.height = volumes.arm_height_mm if volumes.arm_height_mm is not None else SCARA_ARM_HEIGHT

    def links(self, joints: Sequence[float]) -> list[Capsule]:
        (ex, ey), (qx, qy), z = self.kinematics.link_points(joints)
        h, r = self.height, self.radii
        return [Capsule("column", (0.0, 0.0, 0.0), (0.0, 0.0, h), r["column"]),
                Capsule("inner_link", (0.0, 0.0, h), (ex, ey, h), r["inner_link"]),
                Capsule("outer_link", (ex, ey, h), (qx, qy, h), r["outer_link"]),
                Capsule("quill", (qx, qy, h), (qx, qy, z), r["quill"])]

    def linear_path(self, start: Sequence[float], target: Pose, spacing_mm: float = 20.0) -> list[tuple[float, ...]]:
        from devices.scara.kinematics import UnreachableError
        try:
            return self.kinematics.linear_path(start, target, spacing_mm)
        except UnreachableError:
            return [tuple(start)]   # the arm refuses it itself, with its own reason


class ToolBody(ArmBody):
    """A robot whose links are not modelled (a gantry): its tool alone. Its joints are the tool's x, y,
    z (`devices.cartesian.sim`), so both kinds of move are straight lines of the tool."""

    def linear_path(self, start: Sequence[float], target: Pose, spacing_mm: float = 20.0) -> list[tuple[float, ...]]:
        end = (target.x, target.y, target.z)
        span = math.dist(tuple(start[:3]), end)
        n = int(min(200, max(1, math.ceil(span / spacing_mm))))
        return [tuple(a + (b - a) * i / n for a, b in zip(start[:3], end)) for i in range(n + 1)]


def body_for(robot: Any, volumes: ArmVolumes | None = None) -> ArmBody:
    """The body of `robot` (a device, or a device wrapping one in ``.robot``) from its kinematics."""
    volumes = volumes if volumes is not None else ArmVolumes()
    seen = robot
    for _ in range(3):
        kin = getattr(seen, "kinematics", None)
        if isinstance(kin, URKinematics):
            return UR5Body(kin, volumes)
        if isinstance(kin, ScaraKinematics):
            return ScaraBody(kin, volumes)
        inner = getattr(seen, "robot", None)
        if inner is None or inner is seen:
            break
        seen = inner
    return ToolBody(volumes)


def robot_capsules(robot: Any, body: ArmBody, *, holding: bool = True) -> list[Capsule]:
    """`robot`'s volumes where it is now (base frame)."""
    return body.capsules(robot.joint_positions(), robot.tcp_pose(), holding=holding)


def pose_at(body: ArmBody, joints: Sequence[float], fallback: Pose) -> Pose:
    """The tool pose at `joints` (for a path sample), from the body's kinematics."""
    kin = getattr(body, "kinematics", None)
    if kin is not None:
        pose: Pose = kin.forward(joints)
        return pose
    return Pose(float(joints[0]), float(joints[1]), float(joints[2]), fallback.rx, fallback.ry, fallback.rz)


__all__ = ["ArmBody", "ArmVolumes", "ScaraBody", "ToolBody", "UR5Body", "body_for", "pose_at", "read_arm_volumes",
           "robot_capsules"]
