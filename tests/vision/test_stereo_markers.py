"""RGB marker blob analysis and triangulation from two calibrated, non-rectified cameras (paper 003).

The rig is deliberately not parallel: two cameras 210 mm apart, toed in towards the scene, at
different heights and one rolled, so rows do not correspond and only the projection matrices link
the views. Margin: ~420 mm from cameras converging at ~30 deg, a centroid error of 0.1 px moves the
point ~0.1 mm; we ask for 1 mm.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from algo.vision.markers import (
    CameraModel,
    find_markers,
    locate_markers,
    reprojection_px,
    triangulate,
    undistort_pixels,
)
from worlds.imaging.stereo import PinholeCamera, Scene, SceneMarker, SceneObject, outline, render_stereo

MARGIN_MM = 1.0


def verged_rig() -> tuple[PinholeCamera, PinholeCamera]:
    left = PinholeCamera.look_at((-100.0, -40.0, 420.0), (10.0, 5.0, 0.0), (0.0, 1.0, 0.0), 620.0)
    right = PinholeCamera.look_at((110.0, -20.0, 400.0), (-5.0, 0.0, 0.0), (0.15, 1.0, 0.0), 580.0,
                                  principal=(322.0, 236.0))
    return left, right


def test_the_rig_is_not_rectified() -> None:
    left, right = verged_rig()
    angle = math.degrees(math.acos(float(np.clip(left.R[2] @ right.R[2], -1, 1))))
    assert angle > 20.0                                         # optical axes converge
    p = np.array([[30.0, 40.0, 20.0]])
    assert abs(left.project(p)[0, 1] - right.project(p)[0, 1]) > 5.0   # not the same row


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_markers_triangulate_within_a_millimetre(seed: int) -> None:
    left, right = verged_rig()
    rng = np.random.default_rng(seed)
    markers = [SceneMarker(colour, (float(rng.uniform(-60, 60)), float(rng.uniform(-50, 50)),
                                    float(rng.uniform(10, 70))))
               for colour in ("red", "green", "blue")]
    bottle = SceneObject("bottle", outline("circle", 30.0), 0.0, 0.0, 0.0, 5.0)
    pair = render_stereo(left, right, Scene([bottle], markers), rng)
    found = locate_markers(pair.left, pair.right, CameraModel(left.projection()), CameraModel(right.projection()))
    assert set(found) == {"red", "green", "blue"}
    for truth in pair.markers:
        marker = found[truth.colour]
        assert math.dist(marker.position, truth.world_mm) <= MARGIN_MM, (truth, marker)
        assert marker.reprojection_px < 0.5
        # OpenCV's homogeneous DLT on the same centroids gives the same point.
        x = cv2.triangulatePoints(left.projection(), right.projection(),
                                  np.array(marker.left.centroid).reshape(2, 1),
                                  np.array(marker.right.centroid).reshape(2, 1))
        assert np.allclose((x[:3] / x[3]).ravel(), marker.position, atol=0.05)


@settings(max_examples=60, deadline=None)
@given(st.tuples(st.floats(-80, 80), st.floats(-80, 80), st.floats(-20, 120)),
       st.floats(-150, -40), st.floats(40, 150), st.floats(250, 600))
def test_exact_projections_give_the_point_back(point: tuple[float, float, float], x_left: float,
                                               x_right: float, height: float) -> None:
    left = PinholeCamera.look_at((x_left, -30.0, height), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 600.0)
    right = PinholeCamera.look_at((x_right, 25.0, height * 0.9), (5.0, 0.0, 0.0), (0.2, 1.0, 0.0), 650.0)
    p = np.array([point])
    got = triangulate(left.projection(), right.projection(), left.project(p), right.project(p))
    assert np.allclose(got, p, atol=1e-6)
    assert reprojection_px(left.projection(), got, left.project(p))[0] < 1e-6


def test_distorted_centroids_are_undistorted_first() -> None:
    left, right = verged_rig()
    dist = np.array([-0.25, 0.08, 0.001, -0.0005, 0.0])
    points = np.array([[40.0, -30.0, 25.0], [-90.0, 70.0, 60.0], [95.0, 80.0, 10.0]])

    def distorted(cam: PinholeCamera) -> np.ndarray:
        rvec, _ = cv2.Rodrigues(cam.R)
        px, _ = cv2.projectPoints(points, rvec, cam.t, cam.K, dist)
        return np.asarray(px.reshape(-1, 2))

    uv_l, uv_r = distorted(left), distorted(right)
    assert np.allclose(undistort_pixels(uv_l, left.K, dist), left.project(points), atol=1e-3)
    fixed = triangulate(left.projection(), right.projection(), undistort_pixels(uv_l, left.K, dist),
                        undistort_pixels(uv_r, right.K, dist))
    raw = triangulate(left.projection(), right.projection(), uv_l, uv_r)
    assert np.allclose(fixed, points, atol=1e-3)
    assert np.max(np.linalg.norm(raw - points, axis=1)) > 1.0      # ignoring the lens costs millimetres
    assert np.max(np.linalg.norm(fixed - points, axis=1)) < 1e-3


def test_the_shape_filter_refuses_a_red_bar() -> None:
    left, right = verged_rig()
    rng = np.random.default_rng(8)
    bar = SceneObject("bar", outline("rectangle", 40.0, aspect=0.12), 0.0, 30.0, 0.3, 10.0, bgr=(40, 40, 210))
    ball = SceneMarker("red", (-30.0, -30.0, 30.0))
    pair = render_stereo(left, right, Scene([bar], [ball]), rng)
    reds = find_markers(pair.left)["red"]
    assert len(reds) == 1                                      # the ball, not the bar
    assert math.dist(reds[0].centroid, pair.markers[0].left_px) < 0.3
    assert find_markers(pair.left)["green"] == []
