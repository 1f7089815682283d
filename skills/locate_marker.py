"""LocateMarker3D: the 3D position of a red, green or blue marker seen by two calibrated cameras.

Paper 003 (section III-A): blob analysis finds the marker's colour in each image (HSV thresholds,
area and shape filters), and its point follows from both cameras' projection matrices by least
squares (`algo.vision.markers`). The cameras need not be parallel or rectified: the colour is the
correspondence. Any station with two calibrated cameras can use it.

Calibration, ``[vision.markers]`` of the station file::

    left_projection = [[fx, 0, cx, tx], [0, fy, cy, ty], [0, 0, 1, tz]]   # 3x4, robot frame -> left pixels
    right_projection = [[...], [...], [...]]
    # optional, if the images are not undistorted: left_camera_matrix / left_distortion, and right_...
    max_reprojection_px = 2.0

Without the projections, they are made from the station's ``[vision.stereo]`` rig (the parallel pair of
paper 002: the right camera `baseline_mm` along the left camera's x axis), so the sorting line's pair
triangulates markers too. The point is in the robot frame, because the projections map the robot
frame to pixels.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from algo.geometry import Pose
from algo.vision.markers import DEFAULT_COLOURS, CameraModel, locate_markers
from algo.vision.stereo import StereoRig
from cell.station.tables import StationTables, Table, station_table
from cell.tree.node import NodeError
from cell.tree.ports import FLOAT, INT, STR, DevicePort, InputPort, OutputPort
from cell.tree.status import SUCCESS, Status
from devices.interfaces import Camera, Frame
from devices.params import Params
from skills.stereo_grab import StereoGrab


def projections_from_rig(rig: StereoRig) -> tuple[np.ndarray, np.ndarray]:
    """The two 3x4 projection matrices (robot frame -> pixels) of a parallel rig (paper 002 eq. 1-4)."""
    k = np.array([[rig.focal_px, 0.0, rig.u0], [0.0, rig.fy, rig.v0], [0.0, 0.0, 1.0]])
    r_cam = np.asarray(rig.R, dtype=float).T                  # robot -> left camera
    t_cam = -r_cam @ np.asarray(rig.t, dtype=float)
    left = k @ np.hstack([r_cam, t_cam.reshape(3, 1)])
    # The right camera sits b along the left camera's x axis: x_right = x_left - (b, 0, 0).
    right = k @ np.hstack([r_cam, (t_cam - np.array([rig.baseline_mm, 0.0, 0.0])).reshape(3, 1)])
    return left, right


def _matrix(params: Params, key: str, shape: tuple[int, ...]) -> np.ndarray:
    raw = params.raw(key)
    try:
        m = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise params.error(key, f"expected a {'x'.join(map(str, shape))} matrix of numbers") from None
    if m.shape != shape or not np.all(np.isfinite(m)):
        raise params.error(key, f"expected a {'x'.join(map(str, shape))} matrix of numbers, got shape {m.shape}")
    return m


def camera_models(vision: Params, _: StationTables | None = None) -> tuple[CameraModel, CameraModel, float,
                                                                         StereoRig | None]:
    """(left, right, max reprojection px, rig) from a station's ``[vision.markers]`` or ``[vision.stereo]``;
    the rig (None with explicit projections) prepares the frames (rectified for a calibrated rig)."""
    markers = vision.table("markers", {})
    max_px = markers.get_float("max_reprojection_px", 2.0, positive=True)
    if "left_projection" in markers or "right_projection" in markers:
        models = []
        for side in ("left", "right"):
            p = _matrix(markers, f"{side}_projection", (3, 4))
            k = dist = None
            if f"{side}_camera_matrix" in markers:
                k = _matrix(markers, f"{side}_camera_matrix", (3, 3))
                dist = np.asarray(markers.get_floats(f"{side}_distortion", [0.0] * 5), dtype=float)
            models.append(CameraModel(p, k, dist))
        markers.finish()
        return models[0], models[1], max_px, None
    markers.finish()
    if "stereo" not in vision:
        raise vision.error("markers", "LocateMarker3D needs left_projection and right_projection in "
                                      "[vision.markers], or a [vision.stereo] rig")
    rig = StereoRig.from_params(vision.table("stereo"))
    left, right = projections_from_rig(rig)
    return CameraModel(left), CameraModel(right), max_px, rig


MARKER_CAMERAS: Table[tuple[CameraModel, CameraModel, float, StereoRig | None]] = Table(
    "vision", camera_models, "the stereo cameras: [vision.markers] projections or a [vision.stereo] rig",
    required=True)


class LocateMarker3D(StereoGrab):
    """Grab both cameras and triangulate the `colour` marker (paper 003): SUCCESS with its `position` in the
    robot frame and the RMS `reprojection_px`; FAILURE with the reason when a grab fails, the marker is not
    seen in both images, or the two views do not agree (reprojection above the limit)."""

    TABLES = (MARKER_CAMERAS,)
    PORTS = (
        InputPort("colour", STR, "red", f"the marker colour: {', '.join(DEFAULT_COLOURS)}"),
        InputPort("timeout_ms", INT, 2000, "time allowed for both grabs"),
        OutputPort("position", Pose, None, "the marker's centre (mm, robot frame)"),
        OutputPort("reprojection_px", FLOAT, None, "RMS reprojection error over both images"),
    )
    DEVICES = (DevicePort("left", Camera, "the left camera", default_role="left_camera"),
               DevicePort("right", Camera, "the right camera", default_role="right_camera"))

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.models: tuple[CameraModel, CameraModel] | None = None
        self.max_px = 2.0
        self.rig: StereoRig | None = None

    def setup(self, **kwargs: Any) -> None:
        left, right, self.max_px, self.rig = station_table(self, MARKER_CAMERAS)
        self.models = (left, right)
        colour = self.inputs.get("colour")
        if colour is not None and colour.is_literal and self.get_input("colour") not in DEFAULT_COLOURS:
            raise NodeError(self, f"colour must be one of {', '.join(DEFAULT_COLOURS)}, got "
                                  f"{self.get_input('colour')!r}")

    def use_pair(self, left_frame: Frame, right_frame: Frame) -> Status:
        assert self.models is not None
        colour = self.get_input("colour")
        if colour not in DEFAULT_COLOURS:
            return self.fail(f"colour must be one of {', '.join(DEFAULT_COLOURS)}, got {colour!r}")
        left, right = left_frame.image, right_frame.image
        if self.rig is not None:
            left, right = self.rig.prepare(left, right)
        if left.ndim != 3 or right.ndim != 3:
            return self.fail("colour markers need colour images (the cameras give mono frames)")
        found = locate_markers(left, right, *self.models, colours={colour: DEFAULT_COLOURS[colour]},
                               max_reprojection_px=self.max_px)
        marker = found.get(colour)
        if marker is None:
            return self.fail(f"no {colour} marker seen in both images (or the views disagree by more than "
                             f"{self.max_px:g} px)")
        self.set_output("position", Pose(*marker.position))
        self.set_output("reprojection_px", marker.reprojection_px)
        self.log(f"{colour} marker at {Pose(*marker.position)} ({marker.reprojection_px:.2f} px)")
        return SUCCESS


def register(registry: Any) -> None:
    registry.register(LocateMarker3D, origin="skills.locate_marker")
