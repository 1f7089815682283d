"""`IBVSAlign`: centre the flange camera over an SMD component by image-based visual servoing (paper 2.3.1).

The component's body is found near where the board file puts it (`algo.vision.smd`), a tracker
locks on it (the ``tracker`` port: ``template``, ``csrt`` as in the paper, or ``kcf``), and each frame
the point servo (`algo.vision.ibvs`: v = -lambda L+ e with the interaction matrix at the current
depth estimate) commands one small move of the arm until the image error is below
``converged_px``. The component's X/Y in the robot frame is then the tracked point back-projected
from the camera's pose at that moment: the camera centre follows from the robot's reported tool pose
and the hand-eye offset (`skills.pcb.mount`), so the arm's own positioning error drops out.

Each iteration's image error is on the blackboard (``error_px``, ``iteration``) and on the telemetry
topic ``ibvs``; a lost track, a diverging error or too many iterations fail with the reason.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from algo.geometry import Pose
from algo.vision import ibvs, smd, tracking
from cell.telemetry import Overlay
from cell.tree.node import NodeError
from cell.tree.ports import ANY, FLOAT, FLOATS, INT, STR, DevicePort, InputPort, OutputPort, Port
from devices.interfaces import Camera, Robot
from skills.pcb.mount import end_effector
from skills.pcb.procedure import FAILURE_PORT, ProcedureSkill, StepFailed, Steps


class IBVSAlign(ProcedureSkill):
    """Servo the camera over the component expected at `target` (x;y, robot frame) with a body of
    `size` (w;h mm) on the board at `surface_z`; output its X/Y in the robot frame."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("target", FLOATS, description="x;y where the board file puts the component, robot frame, mm"),
        InputPort("size", FLOATS, description="w;h of its body, mm"),
        InputPort("surface_z", FLOAT, description="board surface height (robot frame, mm): the depth estimate"),
        InputPort("tracker", STR, "template", f"tracker: {', '.join(tracking.TRACKERS)} (CSRT is the paper's)"),
        InputPort("search_mm", FLOAT, 10.0, "how far from `target` the body may be (board placement error)"),
        InputPort("gain", FLOAT, 0.7, "share of the image error removed per iteration (lambda x frame period)"),
        InputPort("converged_px", FLOAT, 0.5, "image error at which the component counts as centred"),
        InputPort("max_iterations", INT, 40, "iterations allowed"),
        InputPort("max_step_mm", FLOAT, 10.0, "largest move commanded in one iteration"),
        InputPort("max_step_px", FLOAT, 0.0, "and the image motion it may cause (a tracker's capture range); 0: no "
                                             "limit"),
        InputPort("settle_ms", INT, 40, "wait after each move before the next frame (the arm rings down)"),
        InputPort("timeout_ms", INT, 30000, "time allowed for the whole alignment"),
        OutputPort("x", FLOAT, None, "the component's X in the robot frame, mm"),
        OutputPort("y", FLOAT, None, "the component's Y in the robot frame, mm"),
        OutputPort("position", FLOATS, None, "x;y, mm"),
        OutputPort("iterations", INT, None, "servo iterations used"),
        OutputPort("align_time_s", FLOAT, None, "station time the alignment took, s"),
        OutputPort("iteration", INT, None, "the current iteration (written every iteration)"),
        OutputPort("error_px", FLOAT, None, "the current image error, px (written every iteration)"),
        OutputPort("errors_px", FLOATS, None, "every iteration's image error, px"),
        OutputPort("result", ANY, None, "everything above as one object, for the part record"),
        FAILURE_PORT,
    )
    DEVICES = (DevicePort("robot", Robot, "the SCARA carrying the camera"),
               DevicePort("camera", Camera, "the flange camera", default_role="flange_camera"))

    def setup(self, **kwargs: object) -> None:
        super().setup()
        end_effector(self)
        if self.inputs["tracker"].is_literal:
            name = self.get_input("tracker")
            if name.strip().lower() not in tracking.TRACKERS:
                raise NodeError(self, f"unknown tracker {name!r} (known: {', '.join(tracking.TRACKERS)})")

    def settings(self) -> ibvs.ServoSettings:
        try:
            return ibvs.ServoSettings(gain=self.get_input("gain"), converged_px=self.get_input("converged_px"),
                                      max_iterations=max(1, self.get_input("max_iterations")),
                                      max_step_mm=self.get_input("max_step_mm"),
                                      max_step_px=self.get_input("max_step_px") or None)
        except ValueError as exc:
            raise StepFailed("bad_settings", str(exc)) from None

    def procedure(self) -> Steps[None]:
        robot: Robot = self.dev("robot")
        camera: Camera = self.dev("camera")
        self.ready(robot, camera)
        ee = end_effector(self)
        target, size = self.get_input("target"), self.get_input("size")
        if len(target) != 2 or len(size) != 2:
            raise StepFailed("bad_target", "target is x;y and size is w;h (2 numbers each)")
        surface_z = self.get_input("surface_z")
        k = ee.intrinsics(camera.resolution())
        image = ee.prepare((yield from self.grab(camera)))
        pose = robot.tcp_pose()
        centre, rot = ee.camera_centre(pose), ee.camera_rotation(pose)
        depth = centre[2] - surface_z
        if not depth > 0:
            raise StepFailed("bad_target", f"the camera is {-depth:.1f} mm below the board surface")
        f = k.fx / depth
        try:
            expected = ibvs.project((target[0], target[1], surface_z), k, centre, rot)
            body = smd.locate_smd_body(image, expected, (size[0] * f, size[1] * f), self.get_input("search_mm") * f)
        except smd.SmdNotFound as exc:
            raise StepFailed("not_found", exc.reason) from None
        except ValueError as exc:
            raise StepFailed("not_found", f"the component is not in view: {exc}") from None
        try:
            align = ibvs.IbvsAlignment(tracking.make_tracker(self.get_input("tracker")),
                                       ibvs.PointServo(k, self.settings()))
            align.start(image, body.roi, body.xy)
        except tracking.TrackerError as exc:
            raise StepFailed("tracker", str(exc)) from None
        errors: list[float] = []
        while True:
            command = align.step(image, depth, rot)
            if math.isfinite(command.error_norm_px):
                errors.append(round(command.error_norm_px, 4))
            self.report(command, image)
            if command.status == "converged":
                assert command.feature_px is not None
                self.converged(command, ibvs.back_project(command.feature_px, depth, k, centre, rot), errors, depth)
                return
            if command.status == "failed":
                raise StepFailed(command.code or "failed", command.reason)
            d = command.displacement_mm
            goal = Pose(pose.x + float(d[0]), pose.y + float(d[1]), pose.z, pose.rx, pose.ry, pose.rz)
            yield from self.move(robot, goal, f"servo step {command.iteration}")
            yield from self.pause(self.get_input("settle_ms") / 1000.0)
            image = ee.prepare((yield from self.grab(camera)))
            pose = robot.tcp_pose()
            centre, rot = ee.camera_centre(pose), ee.camera_rotation(pose)
            depth = centre[2] - surface_z

    def report(self, command: ibvs.ServoCommand, image: np.ndarray) -> None:
        """One iteration on the blackboard and the telemetry bus."""
        self.set_output("iteration", command.iteration)
        if math.isfinite(command.error_norm_px):
            self.set_output("error_px", command.error_norm_px)
        telemetry = self.ctx.services.telemetry
        if telemetry is None:
            return
        ex, ey = command.error_px
        telemetry.publish("ibvs", node=self.path, iteration=command.iteration, error_px=command.error_norm_px,
                          ex_px=ex, ey_px=ey, status=command.status)
        if telemetry.active and command.feature_px is not None:
            h, w = image.shape[:2]
            centre = ((w - 1) / 2.0, (h - 1) / 2.0)
            telemetry.publish("frame", camera=str(getattr(self.dev("camera"), "name", "camera")), image=image,
                              timestamp=self.clock.now(), seq=command.iteration, overlays=[
                                  Overlay("point", center=command.feature_px, label="tracked", colour=(255, 200, 0)),
                                  Overlay("circle", center=centre, radius=6.0, label="image centre"),
                                  Overlay("line", points=[list(command.feature_px), list(centre)],
                                          colour=(255, 80, 80))])

    def converged(self, command: ibvs.ServoCommand, point: np.ndarray, errors: list[float], depth: float) -> None:
        x, y = float(point[0]), float(point[1])
        elapsed = self.clock.now() - self.started
        result = {"x_mm": round(x, 4), "y_mm": round(y, 4), "iterations": command.iteration,
                  "align_time_s": round(elapsed, 3), "error_px": round(command.error_norm_px, 4),
                  "errors_px": errors, "depth_estimate_mm": round(depth, 3),
                  "tracker": self.get_input("tracker")}
        for name, value in (("x", x), ("y", y), ("position", [x, y]), ("iterations", command.iteration),
                            ("align_time_s", elapsed), ("errors_px", errors), ("result", result)):
            self.set_output(name, value)
        self.log(f"aligned in {command.iteration} iterations ({elapsed:.2f} s): ({x:.3f}, {y:.3f}) mm")
