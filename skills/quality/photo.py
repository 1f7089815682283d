"""What LocatePart and MeasurePart share: take a photo where the calibration holds, process it off the
tick, try again a bounded number of times.

``initialise`` checks the robot stands where the camera's calibration is valid (`camera_plane`) and
starts a grab; ``update`` polls the grab, then the image work (`VisionJob`), and hands the result to
the skill. A grab without a frame, or a result the skill wants another look at (no part found), costs
one attempt; after the last one the skill fails with the reason. Every wait is bounded by
``timeout_ms``. A halted photo leaves nothing running in the outside world: the camera's grab and
the image work finish on their own and are dropped.
"""

from __future__ import annotations

from typing import Any, ClassVar

from cell.station.tables import Table
from cell.telemetry import Overlay
from cell.tree.ports import INT, STR, DevicePort, InputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import RUNNING, Status
from devices.base import OpStatus
from devices.interfaces import Camera, Frame, Robot
from skills.quality.camera_plane import CAMERA_PLANES, CameraPlane, camera_plane
from skills.quality.vision_job import VisionJob
from skills.targets import POSES


class PhotoSkill(Skill):
    """Base of the vision skills of the QC station (not registered itself)."""

    TABLES: ClassVar[tuple[Table[Any], ...]] = (CAMERA_PLANES, POSES)

    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("attempts", INT, 3, "photos to try (a frame that does not come, or nothing found, costs one)"),
        InputPort("timeout_ms", INT, 5000, "give up after this long"),
        InputPort("record_step", STR, "", "part-record step name (default: the skill's own)"),
    )
    DEVICES: ClassVar[tuple[DevicePort, ...]] = (
        DevicePort("camera", Camera, "the camera to take the photo with"),
        DevicePort("robot", Robot, "the robot (its pose must be where the camera's calibration holds)"),
    )
    ALARM_CLASS = "hold"   # a camera that gives no usable picture stops the cycle for the operator

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.calibration: CameraPlane | None = None
        self.grab_status: OpStatus[Frame] | None = None
        self.job: VisionJob[Any] | None = None
        self.frame: Frame | None = None
        self.left = 0
        self.deadline = 0.0
        self.problem: str | None = None
        self.notes: list[str] = []

    def setup(self, **kwargs: Any) -> None:
        # Read the calibration now, so a bad file stops the station before anything moves.
        if "camera" in self.device and self.ctx.services.station is not None:
            self.calibration = camera_plane(self, self.camera_role())

    def camera_role(self) -> str:
        return str(getattr(self.dev("camera"), "name", "camera"))

    # -- for subclasses ---------------------------------------------------------------------------
    def work(self, image: Any, calibration: CameraPlane) -> Any:
        """The image processing, off the tick on a wall clock (no device, no tree access here)."""
        raise NotImplementedError

    def again(self, result: Any) -> str | None:
        """A reason to take another photo (nothing found), or None to accept `result`."""
        return None

    def finish(self, frame: Frame, result: Any) -> Status:
        raise NotImplementedError

    def out_of_attempts(self, reason: str) -> Status:
        """Every attempt used up: raise the alarm and fail."""
        self.raise_alarm(self.path, reason, code="vision", alarm_class=self.ALARM_CLASS)
        return self.fail(reason)

    # -- the lifecycle ----------------------------------------------------------------------------
    def initialise(self) -> None:
        super().initialise()
        self.problem = None
        self.job = None
        self.frame = None
        self.notes = []
        self.left = max(1, self.get_input("attempts"))
        self.deadline = self.clock.now() + self.get_input("timeout_ms") / 1000.0
        if self.calibration is None:
            self.calibration = camera_plane(self, self.camera_role())
        robot: Robot = self.dev("robot")
        standing = robot.fault()
        if standing is not None:
            self.problem = f"{standing.device}: {standing.reason}"
            return
        self.problem = self.calibration.invalid_because(robot)
        if self.problem is not None:
            # The tree brought the robot to the wrong place for this photo: the operator must know.
            self.raise_alarm(self.path, self.problem, code="calibration", alarm_class=self.ALARM_CLASS)
            return
        self._grab()

    def _grab(self) -> None:
        self.left -= 1
        self.job = None
        self.grab_status = self.dev("camera").grab()

    def update(self) -> Status:
        if self.problem is not None:
            return self.fail(self.problem)
        if self.clock.now() > self.deadline:
            return self.fail(f"no result within {self.get_input('timeout_ms')} ms "
                             f"({'; '.join(self.notes) or 'still waiting for the camera'})")
        if self.job is None:
            grab = self.grab_status
            assert grab is not None
            if not grab.done:
                return RUNNING
            if grab.error is not None:
                self.notes.append(grab.error.reason)
                if self.left > 0:
                    self.log(f"{grab.error.device}: {grab.error.reason}; taking another photo")
                    self._grab()
                    return RUNNING
                return self.out_of_attempts(f"{grab.error.device}: {grab.error.reason} "
                                            f"({self.get_input('attempts')} attempts)")
            frame = grab.result
            self.frame = frame
            calibration = self.calibration
            assert calibration is not None
            self.job = VisionJob(lambda: self.work(calibration.prepare(frame.image), calibration),
                                 inline=self.clock.simulated, name=self.path)
        if not self.job.done:
            return RUNNING
        try:
            result = self.job.result()
        except Exception as exc:  # a vision bug on a strange image: a failure with the reason, not a crash
            return self.out_of_attempts(f"image processing failed: {type(exc).__name__}: {exc}")
        why = self.again(result)
        if why is not None:
            self.notes.append(why)
            if self.left > 0:
                self.log(f"{why}; taking another photo")
                self._grab()
                return RUNNING
            return self.out_of_attempts(f"{why} ({self.get_input('attempts')} photos)")
        assert self.frame is not None
        return self.finish(self.frame, result)

    # -- shared helpers ---------------------------------------------------------------------------
    def publish_frame(self, frame: Frame, overlays: list[Overlay]) -> None:
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("frame", camera=frame.camera, image=frame.image, timestamp=frame.timestamp,
                              seq=frame.seq, overlays=overlays)

    def telemetry_active(self) -> bool:
        telemetry = self.ctx.services.telemetry
        return telemetry is not None and telemetry.active

    def records(self) -> Any:
        return self.ctx.services.records
