"""Rendered scenes with known truth for the part-vision tests (helpers, not tests)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from algo.vision.plane import ImagePlane
from catalog.parts import Catalog, PartGeometry
from worlds.imaging.camera_model import parts_image
from worlds.imaging.render import FLANGE_WORKING_HEIGHT_MM, CameraView, Lighting, Optics, PlacedPart, render

RENDERERS = {"own": render, "independent": parts_image.render}

CATALOG_TEXT = """
[parts.bracket]
outline_mm = [[0, 0], [60, 0], [60, 40], [0, 40]]
holes = [{ x_mm = 15, y_mm = 20, diameter_mm = 10 }, { x_mm = 45, y_mm = 20, diameter_mm = 6 }]
tolerance_mm = 0.5
hole_tolerance_mm = 0.3

[parts.plate]
outline_mm = [[0, 0], [63, 0], [63, 22], [45, 40], [0, 40]]
holes = [
    { x_mm = 10, y_mm = 10, diameter_mm = 8 },
    { x_mm = 53, y_mm = 10, diameter_mm = 8 },
    { x_mm = 10, y_mm = 30, diameter_mm = 6 },
    { x_mm = 32, y_mm = 20, diameter_mm = 12 },
]
tolerance_mm = 0.5
hole_tolerance_mm = 0.3

[parts.disc]
circle_diameter_mm = 80
holes = [
    { x_mm = 25, y_mm = 0, diameter_mm = 10 },
    { x_mm = 0, y_mm = 25, diameter_mm = 10 },
    { x_mm = -25, y_mm = 0, diameter_mm = 10 },
    { x_mm = 0, y_mm = -25, diameter_mm = 10 },
]
tolerance_mm = 0.5
hole_tolerance_mm = 0.3

[parts.l_part]
outline_mm = [[0, 0], [60, 0], [60, 25], [25, 25], [25, 60], [0, 60]]
holes = [
    { x_mm = 12, y_mm = 12, diameter_mm = 8 },
    { x_mm = 48, y_mm = 12, diameter_mm = 6 },
    { x_mm = 12, y_mm = 48, diameter_mm = 6 },
]
tolerance_mm = 0.5
hole_tolerance_mm = 0.3

[parts.l_unequal]
# Issue 19: unequal arms, so its principal axes lie far from its edges and corners set its extents.
outline_mm = [[0, 0], [20, 0], [20, 30], [70, 30], [70, 50], [0, 50]]
holes = [{ x_mm = 44.964, y_mm = 39.984, diameter_mm = 8 }, { x_mm = 10.036, y_mm = 25.016, diameter_mm = 8 }]
tolerance_mm = 0.6
hole_tolerance_mm = 0.3
"""

DARK_ON_BRIGHT = Lighting(background=220.0, part=30.0, gradient=(0.12, -0.08), vignetting=0.1)
BRIGHT_ON_DARK = Lighting(background=50.0, part=190.0, gradient=(-0.1, 0.12), vignetting=0.12)


def catalog() -> Catalog:
    return Catalog.from_text(CATALOG_TEXT, "test_parts.toml")


def measure_frame(part: PartGeometry, angle_deg: float, *, lighting: Lighting = DARK_ON_BRIGHT,
                  blur: float = 1.2, seed: int = 0, at_mm: tuple[float, float] = (1.3, -0.7),
                  model: str = "own") -> tuple[np.ndarray, CameraView, PlacedPart]:
    """The fixed camera's frame (1292 x 964, 0.1 mm/px) of one part with its centroid at `at_mm`."""
    view = CameraView.fixed()
    placed = PlacedPart.centred(part, at_mm[0], at_mm[1], math.radians(angle_deg))
    image = RENDERERS[model](view, [placed], lighting,
                             Optics(blur_sigma_px=blur, read_noise_dn=2.0, shot_noise_gain=0.04),
                             np.random.default_rng(seed))
    return image, view, placed


def fixed_plane() -> ImagePlane:
    return ImagePlane.from_scale(CameraView.fixed().mm_per_px)


def flange_frame(parts: Sequence[tuple[PartGeometry, float, float, float]], *, yaw_deg: float = 20.0,
                 lighting: Lighting = BRIGHT_ON_DARK, seed: int = 0, model: str = "own"
                 ) -> tuple[np.ndarray, CameraView, list[PlacedPart]]:
    """A flange-camera frame (1280 x 720, ~0.25 mm/px) of parts at (dx, dy) mm from the view centre
    along the image axes (x right, y down), turned by angle (deg, table frame)."""
    view = CameraView.flange(350.0, -40.0, math.radians(yaw_deg), FLANGE_WORKING_HEIGHT_MM)
    centre = np.array([(view.width_px - 1) / 2.0, (view.height_px - 1) / 2.0])
    placed = []
    for part, dx, dy, angle in parts:
        xy = view.to_table((centre + np.array([dx, dy]) / view.mm_per_px)[None, :])[0]
        placed.append(PlacedPart.centred(part, float(xy[0]), float(xy[1]), math.radians(angle)))
    image = RENDERERS[model](view, placed, lighting, Optics(blur_sigma_px=1.0, read_noise_dn=2.0, shot_noise_gain=0.04),
                             np.random.default_rng(seed))
    return image, view, placed


def image_mm(view: CameraView, placed: PlacedPart) -> tuple[float, float]:
    """Where a part's centroid is in image mm (from the top-left corner, x right, y down)."""
    px = view.to_px(np.array([placed.centroid_mm()]))[0]
    return (float((px[0] + 0.5) * view.mm_per_px), float((px[1] + 0.5) * view.mm_per_px))


def image_angle_deg(view: CameraView, placed: PlacedPart) -> float:
    return math.degrees(view.angle_to_image(placed.axis_angle()))


def angle_error(measured: float, truth: float, symmetry_order: int) -> float:
    period = 360.0 / symmetry_order if symmetry_order else 360.0
    return abs((measured - truth + 0.5 * period) % period - 0.5 * period)
