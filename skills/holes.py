"""Vision skills of the SCARA pick and place (seed 001): find the hole in region B, a cylinder in region A.

Both grab one frame from the station's fixed camera, remove the lens distortion, find circles of the
expected size and polarity in their region with the edge-based detector (`algo.vision.circles`),
convert the centre to robot coordinates through the station's calibration (`skills.station_camera`)
and write a tool pose for Pick or Place. The paper's sequence (section V.B): detect the circular hole,
measure its centre in world coordinates, translate it to robot coordinates (eq. 1), pick the
cylinder in region A, place it at the detected position.

- `LocateHole`: exactly one dark circle (a hole) in the region, else FAILURE with the reason and a
  ``hold`` alarm (no hole: the operator must bring the right plate; several: the region is ambiguous).
- `LocateCylinder`: the bright round tops standing in the region; the one nearest the robot's base
  is chosen (the shortest reach); none: FAILURE and a ``hold`` alarm.

A circle's height above the calibrated plane (``height_mm``) matters: a cylinder's top face 22 mm
above the plate's top plane is seen magnified and pushed away from the camera's nadir by up to ~8%
of its distance from it; `StationCamera.to_robot` takes it back along the viewing ray.

How long the image took to search is wall time, different on every run and machine, so it goes to
the telemetry bus only (topic ``vision_compute``: ``node``, ``what``, ``compute_ms``; the recording
plots it), never into the event log, which is the same on every run of a seed.
"""

from __future__ import annotations

import math
import time
from typing import Any, ClassVar

import numpy as np

from algo.geometry import Pose
from algo.vision.circles import CircleSearch, FoundCircle, Polarity, find_circles
from cell.errors import CellError
from cell.station.tables import StationTables, Table, station_table
from cell.telemetry import Overlay
from cell.tree.ports import FLOAT, FLOATS, INT, DevicePort, InputPort, OutputPort, Port
from cell.tree.skill import Skill
from cell.tree.status import FAILURE, RUNNING, SUCCESS, Status
from devices.base import OpStatus
from devices.interfaces import Camera, Frame
from devices.params import Params
from skills.station_camera import StationCamera


def _read_station_camera(table: Params, _: StationTables) -> StationCamera:
    try:
        return StationCamera.from_station(table)
    except CellError as exc:      # a calibration file's own error, with its path and line
        raise table.error(None, str(exc)) from None


STATION_CAMERA: Table[StationCamera] = Table(
    "calibration", _read_station_camera, "the fixed camera's calibration: plane = homography file, camera = "
                                         "camera file", required=True)


def station_camera(node: Any) -> StationCamera:
    """The station's camera calibration (its ``[calibration]`` table), parsed when the station was built."""
    return station_table(node, STATION_CAMERA)


