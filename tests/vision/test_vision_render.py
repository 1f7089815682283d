"""The camera simulator's physics and its table <-> image mapping."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from vision_scenes import catalog

from algo import polygon
from worlds.imaging.render import FLANGE_FOCAL_PX, CameraView, Lighting, Optics, PlacedPart, coverage, render

CAT = catalog()


def _supersampled(view: CameraView, placed: PlacedPart, x0: int, y0: int, shape: tuple[int, int],
                  factor: int = 16) -> np.ndarray:
    """Reference coverage: a fine raster of pixel-centre tests averaged per pixel."""
    loops = [view.to_px(loop) for loop in placed.loops_mm()]
    fine = np.zeros((shape[0] * factor, shape[1] * factor), np.uint8)

    def fixed(loop: np.ndarray) -> np.ndarray:
        return np.round(((loop - (x0 - 0.5, y0 - 0.5)) * factor - 0.5) * 256).astype(np.int32)

    cv2.fillPoly(fine, [fixed(loops[0])], 1, shift=8)
    cv2.fillPoly(fine, [fixed(lp) for lp in loops[1:]], 0, shift=8)
    return np.asarray(fine.reshape(shape[0], factor, shape[1], factor).mean(axis=(1, 3)))


@settings(max_examples=25, deadline=None)
@given(name=st.sampled_from(sorted(CAT)), angle=st.floats(0.0, 2 * math.pi),
       dx=st.floats(-5.0, 5.0), dy=st.floats(-5.0, 5.0))
def test_coverage_is_the_exact_area_of_material(name: str, angle: float, dx: float, dy: float) -> None:
    view = CameraView.fixed(mm_per_px=0.25)
    part = CAT[name].nominal
    placed = PlacedPart.centred(part, dx, dy, angle)
    _, _, cov = coverage(view, [placed])
    material = part.outline_moments().area - sum(math.pi * (h.diameter_mm / 2) ** 2 for h in part.holes)
    assert float(cov.sum(dtype=np.float64)) * 0.25**2 == pytest.approx(material, rel=2e-5)
    assert cov.min() >= 0.0 and cov.max() <= 1.0


def test_coverage_agrees_pixel_by_pixel_with_a_fine_raster() -> None:
    view = CameraView.fixed(mm_per_px=0.5)
    placed = PlacedPart.centred(CAT["l_part"].nominal, 0.3, -0.2, 0.61)
    x0, y0, cov = coverage(view, [placed])
    ref = _supersampled(view, placed, x0, y0, cov.shape, factor=32)
    # The reference is off by up to about two sample rows (1/32 each) where an edge runs along them.
    assert np.abs(ref - cov).max() < 0.08
    assert np.abs(ref - cov).mean() < 0.001
    assert abs(float(ref.sum()) - float(cov.sum())) < 1e-3 * float(cov.sum())


def test_the_same_seed_gives_the_same_frame_and_another_seed_another() -> None:
    view = CameraView.fixed()
    placed = [PlacedPart.centred(CAT["bracket"].nominal, 0, 0, 0.3)]
    a = render(view, placed, Lighting.backlight(), Optics(), np.random.default_rng(7))
    b = render(view, placed, Lighting.backlight(), Optics(), np.random.default_rng(7))
    c = render(view, placed, Lighting.backlight(), Optics(), np.random.default_rng(8))
    assert a.dtype == np.uint8 and a.shape == (964, 1292)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_polarity_noise_and_shading_are_what_was_asked() -> None:
    view = CameraView.fixed()
    placed = [PlacedPart.centred(CAT["disc"].nominal, 0, 0, 0.0)]
    flat = Lighting(background=200.0, part=40.0)
    img = render(view, placed, flat, Optics(read_noise_dn=2.0, shot_noise_gain=0.0), np.random.default_rng(1))
    centre = img[482 - 10:482 + 10, 646 + 120:646 + 140].astype(float)     # material inside the holes
    corner = img[:40, :40].astype(float)
    assert abs(centre.mean() - 40.0) < 1.0 and abs(corner.mean() - 200.0) < 1.0
    assert 1.6 < corner.std() < 2.4
    shaded = Lighting(background=200.0, part=40.0, gradient=(0.2, 0.0))
    img2 = render(view, placed, shaded, Optics(read_noise_dn=0.5, shot_noise_gain=0.0), np.random.default_rng(1))
    left, right = img2[:, :30].mean(), img2[:, -30:].mean()
    assert right - left == pytest.approx(200.0 * 0.2 * (1262 / 1292), rel=0.05)


def test_fixed_view_maps_table_mm_to_pixels_exactly() -> None:
    view = CameraView.fixed(center_mm=(10.0, 5.0), mm_per_px=0.1)
    centre_px = view.to_px(np.array([[10.0, 5.0]]))[0]
    assert centre_px == pytest.approx([645.5, 481.5])
    # A camera looking down sees the table mirrored: table +y is image up.
    step = view.to_px(np.array([[11.0, 6.0]]))[0] - centre_px
    assert step == pytest.approx([10.0, -10.0])
    pts = np.random.default_rng(0).uniform(-50, 50, (20, 2))
    assert view.to_table(view.to_px(pts)) == pytest.approx(pts)
    assert view.angle_to_image(math.radians(30)) == pytest.approx(math.radians(-30))


def test_flange_view_follows_the_tool() -> None:
    height = 251.3
    view = CameraView.flange(400.0, -50.0, math.radians(90.0), height)
    assert view.mm_per_px == pytest.approx(height / FLANGE_FOCAL_PX)
    centre = np.array([[(view.width_px - 1) / 2, (view.height_px - 1) / 2]])
    assert view.to_table(centre)[0] == pytest.approx([400.0, -50.0])
    # Image +x points along the tool's yaw (here table +y).
    right = view.to_table(centre + np.array([[100.0, 0.0]]))[0] - np.array([400.0, -50.0])
    assert right == pytest.approx([0.0, 100.0 * view.mm_per_px], abs=1e-9)
    higher = CameraView.flange(400.0, -50.0, 0.0, 2 * height)
    assert higher.mm_per_px == pytest.approx(2 * view.mm_per_px)
    with pytest.raises(ValueError):
        CameraView.flange(0, 0, 0, -1.0)


def test_several_parts_render_into_one_frame() -> None:
    view = CameraView.flange(0.0, 0.0, 0.0, 251.3)
    parts = [PlacedPart.centred(CAT["bracket"].nominal, -100, 0, 0.0),
             PlacedPart.centred(CAT["disc"].nominal, 60, 0, 0.0)]
    _, _, cov = coverage(view, parts)
    material = sum(p.part.outline_moments().area - sum(math.pi * (h.diameter_mm / 2) ** 2 for h in p.part.holes)
                   for p in parts)
    assert float(cov.sum(dtype=np.float64)) * view.mm_per_px**2 == pytest.approx(material, rel=1e-4)
    c = polygon.moments(parts[0].loops_mm()[0])
    assert (c.cx, c.cy) == pytest.approx(parts[0].centroid_mm())
