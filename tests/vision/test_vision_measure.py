"""Measuring parts over the backlight: dimensions, verdicts and reason codes on rendered frames."""

from __future__ import annotations

import math

import numpy as np
import pytest
from vision_scenes import BRIGHT_ON_DARK, DARK_ON_BRIGHT, catalog, fixed_plane, image_angle_deg, measure_frame

from algo.vision import measure as vm
from algo.vision.plane import ImagePlane
from catalog.parts import HoleSpec, PartGeometry
from worlds.imaging.render import CameraView, Lighting, Optics, PlacedPart, render

CAT = catalog()
PLANE = fixed_plane()
# Far inside the tolerances (0.5 mm overall, 0.3 mm holes) and far outside what sub-pixel work
# reaches on these frames (about 0.001-0.005 mm): a failure here is a real error, not noise.
DIM_MARGIN = 0.03


def run(part: PartGeometry, angle: float, **kw: object) -> vm.Measurement:
    image, _, _ = measure_frame(part, angle, **kw)  # type: ignore[arg-type]
    return vm.measure(image, CAT, PLANE)


@pytest.mark.parametrize("name", ["bracket", "plate", "disc", "l_part"])
@pytest.mark.parametrize("angle", [0.0, 37.0, 90.0, 181.5, 299.0])
def test_a_good_part_is_accepted_at_any_rotation(name: str, angle: float) -> None:
    spec = CAT[name]
    m = run(spec.nominal, angle, seed=int(angle))
    assert m.part == name
    assert m.verdict == "accept" and m.reasons == ()
    assert m.width_mm == pytest.approx(spec.width_mm, abs=DIM_MARGIN)
    assert m.height_mm == pytest.approx(spec.height_mm, abs=DIM_MARGIN)
    assert len(m.holes) == len(spec.holes)
    for hole in m.holes:
        assert hole.drawn is not None
        assert hole.diameter_mm == pytest.approx(spec.holes[hole.drawn].diameter_mm, abs=DIM_MARGIN)


@pytest.mark.parametrize("lighting", [DARK_ON_BRIGHT, BRIGHT_ON_DARK], ids=["dark_on_bright", "bright_on_dark"])
def test_both_polarities_measure_the_same_without_a_flag(lighting: Lighting) -> None:
    spec = CAT["plate"]
    m = run(spec.nominal, 23.0, lighting=lighting)
    assert m.part == "plate" and m.accepted
    assert m.width_mm == pytest.approx(spec.width_mm, abs=DIM_MARGIN)


def test_hole_positions_come_back_in_the_part_frame() -> None:
    spec = CAT["bracket"]
    m = run(spec.nominal, 128.0)
    got = sorted((round(h.x_mm, 1), round(h.y_mm, 1), round(h.diameter_mm, 1)) for h in m.holes)
    assert got == sorted((h.x_mm, h.y_mm, h.diameter_mm) for h in spec.holes)


def test_centre_and_angle_are_where_the_part_lies_over_the_full_turn() -> None:
    spec = CAT["bracket"]                      # one big and one small hole: no symmetry
    for angle in (10.0, 190.0):
        image, view, placed = measure_frame(spec.nominal, angle)
        m = vm.measure(image, CAT, PLANE)
        truth_px = view.to_px(np.array([placed.centroid_mm()]))[0]
        assert m.center_px is not None and m.angle_deg is not None
        assert math.dist(m.center_px, truth_px) < 0.2
        err = (m.angle_deg - image_angle_deg(view, placed) + 180.0) % 360.0 - 180.0
        assert abs(err) < 0.1


def _resized(name: str, dw: float, dh: float) -> PartGeometry:
    spec = CAT[name]
    return spec.nominal.resized(spec.width_mm + dw, spec.height_mm + dh)


