"""Stereo depth and position from centroids (paper 002 section IV) on rendered pairs of the paper's rig.

Margin: with b = 60 mm, f = 600 px and the objects' tops 200..245 mm from the cameras, one pixel of
disparity error is Z^2 / (b f) = 1.1..1.7 mm of depth. Centroids of ~100-pixel-wide silhouettes
under 0.8 px blur and 2-level noise are good to a few hundredths of a pixel, so we ask for 1 mm in
depth and 0.5 mm across (a fifth of a pixel of disparity), well inside one pixel's worth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from algo.geometry import rotvec_to_matrix
from algo.vision.stereo import (
    StereoRig,
    camera_point,
    depth_from_disparity,
    locate_objects,
    match_blobs,
    object_blobs,
    object_mask,
    to_robot,
)
from devices.params import ConfigError, TomlSource
from worlds.imaging.stereo import (
    PinholeCamera,
    Scene,
    SceneObject,
    outline,
    paper_rig,
    render_stereo,
)

DEPTH_MARGIN_MM = 1.0
LATERAL_MARGIN_MM = 0.5


def rig_for(left: PinholeCamera) -> StereoRig:
    """The vision's view of a simulated rig: intrinsics and the left camera's pose in the world."""
    r, t = left.robot_from_camera()
    return StereoRig(float(left.K[0, 0]), float(left.K[0, 2]), float(left.K[1, 2]), 60.0, r, t)


def test_the_papers_formulas() -> None:
    assert depth_from_disparity(100.0, 60.0, 600.0) == pytest.approx(360.0)          # eq. (2)
    rig = StereoRig(600.0, 320.0, 240.0, 60.0, np.eye(3), np.array([10.0, 20.0, 30.0]))
    assert camera_point(380.0, 180.0, 300.0, rig) == pytest.approx((30.0, -30.0, 300.0))   # eq. (3)
    assert to_robot((1.0, 2.0, 3.0), rig) == pytest.approx((11.0, 22.0, 33.0))         # eq. (4)
    with pytest.raises(ValueError, match="disparity must be positive"):
        depth_from_disparity(-2.0, 60.0, 600.0)


def scene(rng: np.random.Generator) -> Scene:
    """Four of the catalog's kinds of plate on a 2 x 2 grid, at random heights and turns."""
    kinds = [("gear", {"teeth": 5, "root": 0.67, "duty": 0.4}), ("gear", {"teeth": 10, "root": 0.746}),
             ("gear", {"teeth": 3, "root": 0.202, "duty": 0.24}), ("circle", {})]
    # Inside the field both cameras share: x in [-41, 101] mm, |y| < 76 mm at the highest tops.
    spots = [(-10.0, 38.0), (70.0, 38.0), (-10.0, -38.0), (70.0, -38.0)]
    objects = [SceneObject(f"o{i}", outline(kind, float(rng.uniform(22, 28)), **shape),
                           x + float(rng.uniform(-3, 3)), y + float(rng.uniform(-3, 3)),
                           float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(5, 50)))
               for i, ((kind, shape), (x, y)) in enumerate(zip(kinds, spots, strict=True))]
    return Scene(objects)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_depth_and_position_on_the_papers_rig(seed: int) -> None:
    left, right = paper_rig()
    rig = rig_for(left)
    rng = np.random.default_rng(seed)
    pair = render_stereo(left, right, scene(rng), rng)
    located = locate_objects(pair.left, pair.right, rig)
    assert len(located) == len(pair.objects)
    for truth in pair.objects:
        found = min(located, key=lambda o: math.dist(o.robot_mm[:2], truth.world_mm[:2]))
        dx, dy, dz = np.subtract(found.robot_mm, truth.world_mm)
        assert abs(dz) <= DEPTH_MARGIN_MM, (truth, found.robot_mm)
        assert math.hypot(dx, dy) <= LATERAL_MARGIN_MM, (truth, found.robot_mm)
        assert found.camera_mm[2] == pytest.approx(truth.left_camera_mm[2], abs=DEPTH_MARGIN_MM)
        # The centroid the depth comes from is the projected top face's, to a small fraction of a pixel.
        assert math.dist(found.left.centroid, truth.left_px) < 0.15


def test_robot_frame_from_a_rotated_and_moved_rig() -> None:
    # The pair hangs over (420, -130) of the robot base, turned 35 deg about the vertical.
    yaw = math.radians(35.0)
    base = np.array([420.0, -130.0, 250.0])
    along = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    up = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    left = PinholeCamera.look_at(base, base - (0, 0, 250.0), up, 600.0)
    right = PinholeCamera.look_at(base + 60.0 * along, base + 60.0 * along - (0, 0, 250.0), up, 600.0)
    rng = np.random.default_rng(11)
    plate = SceneObject("p", outline("gear", 27.0, teeth=5, root=0.67, duty=0.4), 455.0, -110.0, 0.4, 22.0)
    pair = render_stereo(left, right, Scene([plate]), rng)
    (found,) = locate_objects(pair.left, pair.right, rig_for(left))
    assert np.allclose(found.robot_mm, (455.0, -110.0, 22.0), atol=DEPTH_MARGIN_MM)


def test_matching_pairs_each_object_with_itself() -> None:
    left, right = paper_rig()
    rng = np.random.default_rng(4)
    pair = render_stereo(left, right, scene(rng), rng)
    rig = rig_for(left)
    blobs_l = object_blobs(object_mask(pair.left))
    blobs_r = object_blobs(object_mask(pair.right))
    pairs = match_blobs(blobs_l, blobs_r, rig)
    assert len(pairs) == 4
    for i, j in pairs:
        truth = min(pair.objects, key=lambda t: math.dist(t.left_px, blobs_l[i].centroid))
        assert math.dist(blobs_r[j].centroid, truth.right_px) < 0.2


def test_rig_from_station_config() -> None:
    text = ("[stereo]\nfocal_px = 600.0\nprincipal_point_px = [319.5, 239.5]\nbaseline_mm = 60.0\n"
            "rotvec_rad = [3.14159265358979, 0.0, 0.0]\ntranslation_mm = [0.0, 0.0, 250.0]\n")
    rig = StereoRig.from_params(TomlSource.from_text(text, "station.toml").params().table("stereo"))
    assert np.allclose(rig.R, rotvec_to_matrix((math.pi, 0.0, 0.0)), atol=1e-9)
    assert to_robot((0.0, 0.0, 250.0), rig) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


@pytest.mark.parametrize(("extra", "line", "message"), [
    ("rotation = [[1, 0], [0, 1]]\n", 5, "stereo.rotation: expected a 3x3 matrix"),
    ("rotation = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n", 5, "not a rotation matrix"),
    ("baseline = 60\n", 5, "stereo.baseline: unknown key"),
])
def test_rig_config_errors_name_the_line(extra: str, line: int, message: str) -> None:
    text = "[stereo]\nfocal_px = 600.0\nprincipal_point_px = [319.5, 239.5]\nbaseline_mm = 60.0\n" + extra
    with pytest.raises(ConfigError) as info:
        StereoRig.from_params(TomlSource.from_text(text, "station.toml").params().table("stereo"))
    assert str(info.value).startswith(f"station.toml:{line}: error: ")
    assert message in str(info.value)
