"""The 3D cell's fixed frames, read from the station file, logged once per segment.

Station poses are written in the robot base frame (mm, rotation vector rad; docs/stations.md), so
every fixed frame hangs under ``cell/ROBOT`` next to the moving ``cell/ROBOT/tcp``. Sources, in
this order (a later name does not replace an earlier one):

- ``[recording.frames]``: NAME = "x;y;z;rx;ry;rz", the explicit way (cameras, fixtures);
- ``[storage]``: any entry that is a pose (text ``x;y;z[;rx;ry;rz]`` or a list of 3 or 6 numbers),
  or a table with a ``pose``/``origin``/``position`` entry (pallet origin, reject bin);
- ``[devices.ROLE]`` with a ``pose`` entry (a fixed camera's mount);
- ``[poses]``: the named taught poses (pick, place, home), drawn smaller;
- ``[workspace]``: the box every motion target must lie in, as a wire box.

These tables belong to skills; here they are only looked at, never checked (their owners do that).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import rerun as rr

from algo.geometry import Pose
from cell.recording.columns import rotvec_to_quaternion
from cell.station.config import StationConfig


@dataclass(frozen=True)
class FixedFrame:
    name: str
    group: str          # frames | storage | cameras | poses
    pose: Pose


def as_pose(value: Any) -> Pose | None:
    """A pose from text ``x;y;z[;rx;ry;rz]`` or a list of 3 or 6 numbers; None for anything else."""
    try:
        if isinstance(value, str) and ";" in value:
            return Pose.parse(value)
        if isinstance(value, list) and len(value) in (3, 6) and all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value):
            return Pose.from_seq(value)
    except ValueError:
        return None
    return None


def fixed_frames(config: StationConfig, extra: Mapping[str, Pose]) -> list[FixedFrame]:
    frames: list[FixedFrame] = [FixedFrame(name, "frames", pose) for name, pose in extra.items()]
    data = config.params.data
    storage = data.get("storage")
    if isinstance(storage, dict):
        for key, value in storage.items():
            pose = as_pose(value)
            if pose is None and isinstance(value, dict):
                pose = next((p for k in ("pose", "origin", "position") if (p := as_pose(value.get(k))) is not None),
                            None)
            if pose is not None:
                frames.append(FixedFrame(key, "storage", pose))
    devices = data.get("devices")
    if isinstance(devices, dict):
        for role, table in devices.items():
            if isinstance(table, dict) and (pose := as_pose(table.get("pose"))) is not None:
                frames.append(FixedFrame(role, "cameras", pose))
    poses = data.get("poses")
    if isinstance(poses, dict):
        for key, value in poses.items():
            if (pose := as_pose(value)) is not None:
                frames.append(FixedFrame(key, "poses", pose))
    names: set[tuple[str, str]] = set()
    unique = []
    for frame in frames:
        if (frame.group, frame.name) not in names:
            names.add((frame.group, frame.name))
            unique.append(frame)
    return unique


def workspace_box(config: StationConfig) -> tuple[list[float], list[float]] | None:
    """(centre, half size) in mm of ``[workspace]``, or None."""
    table = config.params.data.get("workspace")
    if not isinstance(table, dict):
        return None
    try:
        ranges = [[float(v) for v in table[axis]] for axis in ("x", "y", "z")]
    except (KeyError, TypeError, ValueError):
        return None
    if any(len(r) != 2 for r in ranges):
        return None
    return [(lo + hi) / 2 for lo, hi in ranges], [(hi - lo) / 2 for lo, hi in ranges]


def log_cell(rec: rr.RecordingStream, config: StationConfig, robots: list[str], extra: Mapping[str, Pose]) -> int:
    """The static 3D scene: Z-up metres, each robot's base, fixed frames, workspace; returns the frame count."""
    rec.log("cell", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    base = f"cell/{rr.escape_entity_path_part(robots[0])}" if robots else "cell"
    for role in robots:
        rec.log(f"cell/{rr.escape_entity_path_part(role)}", rr.TransformAxes3D(0.15, show_frame=True), static=True)
    frames = fixed_frames(config, extra)
    for frame in frames:
        pose = frame.pose
        entity = f"{base}/{frame.group}/{rr.escape_entity_path_part(frame.name)}"
        quaternion = rotvec_to_quaternion(np.array([[pose.rx, pose.ry, pose.rz]]))[0]
        rec.log(entity, rr.Transform3D(translation=[pose.x / 1000, pose.y / 1000, pose.z / 1000],
                                       quaternion=quaternion), static=True)
        rec.log(entity, rr.TransformAxes3D(0.03 if frame.group == "poses" else 0.06, show_frame=True), static=True)
    box = workspace_box(config)
    if box is not None:
        centre, half = box
        rec.log(f"{base}/workspace", rr.Boxes3D(centers=[[c / 1000 for c in centre]],
                                                half_sizes=[[h / 1000 for h in half]], colors=[(90, 140, 220)],
                                                labels=["workspace"]), static=True)
    return len(frames)
