"""The part vision on the second image model (worlds/imaging/camera_model, issue 19): rounded corners,
defocus, cos^4 vignetting, woven tables, Poisson noise. Margins as in the own-model tests."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from vision_scenes import (
    BRIGHT_ON_DARK,
    DARK_ON_BRIGHT,
    RENDERERS,
    angle_error,
    catalog,
    fixed_plane,
    flange_frame,
    image_angle_deg,
    image_mm,
    measure_frame,
)

from algo import polygon
from algo.vision import flipped
from algo.vision import measure as vm
from algo.vision.locate import locate
from algo.vision.plane import ImagePlane
from algo.vision.segment import flatten_background
from catalog.parts import Catalog, HoleSpec, PartGeometry
from worlds.imaging.camera_model.outline import rounded
from worlds.imaging.camera_model.parts_image import coverage
from worlds.imaging.render import CameraView, Lighting, Optics

CAT = catalog()
DIM_MARGIN_MM = 0.02            # four times the 0.005 mm target
HOLE_MARGIN_MM = 0.02


def test_coverage_sums_to_the_polygon_area_and_cuts_holes() -> None:
    view = CameraView.fixed()
    rng = np.random.default_rng(5)
    outline = rounded(rng.uniform(-1, 1, 2) + polygon.rotate(np.array(CAT["plate"].outline), 0.7) * 8.0 + (500, 100),
                      4.0)
    hole = polygon.circle_polygon((560.0, 300.0), 60.0, 360)
    x0, y0, cov = coverage(view.size, [(outline, False), (hole, True)], 3)
    exact = abs(polygon.signed_area(outline)) - abs(polygon.signed_area(hole))
    assert cov.sum() == pytest.approx(exact, rel=2e-5)
    assert cov.min() >= 0.0 and cov.max() <= 1.0
    # The hole's middle is empty, the material next to it full.
    assert cov[300 - y0, 560 - x0] == 0.0


def test_rounded_corners_keep_the_edges_and_cut_the_corners() -> None:
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    r = rounded(square, 1.0)
    assert abs(polygon.signed_area(r)) == pytest.approx(100.0 - (4.0 - math.pi) * 1.0, abs=0.01)
    assert polygon.boundary_distance(square, r).max() < 1e-9 + 1.0 * (math.sqrt(2.0) - 1.0) + 1e-6


@pytest.mark.parametrize("lighting", [DARK_ON_BRIGHT, BRIGHT_ON_DARK], ids=["backlight", "front_lit"])
@pytest.mark.parametrize("name", ["bracket", "plate", "disc", "l_part", "l_unequal"])
def test_every_catalog_part_is_identified_and_measured(name: str, lighting: Lighting) -> None:
    spec = CAT[name]
    for k, angle in enumerate((17.0, 151.0, 263.0)):
        image, _, _ = measure_frame(spec.nominal, angle, lighting=lighting, seed=k, model="independent")
        m = vm.measure(image, CAT, fixed_plane())
        assert m.part == name, (angle, m.reasons, m.close)
        assert m.accepted, (angle, m.reasons)
        assert m.width_mm == pytest.approx(spec.width_mm, abs=DIM_MARGIN_MM)
        assert m.height_mm == pytest.approx(spec.height_mm, abs=DIM_MARGIN_MM)
        for hole in m.holes:
            assert hole.drawn is not None
            assert hole.diameter_mm == pytest.approx(spec.holes[hole.drawn].diameter_mm, abs=HOLE_MARGIN_MM)
        assert m.close[0][0] == name


@pytest.mark.parametrize("name", ["plate", "l_unequal"])
def test_an_asymmetric_part_upside_down_is_flipped_not_unknown(name: str) -> None:
    spec = CAT[name]
    upside_down = flipped.mirrored(spec).nominal
    for model in ("own", "independent"):
        image, _, _ = measure_frame(upside_down, 40.0, model=model)
        m = vm.measure(image, CAT, fixed_plane())
        assert m.part == name
        assert m.reasons == (vm.FLIPPED,)
        assert not m.accepted


def test_a_symmetric_part_upside_down_is_the_part() -> None:
    assert not flipped.is_chiral(CAT["l_part"]) and not flipped.is_chiral(CAT["bracket"])
    assert flipped.is_chiral(CAT["l_unequal"]) and flipped.is_chiral(CAT["plate"])
    image, _, _ = measure_frame(flipped.mirrored(CAT["l_part"]).nominal, 40.0, model="independent")
    m = vm.measure(image, CAT, fixed_plane())
    assert m.part == "l_part" and m.accepted


def test_an_unknown_shape_says_what_it_came_close_to() -> None:
    # The bracket with one corner broken off: close to the bracket, but outside its shape tolerance.
    broken = PartGeometry.unknown([[0, 0], [60, 0], [60, 34], [54, 34], [54, 40], [0, 40]],
                                  CAT["bracket"].holes)
    image, _, _ = measure_frame(broken, 25.0, model="independent")
    m = vm.measure(image, Catalog([replace(CAT["bracket"], shape_tolerance_mm=1.0), CAT["plate"]]), fixed_plane())
    assert m.reasons == (vm.UNKNOWN_SHAPE,)
    assert m.close and m.close[0][0] == "bracket" and m.close[0][1] > 1.0
    assert m.to_json()["close"][0]["part"] == "bracket"


def test_the_l_shaped_part_of_the_issue_is_named_front_lit_and_backlit_in_a_corner() -> None:
    spec = CAT["l_unequal"]
    for lighting in (DARK_ON_BRIGHT, BRIGHT_ON_DARK):
        dim = replace(lighting, vignetting=0.16, gradient=(0.17, -0.12))
        image, _, _ = measure_frame(spec.nominal, 71.0, lighting=dim, at_mm=(-17.0, 2.0), model="independent")
        m = vm.measure(image, CAT, fixed_plane())
        assert m.part == "l_unequal" and m.accepted, (m.reasons, m.close)


@pytest.mark.parametrize("model", ["own", "independent"])
def test_a_tab_in_the_dim_corner_of_a_woven_table_is_found_and_placed(model: str) -> None:
    cat = Catalog([*CAT.specs(), replace(CAT["bracket"], name="tab", outline_mm=((0, 0), (34, 0), (34, 22), (0, 22)),
                                          holes=(HoleSpec(10, 11, 6),))])
    tab = cat["tab"].nominal
    # Vignetting of 16 % and a 17 % gradient, darkest where the tab lies (the image's far corner), and
    # a grey part: in that corner it is barely brighter than the table in the bright one. A single
    # threshold cut the tab's edge there by up to half a millimetre before the background was
    # flattened out.
    dim = Lighting(background=50.0, part=80.0, gradient=(-0.17, -0.1), vignetting=0.16)
    errors = []
    for seed, yaw in enumerate((10.0, 95.0, -60.0, 170.0)):
        image, view, placed = flange_frame([(tab, 130.0, 65.0, 23.0 + yaw), (CAT["l_unequal"].nominal, -60, -20, 40)],
                                           yaw_deg=yaw, lighting=dim, seed=seed, model=model)
        found = locate(image, cat, ImagePlane.from_scale(view.mm_per_px)).parts
        assert sorted(p.part or "" for p in found) == ["l_unequal", "tab"]
        x, y = image_mm(view, placed[0])
        got = min(found, key=lambda p: math.hypot(p.x_mm - x, p.y_mm - y))
        assert got.part == "tab"
        errors.append(math.hypot(got.x_mm - x, got.y_mm - y))
        assert angle_error(got.angle_deg, image_angle_deg(view, placed[0]), 2) < 0.5
    assert max(errors) < 0.15


def test_flattening_takes_the_shading_out_of_an_empty_field() -> None:
    view = CameraView.flange(0.0, 0.0, 0.0, 251.3)
    image = RENDERERS["independent"](view, [], Lighting(60.0, 150.0, (0.17, -0.12), 0.16), Optics(1.0, 1.0, 0.0),
                                     np.random.default_rng(2))
    flat = flatten_background(image)
    tiles = [float(t.mean()) for t in (flat[:80, :80], flat[:80, -80:], flat[-80:, :80], flat[-80:, -80:],
                                       flat[320:400, 600:680])]
    raw = [float(t.mean()) for t in (image[:80, :80], image[:80, -80:], image[-80:, :80], image[-80:, -80:])]
    assert max(raw) - min(raw) > 8.0                  # the shading is there
    assert max(tiles) - min(tiles) < 2.0              # and gone
