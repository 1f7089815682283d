"""A camera's calibration as the vision skills use it: pixels to mm on a plane, and when that holds.

Seed 004, section 2 (Figure 3): the robot-camera calibration maps the camera's image plane to the
robot's coordinate system. That map holds for one geometry only: the flange camera's for the photo
pose it was made at, the fixed camera's for the height the part is held at over the backlight. So
each camera's table says both::

    [calibration.flange_camera]
    homography = "qc_calibration/flange_plane.json"   # `cell calibrate homography` output
    at_pose = "photo"               # valid with the robot there ([poses] name or x;y;z;rx;ry;rz)
    tolerance_mm = 1.0              # how far the tool may be from it...
    tolerance_deg = 0.5             # ...and how far turned

    [calibration.fixed_camera]
    mm_per_px = 0.1                 # a plain scale: the camera square above the plane
    plane_z = 60.0                  # valid with the held part's top face (the tool) at this height
    tolerance_mm = 0.5

A plain scale measures from the image's top-left corner in image axes (enough to measure a part);
with ``center_mm = [x, y]`` and ``yaw_deg`` it also says where the view's centre is in the robot
frame and how its image x axis is turned (a camera square above the plane), which is enough to
locate. A homography whose image points were undistorted names its camera file, and frames are
undistorted the same way before use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from algo.calibration.plane_file import plane_from_homography_file
from algo.geometry import Pose
from algo.vision.plane import ImagePlane
from cell.station.tables import StationTables, Table, station_table
from devices.interfaces import Robot
from devices.params import ConfigError, Params
from skills.targets import POSES


@dataclass
class CameraPlane:
    """One camera's image-to-plane map and the robot geometry it is valid for."""

    camera: str
    plane: ImagePlane
    source: str                          # where it came from, for messages
    at_pose: Pose | None = None
    plane_z: float | None = None
    tolerance_mm: float = 1.0
    tolerance_rad: float = math.radians(0.5)
    undistort: Any = None                # algo.calibration.undistort.Undistorter, or None

    def invalid_because(self, robot: Robot) -> str | None:
        """Why the calibration does not hold with the robot where it is now (None: it holds)."""
        if robot.state().moving:
            return f"{self.camera}: the robot is still moving (a photo needs it at rest)"
        tool = robot.tcp_pose()
        if self.at_pose is not None:
            off = tool.distance_to(self.at_pose)
            turn = _rotation_between(tool, self.at_pose)
            if off > self.tolerance_mm or turn > self.tolerance_rad:
                return (f"{self.camera}: the calibration ({self.source}) holds at {self.at_pose}; the tool is "
                        f"{off:.1f} mm and {math.degrees(turn):.2f} deg away from it")
        if self.plane_z is not None:
            tilt = math.acos(max(-1.0, min(1.0, -float(tool.rotation_matrix()[2, 2]))))
            if abs(tool.z - self.plane_z) > self.tolerance_mm or tilt > self.tolerance_rad:
                return (f"{self.camera}: the calibration ({self.source}) holds with the tool at z = "
                        f"{self.plane_z:g} mm pointing down; it is at z = {tool.z:.1f} mm, tilted "
                        f"{math.degrees(tilt):.2f} deg")
        return None

    def prepare(self, image: np.ndarray) -> np.ndarray:
        """The frame as the calibration expects it (lens distortion removed when it was)."""
        return self.undistort.image(image) if self.undistort is not None else image


def _rotation_between(a: Pose, b: Pose) -> float:
    turn = a.rotation_matrix().T @ b.rotation_matrix()
    return math.acos(max(-1.0, min(1.0, (float(np.trace(turn)) - 1.0) / 2.0)))


def read_camera_planes(calibration: Params, tables: StationTables) -> dict[str, CameraPlane]:
    """Every ``[calibration.CAMERA]`` table of the station, by camera role."""
    poses = tables.get(POSES)
    return {camera: read_camera_plane(calibration, camera, poses) for camera in list(calibration.keys())}