@pytest.mark.parametrize(("part", "reasons"), [
    (_resized("bracket", 1.0, 0.0), (vm.WIDTH_OUT,)),
    (_resized("plate", 0.0, -0.8), (vm.HEIGHT_OUT,)),
    (_resized("l_part", -0.7, 0.7), (vm.WIDTH_OUT, vm.HEIGHT_OUT)),
    (CAT["disc"].nominal.resized(81.0, 81.0), (vm.WIDTH_OUT, vm.HEIGHT_OUT)),
    (CAT["bracket"].nominal.with_hole_diameter(1, 6.6), (vm.HOLE_DIAMETER_OUT,)),
    (CAT["disc"].nominal.with_hole_diameter(2, 9.5), (vm.HOLE_DIAMETER_OUT,)),
    (CAT["plate"].nominal.without_hole(2), (vm.HOLE_MISSING,)),
    (CAT["l_part"].nominal.with_extra_hole(HoleSpec(12.0, 30.0, 4.0)), (vm.HOLE_EXTRA,)),
    (CAT["bracket"].nominal.without_hole(0).with_extra_hole(HoleSpec(15.0, 20.0, 6.0)),
     (vm.HOLE_DIAMETER_OUT,)),
    (PartGeometry.unknown([[0, 0], [60, 0], [60, 34], [54, 34], [54, 40], [0, 40]], CAT["bracket"].holes),
     (vm.UNKNOWN_SHAPE,)),
    (PartGeometry.unknown([[0, 0], [60, 0], [30, 50]]), (vm.UNKNOWN_SHAPE,)),
], ids=["width", "height", "both", "disc_diameter", "hole_d", "disc_hole_d", "missing", "extra",
        "swapped_hole", "chipped_corner", "triangle"])
def test_each_defect_gives_its_reason_code(part: PartGeometry, reasons: tuple[str, ...]) -> None:
    m = run(part, 61.0)
    assert m.verdict == "reject"
    assert m.reasons == reasons
    if vm.UNKNOWN_SHAPE in reasons:
        assert m.part is None
    else:
        assert m.part == part.name


@pytest.mark.parametrize(("dw", "accept"), [(0.4, True), (-0.4, True), (0.6, False), (-0.6, False)])
def test_the_verdict_turns_at_the_tolerance(dw: float, accept: bool) -> None:
    m = run(_resized("bracket", dw, 0.0), 205.0)
    assert m.part == "bracket"
    assert m.accepted is accept
    assert m.width_mm == pytest.approx(60.0 + dw, abs=DIM_MARGIN)


def test_the_l_shape_inner_corner_does_not_bias_its_extents() -> None:
    # Blur fills the L's inside corner and rounds the outer ones; the rebuilt corners do not care.
    part = _resized("l_part", 0.45, -0.45)
    m = run(part, 15.0, blur=1.6)
    assert m.part == "l_part" and m.accepted
    w, h = part.extents()
    assert m.width_mm == pytest.approx(w, abs=0.01)
    assert m.height_mm == pytest.approx(h, abs=0.01)


def test_near_identical_areas_are_told_apart_by_shape() -> None:
    # The plate's area is within 2 % of the bracket's and within 1 % of the L's.
    for name in ("plate", "bracket", "l_part"):
        assert run(CAT[name].nominal, 77.0).part == name


def test_an_empty_frame_or_a_part_cut_by_the_edge_is_no_part() -> None:
    view = CameraView.fixed()
    blank = render(view, [], Lighting.backlight(), Optics(), np.random.default_rng(0))
    assert vm.measure(blank, CAT, PLANE).reasons == (vm.NO_PART,)
    cut = PlacedPart.centred(CAT["bracket"].nominal, 60.0, 0.0, 0.0)
    image = render(view, [cut], Lighting.backlight(), Optics(), np.random.default_rng(0))
    m = vm.measure(image, CAT, PLANE)
    assert (m.part, m.verdict, m.reasons) == (None, "reject", (vm.NO_PART,))
    assert m.to_json()["width_mm"] is None and m.to_json()["holes"] == []


def test_json_has_exactly_the_documented_shape() -> None:
    doc = run(CAT["bracket"].nominal, 12.0).to_json()
    assert list(doc) == ["part", "verdict", "reasons", "width_mm", "height_mm", "holes", "center_px", "angle_deg",
                         "close"]
    assert doc["part"] == "bracket" and doc["verdict"] == "accept" and doc["reasons"] == []
    assert all(list(h) == ["x_mm", "y_mm", "diameter_mm"] for h in doc["holes"])
    assert len(doc["center_px"]) == 2 and doc["width_mm"] >= doc["height_mm"]


def test_a_homography_plane_measures_in_its_own_mm() -> None:
    # The same frame read through the camera's exact homography to the (unmirrored) table frame.
    spec = CAT["l_part"]
    image, view, _ = measure_frame(spec.nominal, 140.0)
    m = vm.measure(image, CAT, ImagePlane.from_homography(view.table_from_px))
    assert m.part == "l_part" and m.accepted
    assert m.width_mm == pytest.approx(spec.width_mm, abs=DIM_MARGIN)
    # Ten times the scale: a part ten times too big is no catalog part.
    m10 = vm.measure(image, CAT, ImagePlane.from_scale(1.0))
    assert (m10.part, m10.reasons) == (None, (vm.UNKNOWN_SHAPE,))
