"""LocateObjects3D: grab both cameras of the parallel pair, find every object's 3D centroid in the robot frame.

Paper 002, section IV and figure 4: segment both images, take each object's centroid from its image
moments, its depth from the centroids' disparity (Z = b f / d), X and Y from the pinhole model, then
the rigid transform to the robot frame (`algo.vision.stereo`, calibration in ``[vision.stereo]``).
The objects found are written to the blackboard for `ClassifyObject`; the left image's region of each
object goes with it, since the classification measures its outline.

``[vision.locate]`` (optional): ``min_area_px`` (default 400), ``max_row_px`` (how far apart a pair's
centroids may be in rows, default 4), ``depth_mm = [min, max]`` (default [100, 1000]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from algo.geometry import Pose
from algo.vision.stereo import LocatedObject, StereoRig, locate_objects, mm_per_px
from cell.station.tables import StationTables, Table, station_table
from cell.tree.ports import INT, DevicePort, InputPort, OutputPort
from cell.tree.status import SUCCESS, Status
from devices.interfaces import Camera, Frame
from devices.params import Params
from skills.sorting.station import STEREO_RIG, stereo_rig
from skills.stereo_grab import StereoGrab


@dataclass(frozen=True, eq=False)
class SeenObject:
    """One object seen by both cameras: its top-face centroid in the robot frame and its left-image region."""

    pose: Pose                  # robot frame, mm; orientation level
    located: LocatedObject
    mm_per_px: float            # pixel size at the object (pinhole: Z / f)

    def __str__(self) -> str:
        return f"object at {self.pose.x:.1f};{self.pose.y:.1f};{self.pose.z:.1f} mm"


@dataclass(frozen=True)
class LocateSettings:
    min_area_px: float = 400.0
    max_row_px: float = 4.0
    depth_mm: tuple[float, float] = (100.0, 1000.0)


def read_locate_settings(vision: Params, _: StationTables) -> LocateSettings:
    """``[vision.locate]``: what counts as an object in the stereo images (defaults when absent)."""
    if "locate" not in vision:
        return LocateSettings()
    p = vision.table("locate")
    depth = p.get_floats("depth_mm", [100.0, 1000.0], length=2)
    settings = LocateSettings(p.get_float("min_area_px", 400.0, positive=True),
                              p.get_float("max_row_px", 4.0, positive=True), (depth[0], depth[1]))
    p.finish()
    return settings


LOCATE_SETTINGS: Table[LocateSettings] = Table("vision", read_locate_settings,
                                               "[vision.locate]: min_area_px, max_row_px, depth_mm")


class LocateObjects3D(StereoGrab):
    """Grab the left and right cameras together and locate every object seen in both (paper 002, IV):
    `objects` gets them nearest the robot first, `count` how many. FAILURE with the reason when a grab
    fails or times out, or when no object is seen in both images."""

    TABLES = (STEREO_RIG, LOCATE_SETTINGS)
    PORTS = (
        InputPort("timeout_ms", INT, 2000, "time allowed for both grabs"),
        OutputPort("objects", Any, None, "the objects seen in both images (for ClassifyObject)"),
        OutputPort("count", INT, None, "how many objects were found"),
    )
    DEVICES = (DevicePort("left", Camera, "the left camera of the parallel pair", default_role="left_camera"),
               DevicePort("right", Camera, "the right camera", default_role="right_camera"))

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.rig: StereoRig | None = None
        self.settings = LocateSettings()

    def setup(self, **kwargs: Any) -> None:
        self.rig = stereo_rig(self)
        self.settings = station_table(self, LOCATE_SETTINGS)

    def use_pair(self, left: Frame, right: Frame) -> Status:
        assert self.rig is not None
        s = self.settings
        left_image, right_image = self.rig.prepare(left.image, right.image)
        located = locate_objects(left_image, right_image, self.rig, min_area_px=s.min_area_px,
                                 max_row_px=s.max_row_px, depth_range_mm=s.depth_mm)
        seen = [SeenObject(Pose(*obj.robot_mm), obj, mm_per_px(obj, self.rig)) for obj in located]
        seen.sort(key=lambda o: (o.pose.x ** 2 + o.pose.y ** 2, o.pose.x, o.pose.y))
        self.set_output("objects", seen)
        self.set_output("count", len(seen))
        if not seen:
            return self.fail("no object seen in both camera images")
        self.log(f"{len(seen)} object(s): " + ", ".join(str(o) for o in seen))
        return SUCCESS
