"""Locating parts with the flange camera: several per image, positions, full-turn angles, planes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vision_scenes import BRIGHT_ON_DARK, DARK_ON_BRIGHT, angle_error, catalog, flange_frame, image_angle_deg, image_mm

from algo.vision.locate import locate
from algo.vision.plane import ImagePlane
from catalog.parts import PartGeometry
from worlds.imaging.render import CameraView, Lighting, Optics, PlacedPart, render

CAT = catalog()
# Ten times the targets (0.03 mm, 0.05 deg) and still far below what a pick needs.
POS_MARGIN_MM = 0.3
ANGLE_MARGIN_DEG = 0.5


def scale_plane(view: CameraView) -> ImagePlane:
    return ImagePlane.from_scale(view.mm_per_px)


@pytest.mark.parametrize("lighting", [BRIGHT_ON_DARK, DARK_ON_BRIGHT], ids=["bright_on_dark", "dark_on_bright"])
@pytest.mark.parametrize("yaw", [0.0, 63.0, -140.0])
def test_every_part_in_the_image_is_found_named_and_placed(lighting: Lighting, yaw: float) -> None:
    scene = [(CAT["bracket"].nominal, -100.0, -30.0, 15.0), (CAT["l_part"].nominal, 0.0, 20.0, 200.0),
             (CAT["disc"].nominal, 105.0, -10.0, 33.0), (CAT["plate"].nominal, -100.0, 50.0, -80.0)]
    image, view, placed = flange_frame(scene, yaw_deg=yaw, lighting=lighting)
    found = locate(image, CAT, scale_plane(view)).parts
    assert sorted(p.part or "" for p in found) == sorted(p.part.name or "" for p in placed)
    for truth in placed:
        x, y = image_mm(view, truth)
        got = min(found, key=lambda p: math.hypot(p.x_mm - x, p.y_mm - y))
        assert got.part == truth.part.name
        assert math.hypot(got.x_mm - x, got.y_mm - y) < POS_MARGIN_MM
        order = truth.part.symmetry_order()
        assert angle_error(got.angle_deg, image_angle_deg(view, truth), order) < ANGLE_MARGIN_DEG
        assert 0.8 < got.score <= 1.0


@pytest.mark.parametrize("name", ["bracket", "plate", "l_part"])
def test_the_angle_is_unambiguous_over_the_full_turn(name: str) -> None:
    # Half a turn apart: the principal axis alone is the same, the part is not.
    results = []
    for angle in (40.0, 220.0):
        image, view, placed = flange_frame([(CAT[name].nominal, 0.0, 0.0, angle)], yaw_deg=0.0)
        (found,) = locate(image, CAT, scale_plane(view)).parts
        assert angle_error(found.angle_deg, image_angle_deg(view, placed[0]), 1) < ANGLE_MARGIN_DEG
        results.append(found.angle_deg)
    assert angle_error(results[0], results[1], 1) == pytest.approx(180.0, abs=ANGLE_MARGIN_DEG)


def test_a_symmetric_part_reports_its_angle_modulo_its_symmetry() -> None:
    image, view, placed = flange_frame([(CAT["disc"].nominal, 0.0, 0.0, 70.0)], yaw_deg=0.0)
    (found,) = locate(image, CAT, scale_plane(view)).parts
    assert -45.0 <= found.angle_deg < 45.0
    assert angle_error(found.angle_deg, image_angle_deg(view, placed[0]), 4) < ANGLE_MARGIN_DEG


def test_a_homography_gives_table_coordinates() -> None:
    scene = [(CAT["bracket"].nominal, -60.0, 0.0, 100.0), (CAT["l_part"].nominal, 70.0, 10.0, -35.0)]
    image, view, placed = flange_frame(scene, yaw_deg=-25.0)
    found = locate(image, CAT, ImagePlane.from_homography(view.table_from_px)).parts
    assert len(found) == 2
    for truth in placed:
        x, y = truth.centroid_mm()
        got = min(found, key=lambda p: math.hypot(p.x_mm - x, p.y_mm - y))
        assert got.part == truth.part.name
        assert math.hypot(got.x_mm - x, got.y_mm - y) < POS_MARGIN_MM
        assert angle_error(got.angle_deg, math.degrees(truth.axis_angle()), 1) < ANGLE_MARGIN_DEG


def test_unknown_parts_are_reported_without_a_name() -> None:
    odd = PartGeometry.unknown([[0, 0], [50, 0], [50, 20], [35, 20], [35, 45], [15, 45], [15, 20], [0, 20]])
    image, view, _ = flange_frame([(odd, -50.0, 0.0, 10.0), (CAT["bracket"].nominal, 60.0, 0.0, 0.0)])
    names = sorted(p.part or "-" for p in locate(image, CAT, scale_plane(view)).parts)
    assert names == ["-", "bracket"]
    unknown = next(p for p in locate(image, CAT, scale_plane(view)).parts if p.part is None)
    assert unknown.score == 0.0


def test_parts_cut_by_the_image_edge_and_dirt_are_left_out() -> None:
    view = CameraView.flange(0.0, 0.0, 0.0, 251.3)
    half_w = view.width_px * view.mm_per_px / 2
    parts = [PlacedPart.centred(CAT["bracket"].nominal, -half_w + 5.0, 0.0, 0.0),       # cut by the edge
             PlacedPart.centred(CAT["disc"].nominal, 40.0, 0.0, 0.0),
             PlacedPart.centred(PartGeometry.unknown([[0, 0], [3, 0], [3, 3], [0, 3]]), 110.0, 40.0, 0.0)]
    image = render(view, parts, Lighting.room(), Optics(), np.random.default_rng(3))
    found = locate(image, CAT, scale_plane(view)).parts
    assert [p.part for p in found] == ["disc"]


def test_json_has_exactly_the_documented_shape() -> None:
    image, view, _ = flange_frame([(CAT["plate"].nominal, 0.0, 0.0, 5.0)])
    doc = locate(image, CAT, scale_plane(view)).to_json()
    assert list(doc) == ["parts"]
    assert [list(p) for p in doc["parts"]] == [["part", "x_mm", "y_mm", "angle_deg", "score"]]


def test_an_empty_image_has_no_parts() -> None:
    view = CameraView.flange(0.0, 0.0, 0.0, 251.3)
    image = render(view, [], Lighting.room(), Optics(), np.random.default_rng(0))
    assert locate(image, CAT, scale_plane(view)).parts == ()