class _LocateCircle(Skill):
    """Grab, undistort, find the circles in the region, write the pose. Subclasses choose."""

    POLARITY: ClassVar[Polarity] = "dark"
    WHAT: ClassVar[str] = "circle"
    TABLES = (STATION_CAMERA,)
    PORTS: ClassVar[tuple[Port, ...]] = (
        InputPort("region", FLOATS, description="where to look: x_min;x_max;y_min;y_max in robot mm"),
        InputPort("diameter_mm", FLOAT, description="the circle's diameter"),
        InputPort("tolerance_mm", FLOAT, 1.0, "how far the measured diameter may be from diameter_mm"),
        InputPort("height_mm", FLOAT, 0.0, "height of the circle above the calibrated plane"),
        InputPort("z_mm", FLOAT, description="tool height of the pose written"),
        InputPort("timeout_ms", INT, 2000, "fail when the camera gives no frame within this time"),
        OutputPort("pose", Pose, None, "tool pose over the circle's centre: x;y;z_mm;0;0;0"),
        OutputPort("found", FLOATS, None, "x;y;diameter of the circle taken (robot mm)"),
    )
    DEVICES = (DevicePort("camera", Camera, "the fixed camera over the table"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.grab: OpStatus[Frame] | None = None
        self.camera_cal: StationCamera | None = None
        self.deadline = 0.0
        self.last_search: CircleSearch | None = None
        self.last_ms = 0.0          # wall time of the last image search, for telemetry only

    def setup(self, **kwargs: Any) -> None:
        self.camera_cal = station_camera(self)

    def initialise(self) -> None:
        super().initialise()
        self.last_search = None
        self.deadline = self.clock.now() + self.get_input("timeout_ms") / 1000.0
        self.grab = self.dev("camera").grab()

    def update(self) -> Status:
        grab = self.grab
        assert grab is not None
        if not grab.done:
            if self.clock.now() > self.deadline:
                return self.fail(f"no frame from the camera within {self.get_input('timeout_ms')} ms")
            return RUNNING
        if grab.error is not None:
            return self.fault(grab.error)
        region = self.get_input("region")
        if len(region) != 4 or region[0] >= region[1] or region[2] >= region[3]:
            return self.fail(f"region is x_min;x_max;y_min;y_max with min < max, got {region}")
        found, search = self.locate(grab.result, region)
        chosen = self.choose(found, search, region)
        if chosen is None:
            return FAILURE
        pose = Pose(chosen.x_mm, chosen.y_mm, self.get_input("z_mm"))
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("located", part_id="", part=self.WHAT, x_mm=chosen.x_mm, y_mm=chosen.y_mm,
                              angle_deg=0.0, score=1.0, camera=grab.result.camera)
        self.set_output("pose", pose)
        self.set_output("found", [chosen.x_mm, chosen.y_mm, chosen.diameter_mm])
        self.log(f"{self.WHAT} at ({chosen.x_mm:.3f}, {chosen.y_mm:.3f}) mm, {chosen.diameter_mm:.2f} mm across")
        return SUCCESS

    def locate(self, frame: Frame, region: list[float]) -> tuple[list[FoundCircle], CircleSearch]:
        """Circles of the expected size and polarity whose centres lie in `region`."""
        cal = self.camera_cal
        assert cal is not None
        height = self.get_input("height_mm")
        diameter = self.get_input("diameter_mm")
        started = time.perf_counter()
        image = cal.undistort(frame.image)
        corners = np.array([[region[0], region[2]], [region[1], region[2]], [region[1], region[3]],
                            [region[0], region[3]]])
        px = cal.to_image(corners, height)
        pad = 0.6 * diameter / cal.plane.mm_per_px((float(px[0, 0]), float(px[0, 1])))
        roi = (math.floor(px[:, 0].min() - pad), math.floor(px[:, 1].min() - pad),
               math.ceil(px[:, 0].max() + pad) + 1, math.ceil(px[:, 1].max() + pad) + 1)
        search = find_circles(image, lambda p: cal.to_robot(p, height), diameter_mm=diameter,
                              tolerance_mm=self.get_input("tolerance_mm"), polarity=self.POLARITY, roi_px=roi)
        self.last_ms = (time.perf_counter() - started) * 1000.0
        self.last_search = search
        inside = [c for c in search.found if region[0] <= c.x_mm <= region[1] and region[2] <= c.y_mm <= region[3]]
        telemetry = self.ctx.services.telemetry
        if telemetry is not None:
            telemetry.publish("vision_compute", node=self.path, what=self.WHAT, compute_ms=round(self.last_ms, 2))
        if telemetry is not None and telemetry.active:
            overlays = [Overlay("circle", center=c.center_px, radius=c.radius_px, label=f"{c.diameter_mm:.2f} mm")
                        for c in inside]
            telemetry.publish("frame", camera=frame.camera, image=image, timestamp=frame.timestamp, seq=frame.seq,
                              overlays=overlays)
        return inside, search

    def region_text(self, region: list[float]) -> str:
        return f"x {region[0]:g}..{region[1]:g}, y {region[2]:g}..{region[3]:g} mm"

    def choose(self, found: list[FoundCircle], search: CircleSearch, region: list[float]) -> FoundCircle | None:
        raise NotImplementedError


class LocateHole(_LocateCircle):
    """Find the one round hole (dark inside) of `diameter_mm` in `region` of the fixed camera's view and
    write a tool pose over its centre at `z_mm` (seed 001, section V.B). No hole or more than one:
    FAILURE with the reason and a ``hold`` alarm."""

    POLARITY = "dark"
    WHAT = "hole"

    def choose(self, found: list[FoundCircle], search: CircleSearch, region: list[float]) -> FoundCircle | None:
        diameter = self.get_input("diameter_mm")
        if not found:
            reason = (f"no round hole of {diameter:g} mm in {self.region_text(region)}: {search.why_not()}")
            self.raise_alarm(self.path, reason, code="no_hole", alarm_class="hold")
            self.fail(reason)
            return None
        if len(found) > 1:
            where = ", ".join(f"({c.x_mm:.1f}, {c.y_mm:.1f})" for c in found)
            reason = f"{len(found)} round holes of {diameter:g} mm in {self.region_text(region)} at {where} mm: " \
                     "which one is meant?"
            self.raise_alarm(self.path, reason, code="several_holes", alarm_class="hold")
            self.fail(reason)
            return None
        return found[0]


class LocateCylinder(_LocateCircle):
    """Find the cylinders standing in `region` (round tops, bright inside, `height_mm` above the
    calibrated plane) and write a tool pose over the one nearest the robot's base at `z_mm`; `count`
    is how many were seen. None: FAILURE with the reason and a ``hold`` alarm."""

    POLARITY = "bright"
    WHAT = "cylinder"
    PORTS = (*_LocateCircle.PORTS, OutputPort("count", INT, None, "how many cylinders stand in the region"))

    def choose(self, found: list[FoundCircle], search: CircleSearch, region: list[float]) -> FoundCircle | None:
        self.set_output("count", len(found))
        if not found:
            reason = (f"no cylinder of {self.get_input('diameter_mm'):g} mm standing in {self.region_text(region)}: "
                      f"{search.why_not()}")
            self.raise_alarm(self.path, reason, code="no_cylinder", alarm_class="hold")
            self.fail(reason)
            return None
        return min(found, key=lambda c: (math.hypot(c.x_mm, c.y_mm), c.x_mm, c.y_mm))


def register(registry: Any) -> None:
    for cls in (LocateHole, LocateCylinder):
        registry.register(cls, origin="skills.holes")
