"""`MoveAbove`: put the flange camera's optical axis (or the nozzle) over a point of the board.

The camera sits beside the nozzle, and a SCARA without a wrist turns its tool as it moves (its yaw
is t1 + t2): where the camera ends up depends on where the arm goes. So the move is aimed with the
yaw the arm has, then corrected at the final height with the yaw it arrived with, until the chosen
point is within `tolerance_mm` of the target (a few passes; each correction is a fraction of the
last miss). On the way the tool first rises to the travel height, crosses, then descends.
"""

from __future__ import annotations

import math
from typing import ClassVar

from algo.geometry import Pose
from cell.tree.node import NodeError
from cell.tree.ports import FLOAT, FLOATS, INT, STR, DevicePort, InputPort, OutputPort, Port
from devices.interfaces import Robot
from skills.pcb.mount import end_effector
from skills.pcb.procedure import FAILURE_PORT, SPEED_PORT, ProcedureSkill, StepFailed, Steps

POINTS = ("camera", "tool")


class MoveAbove(ProcedureSkill):
    """Move so that the camera's optical axis (``point="camera"``) or the nozzle (``"tool"``) is
    `height_mm` above the surface at `surface_z`, over `target` (x;y, robot frame). Fails without
    moving for a target outside the workspace or the reach."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("target", FLOATS, description="x;y in the robot frame, mm"),
        InputPort("point", STR, "camera", "which point goes over the target: camera or tool (the nozzle)"),
        InputPort("height_mm", FLOAT, description="height of that point above the surface, mm (the camera: "
                                                  "its depth to the board)"),
        InputPort("surface_z", FLOAT, 0.0, "height of the surface in the robot frame, mm"),
        InputPort("travel_z", FLOAT, 0.0, "tool height to cross at; 0 = the higher of where it is and where it goes"),
        InputPort("tolerance_mm", FLOAT, 0.2, "how close the point must come to the target"),
        InputPort("passes", INT, 4, "moves allowed to bring it there (the first one plus corrections)"),
        SPEED_PORT,
        InputPort("timeout_ms", INT, 30000, "time allowed for the whole move"),
        OutputPort("pose", Pose, None, "the tool pose reached"),
        FAILURE_PORT,
    )
    DEVICES = (DevicePort("robot", Robot, "the SCARA carrying the camera and the nozzle"),)

    def setup(self, **kwargs: object) -> None:
        super().setup()
        end_effector(self)
        if self.inputs["point"].is_literal and self.get_input("point") not in POINTS:
            raise NodeError(self, f"point must be one of {', '.join(POINTS)}, got {self.get_input('point')!r}")

    def procedure(self) -> Steps[None]:
        robot: Robot = self.dev("robot")
        self.ready(robot)
        ee = end_effector(self)
        target = self.get_input("target")
        point = self.get_input("point")
        if len(target) != 2:
            raise StepFailed("bad_target", f"target is x;y (2 numbers), got {len(target)}")
        if point not in POINTS:
            raise StepFailed("bad_target", f"point must be one of {', '.join(POINTS)}, got {point!r}")
        tx, ty = float(target[0]), float(target[1])
        z = self.get_input("surface_z") + self.get_input("height_mm") - ee.height_offset(point)
        speed = self.get_input("speed")
        tolerance = self.get_input("tolerance_mm")
        miss = math.inf
        for attempt in range(max(1, self.get_input("passes"))):
            here = robot.tcp_pose()
            px, py = ee.point_xy(here, point)
            # The tool must move by the point's miss (with the yaw the arm has now).
            x, y = here.x + tx - px, here.y + ty - py
            if attempt == 0:
                yield from self.travel(robot, x, y, z, self.get_input("travel_z"), "move above", speed)
            else:
                yield from self.move(robot, Pose(x, y, z, here.rx, here.ry, here.rz), "move above (correction)",
                                     speed)
            px, py = ee.point_xy(robot.tcp_pose(), point)
            miss = math.hypot(tx - px, ty - py)
            if miss <= tolerance:
                self.set_output("pose", robot.tcp_pose())
                return
        raise StepFailed("missed", f"the {point} is still {miss:.2f} mm from ({tx:.2f}, {ty:.2f}) after "
                                   f"{self.get_input('passes')} moves")
