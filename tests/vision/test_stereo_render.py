"""The simulated stereo cameras: the paper's rig, the truth they report, determinism, the Camera device."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cell.clock import SimClock
from devices.interfaces import Camera
from worlds.imaging.stereo import (
    PAPER_BASELINE_MM,
    PAPER_SIZE,
    Scene,
    SceneMarker,
    SceneObject,
    SimStereoCamera,
    outline,
    paper_rig,
    render_stereo,
)


def test_the_papers_rig() -> None:
    left, right = paper_rig()
    assert left.size == right.size == PAPER_SIZE == (640, 480)
    assert np.linalg.norm(right.center() - left.center()) == PAPER_BASELINE_MM == 60.0
    assert np.allclose(left.R, right.R)                        # parallel
    # A table point: same row in both images, disparity b f / Z.
    p = np.array([[20.0, -15.0, 10.0]])
    (ul, vl), (ur, vr) = left.project(p)[0], right.project(p)[0]
    assert vl == vr
    z = float(left.to_camera(p)[0, 2])
    assert ul - ur == pytest.approx(60.0 * 600.0 / z, rel=1e-12)


def test_truth_matches_the_images_and_a_seed_fixes_the_noise() -> None:
    left, right = paper_rig()
    scene = Scene([SceneObject("g", outline("gear", 27.0, teeth=5), 30.0, 5.0, 0.3, 12.0)],
                  [SceneMarker("blue", (60.0, 40.0, 30.0))])
    a = render_stereo(left, right, scene, np.random.default_rng(3))
    b = render_stereo(left, right, scene, np.random.default_rng(3))
    c = render_stereo(left, right, scene, np.random.default_rng(4))
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert not np.array_equal(a.left, c.left)
    (obj,) = a.objects
    assert obj.world_mm == (30.0, 5.0, 12.0)
    u, v = (round(x) for x in obj.left_px)
    assert a.left[v, u].mean() > 150                            # the plate is bright where it says
    (mark,) = a.markers
    u, v = (round(x) for x in mark.right_px)
    blue, green, red = (int(x) for x in a.right[v, u])
    assert blue > red + 80 and blue > green + 60


def test_a_simulated_camera_is_a_camera_device() -> None:
    left, _ = paper_rig()
    clock = SimClock(0.02)
    cam = SimStereoCamera("stereo_left", left, lambda: Scene(), clock, np.random.default_rng(0))
    assert isinstance(cam, Camera)
    assert cam.grab().error is not None                        # not connected yet
    cam.connect(1.0)
    assert cam.fault() is None and cam.resolution() == (640, 480)
    clock.advance(5)
    status = cam.grab()
    assert status.success
    frame = status.result
    assert frame.image.shape == (480, 640, 3) and frame.image.dtype == np.uint8
    assert math.isclose(frame.timestamp, 0.1) and frame.camera == "stereo_left" and frame.seq == 1
    cam.close()
