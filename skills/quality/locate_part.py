"""LocatePart: find the part in the picking zone with the flange camera, and where to pick it.

Seed 004, section 4, step 2: "the position and orientation of objects are determined based on the
image from the camera placed on the robot's flange". The robot must stand at the pose the camera's
calibration was made at (`camera_plane`); the image goes to robot base x/y through it. The pick pose
is where the cup holds the part (`skills.quality.parts`), at the station's pick height, with the
tool turned so its x axis lies along the part's reported axis or its opposite, whichever is nearer
the tool's turn now (the part then hangs under the tool the same way up to a half turn, and lies on
the pallet along the slot's axis).

The part's record begins here (`cell.records`): located pose, part type, score.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from algo.geometry import Pose, matrix_to_rotvec
from algo.vision.locate import Located, locate
from cell.tree.node import NodeError
from cell.tree.ports import ANY, FLOAT, STR, InputPort, OutputPort, Port
from cell.tree.status import SUCCESS, Status
from devices.interfaces import Frame, Robot
from skills.quality.camera_plane import CameraPlane
from skills.quality.grip_in_image import grip_in_image
from skills.quality.overlays import located_overlays
from skills.quality.parts import PARTS, StationParts, station_parts, wrap
from skills.quality.photo import PhotoSkill
from skills.targets import POSE_REF

UNKNOWN = "unknown"


@dataclass(frozen=True)
class Sighting:
    """What one photo gave: the part chosen to pick, where the cup goes in the image, all parts seen."""

    found: Located | None
    grip_px: tuple[float, float] | None
    seen: int


def tool_yaw(pose: Pose) -> float:
    r = pose.rotation_matrix()
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


class LocatePart(PhotoSkill):
    """Photo with the flange camera at the calibrated pose; outputs the part type, the pick pose in the
    robot frame and the match score, and begins the part's record. Nothing found after `attempts`
    photos: FAILURE with the reason (and an alarm of class hold)."""

    TABLES = (*PhotoSkill.TABLES, PARTS)
    PORTS: ClassVar[tuple[Port, ...]] = (
        *PhotoSkill.PORTS,
        InputPort("pick_z", FLOAT, None, "tool z (mm) where the cup touches a part; default: [parts] pick_z"),
        InputPort("min_score", FLOAT, 0.0, "a catalog match scoring lower is picked as an unknown part"),
        OutputPort("part", STR, None, "catalog name of the part, or 'unknown'"),
        OutputPort("pick_pose", POSE_REF, None, "where to pick it: tool pose x;y;z;rx;ry;rz (mm, rad)"),
        OutputPort("score", FLOAT, None, "shape similarity to the catalog part, 0..1"),
        OutputPort("part_id", STR, None, "the part's record id (cell parts)"),
        OutputPort("located", ANY, None, "what was found: part, x_mm, y_mm, angle_deg, score"),
    )
    ALARM_CLASS = "hold"

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.parts: StationParts | None = None
        self.min_score = 0.0

    def initialise(self) -> None:
        # Read here, on the tick: `work` may run on another thread and must not touch the blackboard.
        self.min_score = self.get_input("min_score")
        super().initialise()

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        if self.ctx.services.station is not None:
            self.parts = station_parts(self)
            if self.calibration is not None and self.calibration.plane.mirrored():
                raise NodeError(self, f"[calibration.{self.calibration.camera}] maps the image to its own axes, not "
                                      "to the robot base frame: give a homography, or mm_per_px with center_mm "
                                      "and yaw_deg")
            binding = self.inputs.get("pick_z")
            unset = binding is None or (binding.is_literal and binding.literal is None)
            if unset and self.parts.pick_z is None:
                raise NodeError(self, "no pick height: set pick_z on the node or in the station's [parts]")

    def work(self, image: Any, calibration: CameraPlane) -> Sighting:
        parts = self.parts or station_parts(self)
        result = locate(image, parts.catalog, calibration.plane)
        if not result.parts:
            return Sighting(None, None, 0)
        width, height = image.shape[1], image.shape[0]
        centre = ((width - 1) / 2.0, (height - 1) / 2.0)
        min_score = self.min_score

        def rank(p: Located) -> tuple[int, float]:
            known = p.part is not None and p.score >= min_score
            return (0 if known else 1, math.hypot(p.center_px[0] - centre[0], p.center_px[1] - centre[1]))

        found = min(result.parts, key=rank)
        grip_px = None
        if found.part is None or found.score < min_score:
            grip_px = grip_in_image(image, found, calibration.plane, parts.catalog, parts.need_mm)
        return Sighting(found, grip_px, len(result.parts))

    def again(self, result: Sighting) -> str | None:
        if result.found is None:
            return "no part in the flange camera's view"
        known = result.found.part is not None and result.found.score >= self.min_score
        if not known and result.grip_px is None:
            return "a part of unknown shape with no flat spot for the cup"
        return None

    def finish(self, frame: Frame, result: Sighting) -> Status:
        found = result.found
        assert found is not None
        parts = self.parts or station_parts(self)
        calibration = self.calibration
        assert calibration is not None
        robot: Robot = self.dev("robot")
        now_pose = robot.tcp_pose()
        current = tool_yaw(now_pose)
        axis = math.radians(found.angle_deg)
        spec = parts.catalog[found.part] if found.part is not None and found.score >= self.min_score else None
        # The cup is round: the tool turns onto the part's axis or its opposite, whichever is nearer
        # (never more than a quarter turn from the photo pose, so the wrist takes the short way).
        yaw = current if spec is not None and spec.symmetry_order == 0 else \
            axis + round((current - axis) / math.pi) * math.pi
        if spec is not None:
            # The part frame's turn in the robot frame (for a symmetric part one of its equivalent
            # turns: the grip point of the drawing is then one of its equivalent points).
            turn = axis - spec.reference_angle
            grip = np.asarray(parts.grip(spec)) - np.asarray(spec.nominal.centroid())
            c, s = math.cos(turn), math.sin(turn)
            x = found.x_mm + c * grip[0] - s * grip[1]
            y = found.y_mm + s * grip[0] + c * grip[1]
        else:
            assert result.grip_px is not None
            x, y = (float(v) for v in calibration.plane.to_plane(np.array([result.grip_px]))[0])
        z = self.get_input("pick_z")
        z = parts.pick_z if z is None else z
        if z is None:
            return self.fail("no pick height: set pick_z on the node or in the station's [parts]")
        dyaw = wrap(yaw - current)
        cz, sz = math.cos(dyaw), math.sin(dyaw)
        rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
        rotation = rz @ now_pose.rotation_matrix()    # the photo pose's tool-down orientation, turned
        pose = Pose(float(x), float(y), float(z), *matrix_to_rotvec(rotation))
        name = spec.name if spec is not None else UNKNOWN
        located = {"part": name, "x_mm": round(found.x_mm, 3), "y_mm": round(found.y_mm, 3),
                   "angle_deg": round(found.angle_deg, 3), "score": round(found.score, 4),
                   "pick_pose": [round(v, 4) for v in pose.as_list()], "camera": frame.camera,
                   "parts_in_view": result.seen}
        self.set_output("part", name)
        self.set_output("pick_pose", pose)
        self.set_output("score", float(found.score))
        self.set_output("located", located)
        part_id = ""
        records = self.records()
        if records is not None:
            # `begin` opens the record (the part is seen); the step fills its located column.
            part_id = records.begin(part_type=name, location="feeder", step="seen")
            records.step(part_id, self.get_input("record_step") or "located", location="feeder", located=located)
        self.set_output("part_id", part_id)
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("located", part_id=part_id, part=name, x_mm=found.x_mm, y_mm=found.y_mm,
                              angle_deg=found.angle_deg, score=found.score, camera=frame.camera)
            telemetry.publish("part", part_id=part_id, step="located", location="feeder")
            if telemetry.active:
                grip_px = result.grip_px or tuple(float(v) for v in calibration.plane.to_image(np.array([[x, y]]))[0])
                self.publish_frame(frame, located_overlays(found, grip_px))  # type: ignore[arg-type]
        self.log(f"located {name} at ({found.x_mm:.1f}, {found.y_mm:.1f}) mm, {found.angle_deg:.1f} deg, "
                 f"score {found.score:.3f}: pick at {pose}")
        return SUCCESS
