"""A circuit board's top face drawn by the second image model: solder mask, pads, silkscreen, vias.

Drawn once per seed in the board's own frame (mm, x right, y up, origin at the lower-left corner)
at `TEXEL_MM` per texel, with a material map next to the colours so the laser knows what a spot
falls on. The layout is random (not the demo board of the PCB world): rows of chip pads, SOIC and
QFP land patterns, traces, vias, silkscreen outlines and text, a label box, exposed copper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from worlds.imaging.camera_model.textures import smooth_noise

TEXEL_MM = 0.05
# Material index -> (name, BGR in plain light, reflectance at 650 nm, share scattered under the
# surface, spread of that halo in mm). Solder mask is a translucent layer over glass weave.
MATERIALS = (
    ("mask", (52, 112, 38), 0.28, 0.5, 1.0),
    ("pad", (178, 186, 192), 0.75, 0.03, 0.2),
    ("silkscreen", (222, 228, 226), 0.85, 0.3, 0.5),
    ("via", (120, 130, 140), 0.5, 0.05, 0.2),
)
MASK, PAD, SILK, VIA = range(4)


@dataclass(frozen=True, eq=False)
class BoardArt:
    """Colour (BGR float32, 0..255 in plain light) and material map of one board face."""

    width_mm: float
    height_mm: float
    colour: np.ndarray
    material: np.ndarray

    def texel(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        """Texel coordinates (col, row; centres at integers) of a board point."""
        return (x_mm / TEXEL_MM - 0.5, (self.height_mm - y_mm) / TEXEL_MM - 0.5)

    def board_from_texel(self) -> np.ndarray:
        """3x3: board mm (homogeneous) of texel (col, row, 1)."""
        return np.array([[TEXEL_MM, 0.0, 0.5 * TEXEL_MM], [0.0, -TEXEL_MM, self.height_mm - 0.5 * TEXEL_MM],
                         [0.0, 0.0, 1.0]])

    def material_at(self, x_mm: float, y_mm: float) -> int:
        c, r = self.texel(x_mm, y_mm)
        ci = int(np.clip(round(c), 0, self.material.shape[1] - 1))
        ri = int(np.clip(round(r), 0, self.material.shape[0] - 1))
        return int(self.material[ri, ci])


def draw_board(width_mm: float, height_mm: float, rng: np.random.Generator, *, plain: bool = False) -> BoardArt:
    """A random board face; `plain` = solder mask only (a calibration panel)."""
    w, h = round(width_mm / TEXEL_MM), round(height_mm / TEXEL_MM)
    mat = np.full((h, w), MASK, np.uint8)
    if not plain:
        _layout(mat, rng)
    lut = np.array([m[1] for m in MATERIALS], np.float32)
    colour = lut[mat]
    # The mask's shade: the glass weave under it and the coating's unevenness.
    weave = smooth_noise((h, w), 3.0, rng) * 0.05 + smooth_noise((h, w), 60.0, rng) * 0.06
    colour *= (1.0 + weave)[:, :, None]
    metal = mat == PAD
    colour[metal] *= (1.0 + 0.08 * smooth_noise((h, w), 2.0, rng)[metal])[:, None]
    return BoardArt(width_mm, height_mm, np.clip(colour, 0, 255).astype(np.float32), mat)


def _mm(v: float) -> int:
    return round(v / TEXEL_MM)


def _box(mat: np.ndarray, cx: float, cy: float, w: float, h: float, value: int, angle: float = 0.0,
         thickness: int = -1) -> None:
    rect = ((_mm(cx), mat.shape[0] - _mm(cy)), (_mm(w), _mm(h)), math.degrees(angle))
    pts = cv2.boxPoints(rect).astype(np.int32)
    if thickness < 0:
        cv2.fillConvexPoly(mat, pts, value)
    else:
        cv2.polylines(mat, [pts], True, value, thickness)


def _layout(mat: np.ndarray, rng: np.random.Generator) -> None:
    h, w = mat.shape
    wmm, hmm = w * TEXEL_MM, h * TEXEL_MM
    silk_line = max(1, _mm(0.15))
    # Traces under the mask do not change the material; vias do.
    for _ in range(60):
        x, y = rng.uniform(0, wmm), rng.uniform(0, hmm)
        cv2.circle(mat, (_mm(x), h - _mm(y)), _mm(rng.uniform(0.3, 0.5)), VIA, -1)
    # Chip components: two pads, a silkscreen outline around them.
    for _ in range(45):
        cx, cy = rng.uniform(5, wmm - 5), rng.uniform(5, hmm - 5)
        size = rng.choice([1.0, 1.6, 2.0, 3.2])
        ang = rng.choice([0.0, math.pi / 2])
        c, s = math.cos(ang), math.sin(ang)
        for side in (-1, 1):
            _box(mat, cx + side * 0.45 * size * c, cy + side * 0.45 * size * s, 0.5 * size, 0.55 * size, PAD, ang)
        _box(mat, cx, cy, 1.6 * size, 0.9 * size, SILK, ang, silk_line)
    # IC land patterns: rows of narrow pads.
    for _ in range(6):
        cx, cy = rng.uniform(12, wmm - 12), rng.uniform(12, hmm - 12)
        n, pitch = int(rng.integers(4, 10)), 1.27 if rng.random() < 0.5 else 0.8
        for i in range(n):
            x = cx + (i - (n - 1) / 2) * pitch
            for side in (-1, 1):
                _box(mat, x, cy + side * 3.2, 0.55 * pitch, 1.6, PAD)
        _box(mat, cx, cy, n * pitch + 1.0, 4.0, SILK, 0.0, silk_line)
    # Reference designators and a label box.
    for _ in range(25):
        x, y = rng.uniform(3, wmm - 10), rng.uniform(3, hmm - 3)
        text = f"{rng.choice(['R', 'C', 'U', 'D', 'Q'])}{int(rng.integers(1, 99))}"
        cv2.putText(mat, text, (_mm(x), h - _mm(y)), cv2.FONT_HERSHEY_SIMPLEX, 0.9 / 20 / TEXEL_MM, SILK,
                    max(1, _mm(0.18)), cv2.LINE_8)
    _box(mat, rng.uniform(20, wmm - 20), rng.uniform(10, hmm - 10), 18.0, 7.0, SILK)
    _box(mat, rng.uniform(15, wmm - 15), rng.uniform(10, hmm - 10), 10.0, 8.0, PAD)
