"""`LaserDepth`: the camera's depth to the board from the two laser spots (paper 2.3.2), and the board
surface's height in the robot frame that follows from it.

With the lasers switched by the tool I/O, a frame is taken with them off first and subtracted from
the one with them on (paper 2.8, background subtraction): a red LED, a brown capacitor or a glint on
a lead next to a spot then drops out, and only the lasers' own light is left. The spots are found
and turned into depth by the station's laser calibration (`algo.vision.laser`: each spot on its
line a + b / Z). No spot, one spot, spots off their lines or a depth far from where the board
should be fail with the reason; the lasers are switched off again on every way out.
"""

from __future__ import annotations

from typing import ClassVar

from algo.vision import laser
from cell.telemetry import Overlay
from cell.tree.node import NodeError
from cell.tree.ports import ANY, BOOL, FLOAT, INT, STR, DevicePort, InputPort, OutputPort, Port
from cell.tree.status import Status
from devices.interfaces import Camera, DigitalIO, Robot
from skills.pcb.mount import end_effector
from skills.pcb.procedure import FAILURE_PORT, ProcedureSkill, StepFailed, Steps


class LaserDepth(ProcedureSkill):
    """Measure the depth from the camera to the board with the two lasers; output it and the board
    surface's height (robot frame)."""

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("nominal_z", FLOAT, None, "where the board surface should be (robot frame, mm); unset: no check"),
        InputPort("max_deviation_mm", FLOAT, 10.0, "a surface farther than this from nominal_z is implausible"),
        InputPort("lasers_signal", STR, "lasers", "tool output switching the lasers; empty: always on, no "
                                                  "background frame"),
        InputPort("background", BOOL, True, "subtract a frame taken with the lasers off"),
        InputPort("settle_ms", INT, 70, "wait after switching the lasers before a frame (two frames at 30 fps)"),
        InputPort("timeout_ms", INT, 5000, "time allowed for the measurement"),
        OutputPort("depth_mm", FLOAT, None, "optical centre to the board, along the optical axis, mm"),
        OutputPort("surface_z", FLOAT, None, "the board surface's height in the robot frame, mm"),
        OutputPort("spots_px", ANY, None, "[[u, v], [u, v]]: the two spots, px"),
        OutputPort("separation_px", FLOAT, None, "distance between the spots, px"),
        OutputPort("result", ANY, None, "everything above as one object, for the part record"),
        FAILURE_PORT,
    )
    DEVICES = (DevicePort("robot", Robot, "the SCARA carrying the camera"),
               DevicePort("camera", Camera, "the flange camera", default_role="flange_camera"),
               DevicePort("io", DigitalIO, "the tool I/O with the lasers' output", default_role="tool_io",
                          optional=True))

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.lasers_on = False

    def setup(self, **kwargs: object) -> None:
        super().setup()
        ee = end_effector(self)
        if self.ctx.services.station is None:
            return
        if ee.laser is None:
            raise NodeError(self, "the station has no laser calibration: set [calibration] laser = \"FILE.json\" "
                                  "(written by cell vision laser-calibrate)")
        signal = self.get_input("lasers_signal") if self.inputs["lasers_signal"].is_literal else None
        io = self.device.get("io")
        if signal and self.ctx.devices and io is None:
            raise NodeError(self, f"lasers_signal = {signal!r} needs the tool I/O (device 'io', role tool_io)")
        if signal and io is not None and io.signals().get(signal) != "out":
            raise NodeError(self, f"the tool I/O has no output {signal!r} for the lasers "
                                  f"(signals: {', '.join(io.signals())})")

    def switch(self, on: bool) -> Steps[None]:
        signal = self.get_input("lasers_signal")
        io: DigitalIO = self.dev("io")
        self.lasers_on = on or self.lasers_on
        yield from self.wait(io.write(signal, on), f"lasers {'on' if on else 'off'}", 1.0)
        self.lasers_on = on
        yield from self.pause(self.get_input("settle_ms") / 1000.0)

    def procedure(self) -> Steps[None]:
        robot: Robot = self.dev("robot")
        camera: Camera = self.dev("camera")
        switched = bool(self.get_input("lasers_signal"))
        self.ready(robot, camera, *((self.dev("io"),) if switched else ()))
        try:
            cal = end_effector(self).require_laser()
        except ValueError as exc:
            raise StepFailed("no_calibration", str(exc)) from None
        background = None
        if switched and self.get_input("background"):
            yield from self.switch(False)
            background = yield from self.grab(camera)
        if switched:
            yield from self.switch(True)
        image = yield from self.grab(camera)
        pose = robot.tcp_pose()
        if switched:
            yield from self.switch(False)
        try:
            reading = laser.measure_depth(image, cal, background=background)
        except laser.LaserDepthError as exc:
            raise StepFailed(exc.code, exc.reason) from None
        camera_z = end_effector(self).camera_centre(pose)[2]
        surface = camera_z - reading.depth_mm      # the camera looks straight down
        nominal = self.optional("nominal_z")
        limit = self.get_input("max_deviation_mm")
        if nominal is not None and limit > 0 and abs(surface - nominal) > limit:
            raise StepFailed("implausible", f"the spots read {reading.depth_mm:.1f} mm: a board surface at "
                                            f"z = {surface:.1f} mm, {surface - nominal:+.1f} mm from where it "
                                            f"should be ({nominal:g} +- {limit:g} mm)")
        spots = [[round(u, 3), round(v, 3)] for u, v in reading.spots_px]
        result = {"depth_mm": round(reading.depth_mm, 4), "surface_z_mm": round(surface, 4),
                  "camera_z_mm": round(camera_z, 4), "spots_px": spots,
                  "separation_px": round(reading.separation_px, 3),
                  "line_residual_px": round(reading.line_residual_px, 3),
                  "depth_linear_mm": round(reading.depth_linear_mm, 3)}
        for name, value in (("depth_mm", reading.depth_mm), ("surface_z", surface), ("spots_px", spots),
                            ("separation_px", reading.separation_px), ("result", result)):
            self.set_output(name, value)
        self.publish("laser", node=self.path, depth_mm=reading.depth_mm, surface_z_mm=surface,
                     separation_px=reading.separation_px, line_residual_px=reading.line_residual_px)
        telemetry = self.ctx.services.telemetry
        if telemetry is not None and telemetry.active:
            telemetry.publish("frame", camera=str(getattr(camera, "name", "camera")), image=image,
                              timestamp=self.clock.now(), seq=0,
                              overlays=[Overlay("circle", center=(p[0], p[1]), radius=8.0, label=f"spot {i}",
                                                colour=(255, 60, 60)) for i, p in enumerate(spots)])
        self.log(f"depth {reading.depth_mm:.2f} mm: board surface at z = {surface:.3f} mm")

    def cleanup(self, new_status: Status) -> None:
        if self.lasers_on and self.get_input("lasers_signal"):
            # Class 3R diodes: never left on when the skill is left, whichever way.
            self.dev("io").write(self.get_input("lasers_signal"), False)
            self.lasers_on = False