def read_camera_plane(calibration: Params, camera: str, poses: dict[str, Pose]) -> CameraPlane:
    """The calibration of `camera` from the station's ``[calibration.CAMERA]`` table."""
    if camera not in calibration:
        raise calibration.error(None, f"no [calibration.{camera}] table: the vision skills need the camera's "
                                      "homography file or mm_per_px")
    t = calibration.table(camera)
    undistort = None
    if "homography" in t:
        if "mm_per_px" in t:
            raise t.error("mm_per_px", "give either homography or mm_per_px, not both")
        path = t.get_path("homography")
        from algo.calibration.errors import CalibrationError

        try:
            plane, undistort = plane_from_homography_file(path)
        except (CalibrationError, OSError) as exc:
            # A bad file is reported by the loader itself, with the calibration file's path and line.
            raise t.error("homography", str(exc)) from None
        source = str(path.name)
    else:
        scale = t.get_float("mm_per_px", positive=True)
        center = t.get_floats("center_mm", None, length=2)
        yaw = math.radians(t.get_float("yaw_deg", 0.0))
        width, height = (int(v) for v in t.get_floats("image_size", [0, 0], length=2))
        if center is None:
            plane = ImagePlane.from_scale(scale)
        else:
            if width <= 0 or height <= 0:
                raise t.error("image_size", "center_mm needs image_size = [width, height] (px) to find the centre")
            plane = ImagePlane.from_homography(_looking_down(scale, center, yaw, (width, height)))
        source = f"{scale:g} mm/px"
    at_pose = None
    if "at_pose" in t:
        ref = t.raw("at_pose")
        if isinstance(ref, str) and ";" not in ref:
            if ref not in poses:
                raise t.error("at_pose", f"no pose '{ref}' in [poses] (poses: {', '.join(sorted(poses)) or 'none'})")
            at_pose = poses[ref]
        else:
            try:
                at_pose = Pose.parse(ref) if isinstance(ref, str) else Pose.from_seq(t.get_floats("at_pose"))
            except ConfigError:
                raise            # already names the file, line and key
            except ValueError as exc:
                raise t.error("at_pose", str(exc)) from None
    plane_z = t.get_float("plane_z", None)
    tolerance_mm = t.get_float("tolerance_mm", 1.0, positive=True)
    tolerance_deg = t.get_float("tolerance_deg", 0.5, positive=True)
    t.finish()
    return CameraPlane(camera, plane, source, at_pose, plane_z, tolerance_mm, math.radians(tolerance_deg), undistort)


def _looking_down(mm_per_px: float, center: list[float], yaw: float, size: tuple[int, int]) -> np.ndarray:
    """Image px -> plane mm for a camera square above the plane (as `worlds.imaging.render.CameraView`
    builds it): image x along plane angle `yaw`, image y along the plane's direction 90 deg clockwise
    from it, as a camera looking down sees the plane."""
    c, s = math.cos(yaw), math.sin(yaw)
    lin = mm_per_px * np.array([[c, s], [s, -c]])
    centre_px = np.array([(size[0] - 1) / 2.0, (size[1] - 1) / 2.0])
    m = np.eye(3)
    m[:2, :2] = lin
    m[:2, 2] = np.asarray(center, dtype=float) - lin @ centre_px
    return m


CAMERA_PLANES: Table[dict[str, CameraPlane]] = Table(
    "calibration", read_camera_planes, "camera calibrations: [calibration.CAMERA] homography or mm_per_px",
    required=True)


def camera_plane(node: Any, camera: str) -> CameraPlane:
    """The calibration of the node's `camera` role (parsed when the station was built)."""
    planes = station_table(node, CAMERA_PLANES)
    if camera not in planes:
        from cell.tree.node import NodeError

        raise NodeError(node, f"no [calibration.{camera}] table: the vision skills need the camera's "
                              f"homography file or mm_per_px (cameras: {', '.join(sorted(planes)) or 'none'})")
    return planes[camera]
