"""The PCB repair end-effector as the station knows it: where the flange camera sits on the tool, what
lens it has, and the laser calibration. Read once per station from its ``[calibration]`` table::

    [calibration]
    laser = "pcb_repair_laser.json"        # cell vision laser-calibrate (docs/laser-calibration.md)
    camera_offset_mm = [0.0, -40.0, 140.0] # optical centre in the tool frame (hand-eye), mm
    camera_mount_yaw_deg = 0.0             # camera x axis from the tool x axis, about the tool z axis
    camera_dfov_deg = 55.0                 # diagonal field of view (Logitech C270 datasheet), or:
    # camera = "calib/pcb_camera.json"    # `cell calibrate camera`: its intrinsics, and IBVS frames undistorted

The tool point is the hot-air nozzle's tip; the camera looks straight down (paper 2.1: camera and
lasers fixed on the end-effector). Image x runs along the tool's x axis and image y against its y
axis (`algo.vision.ibvs.looking_down_rotation`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from algo.calibration.undistort import Undistorter
from algo.geometry import Pose
from algo.vision.ibvs import CameraIntrinsics, looking_down_rotation
from algo.vision.laser import LaserCalibration, load_calibration
from cell.errors import CellError
from cell.station.tables import Table, station_table
from cell.tree.node import Node
from devices.params import Params


def tool_yaw(pose: Pose) -> float:
    """The tool's rotation about the vertical (a SCARA's t1 + t2)."""
    r = pose.rotation_matrix()
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


@dataclass(frozen=True)
class EndEffector:
    """Camera mounting, lens and laser calibration of the station's end-effector."""

    camera_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mount_yaw_rad: float = 0.0
    dfov_deg: float = 55.0
    laser_file: Path | None = None
    laser: LaserCalibration | None = field(default=None, compare=False)
    camera_file: Path | None = None
    undistorter: Undistorter | None = field(default=None, compare=False)

    @classmethod
    def from_params(cls, table: Params, station_dir: Path) -> EndEffector:
        d = cls()
        offset = table.get_floats("camera_offset_mm", list(d.camera_offset_mm), length=3)
        yaw = math.radians(table.get_float("camera_mount_yaw_deg", 0.0, min=-360.0, max=360.0))
        if "camera" in table and "camera_dfov_deg" in table:
            raise table.error("camera_dfov_deg", "give either camera (a camera file) or camera_dfov_deg, not both")
        dfov = table.get_float("camera_dfov_deg", d.dfov_deg, min=1.0, max=170.0)
        camera_file = table.get_path("camera", None, base=station_dir)
        laser_file = table.get_path("laser", None, base=station_dir)
        table.finish()   # a misspelt key is an error, not a silent default
        # A bad file is reported by its own path, line and key.
        laser = load_calibration(laser_file) if laser_file is not None else None
        undistorter = None
        if camera_file is not None:
            try:
                undistorter = Undistorter.from_file(camera_file)
            except (CellError, OSError) as exc:
                raise table.error("camera", str(exc)) from None
        return cls((offset[0], offset[1], offset[2]), yaw, dfov, laser_file, laser, camera_file, undistorter)

    def intrinsics(self, resolution: tuple[int, int]) -> CameraIntrinsics:
        """The camera's pinhole model: the calibrated one (of the undistorted frames) when [calibration]
        names a camera file, else the one the datasheet's field of view gives."""
        if self.undistorter is None:
            return CameraIntrinsics.from_diagonal_fov(resolution[0], resolution[1], self.dfov_deg)
        size = tuple(self.undistorter.image_size)
        if tuple(resolution) != size:
            raise ValueError(f"the camera file {self.camera_file} is for {size[0]}x{size[1]} images; the camera "
                             f"gives {resolution[0]}x{resolution[1]}")
        return CameraIntrinsics.from_matrix(self.undistorter.camera_matrix, resolution[0], resolution[1])

    def prepare(self, image: np.ndarray) -> np.ndarray:
        """A frame as `intrinsics` describes it: lens distortion removed when the camera is calibrated.
        (The laser depth model is fitted on raw frames and takes them as they come.)"""
        return self.undistorter.image(image) if self.undistorter is not None else image

    def camera_centre(self, tool: Pose) -> tuple[float, float, float]:
        """The optical centre in the robot frame, mm."""
        c = tool.position() + tool.rotation_matrix() @ np.asarray(self.camera_offset_mm, float)
        return (float(c[0]), float(c[1]), float(c[2]))

    def camera_rotation(self, tool: Pose) -> np.ndarray:
        """Camera-to-robot rotation (columns: the camera axes) at this tool pose."""
        return looking_down_rotation(tool_yaw(tool), self.mount_yaw_rad)

    def point_xy(self, tool: Pose, point: str) -> tuple[float, float]:
        """Where the camera's optical axis (``camera``) or the nozzle (``tool``) is, robot frame."""
        if point == "tool":
            return (tool.x, tool.y)
        c = self.camera_centre(tool)
        return (c[0], c[1])

    def height_offset(self, point: str) -> float:
        """How far above the tool point the chosen point is (the camera looks straight down)."""
        return self.camera_offset_mm[2] if point == "camera" else 0.0

    def require_laser(self) -> LaserCalibration:
        if self.laser is None:
            raise ValueError("the station has no laser calibration: set [calibration] laser = \"FILE.json\" "
                             "(cell vision laser-calibrate)")
        return self.laser


END_EFFECTOR: Table[EndEffector] = Table(
    "calibration", lambda table, tables: EndEffector.from_params(table, tables.directory),
    "the end-effector: camera and nozzle offsets, camera and laser calibration files")


def end_effector(node: Node) -> EndEffector:
    """The station's end-effector, parsed when the station was built; defaults outside a station.

    A bad ``[calibration]`` value is reported by `cell validate` and stops the station's build, with
    the file, line and key."""
    return station_table(node, END_EFFECTOR)
