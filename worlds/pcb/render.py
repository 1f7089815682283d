"""The simulated PCB's appearance: a texture of the board, drawn once, that the camera view warps.

The board is drawn in its own frame (mm, x right, y up, origin at the lower-left corner of the
outline) at `px_per_mm` texels per mm: green solder mask with a slow shade and a fine grain, traces
and vias under the mask, HASL pads, silkscreen outlines and reference designators, a solid label box,
fiducials, test pads, an exposed copper area and mounting holes; then the SMD components on top
(chip resistors and capacitors, an LED, SOT-23, SOIC and QFP packages). Next to the colour image a
material map says what each texel is, so the laser model knows what a spot falls on.

Two textures are kept: with and without component bodies, so a removed component leaves its pads
(with solder left on them) behind. A mip pyramid of each is kept for the camera view, which picks the
level whose texels are just finer than its pixels (so a bilinear warp does not alias).

Pixel convention is OpenCV's: integer texel coordinates are texel centres.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from catalog.boards import BoardComponent, BoardLayout


@dataclass(frozen=True, slots=True)
class Material:
    """What the camera and the lasers see on one kind of surface.

    `laser_reflectance` is the diffuse reflectance at 650 nm; `halo_fraction` the share of the
    laser light scattered back from under the surface (solder mask is a translucent layer over FR4
    and glows around the spot; bare metal does not), spread over `halo_mm` (1-sigma).
    """

    name: str
    bgr: tuple[int, int, int]
    laser_reflectance: float
    halo_fraction: float
    halo_mm: float


# Index = the value stored in the material map.
MATERIALS: tuple[Material, ...] = (
    Material("table", (28, 28, 30), 0.04, 0.05, 0.4),        # anti-reflective fixture cloth (paper 2.7)
    Material("mask", (58, 118, 42), 0.30, 0.45, 1.2),        # green solder mask over FR4
    Material("pad", (188, 194, 198), 0.80, 0.03, 0.3),       # HASL copper pads, exposed copper
    Material("silkscreen", (228, 232, 232), 0.85, 0.25, 0.6),
    Material("body", (32, 31, 34), 0.06, 0.08, 0.4),         # black epoxy of ICs and resistors
    Material("metal", (168, 172, 178), 0.70, 0.02, 0.3),     # terminals and leads
    Material("hole", (18, 18, 18), 0.01, 0.0, 0.3),
    Material("ceramic", (60, 78, 100), 0.25, 0.20, 0.5),     # MLCC body (brown)
    Material("lens", (60, 60, 205), 0.55, 0.40, 0.6),        # red LED lens: a red thing that is no laser
)
MATERIAL_INDEX = {m.name: i for i, m in enumerate(MATERIALS)}
_TRACE_BGR = (70, 150, 52)       # copper under mask shows lighter green
_SOLDER_BGR = (176, 180, 184)    # solder left on a pad after removal


@dataclass(frozen=True, slots=True)
class ComponentShape:
    """How a component is drawn: its package kind, body size and the parts around the body (mm)."""

    kind: str                    # chip, sot23, soic, qfp, generic
    body_x_mm: float
    body_y_mm: float
    height_mm: float
    pads: tuple[tuple[float, float, float, float], ...]    # (cx, cy, w, h) in the component frame
    leads: tuple[tuple[float, float, float, float], ...]   # metal parts outside or at the ends of the body
    body_material: str = "body"


def component_shape(c: BoardComponent) -> ComponentShape:
    """Pads, leads and body of a component from its package name and outline size.

    Land patterns follow the usual IPC-7351 proportions closely enough for a camera at 0.15 mm/px.
    """
    pkg = c.package.upper()
    sx, sy = c.size_x_mm, c.size_y_mm
    m = re.match(r"^(SOIC|SO|SOP|TSSOP)-?(\d+)", pkg)
    if m:
        n_side = max(1, int(m.group(2)) // 2)
        pitch = min(1.27, (sx - 0.4) / n_side)
        xs = [(i - (n_side - 1) / 2) * pitch for i in range(n_side)]
        lead_len = 1.05
        pads = tuple((x, s * (sy / 2 + lead_len / 2 + 0.2), 0.6 * pitch, 1.6) for s in (-1, 1) for x in xs)
        leads = tuple((x, s * (sy / 2 + lead_len / 2), 0.33 * pitch, lead_len) for s in (-1, 1) for x in xs)
        return ComponentShape("soic", sx, sy, 1.5, pads, leads)
    m = re.match(r"^(TQFP|LQFP|QFP)-?(\d+)", pkg)
    if m:
        n_side = max(1, int(m.group(2)) // 4)
        pitch = min(0.8, (min(sx, sy) - 1.0) / n_side)
        offs = [(i - (n_side - 1) / 2) * pitch for i in range(n_side)]
        lead_len = 1.0
        pads_l: list[tuple[float, float, float, float]] = []
        leads_l: list[tuple[float, float, float, float]] = []
        for o in offs:
            for s in (-1, 1):
                pads_l.append((o, s * (sy / 2 + 0.75), 0.55 * pitch, 1.5))
                pads_l.append((s * (sx / 2 + 0.75), o, 1.5, 0.55 * pitch))
                leads_l.append((o, s * (sy / 2 + lead_len / 2), 0.45 * pitch, lead_len))
                leads_l.append((s * (sx / 2 + lead_len / 2), o, lead_len, 0.45 * pitch))
        return ComponentShape("qfp", sx, sy, 1.2, tuple(pads_l), tuple(leads_l))
    if pkg.startswith("SOT-23") or pkg.startswith("SOT23"):
        lead_len = 0.6
        pos = ((-0.95, -1), (0.95, -1), (0.0, 1))
        pads = tuple((x, s * (sy / 2 + 0.45), 0.7, 1.0) for x, s in pos)
        leads = tuple((x, s * (sy / 2 + lead_len / 2), 0.4, lead_len) for x, s in pos)
        return ComponentShape("sot23", sx, sy, 1.0, pads, leads)
    # Two-terminal chips (resistors, capacitors, LEDs), and the fallback for unknown packages.
    term = 0.2 * sx
    pads = tuple((s * 0.45 * sx, 0.0, 0.5 * sx, 1.05 * sy) for s in (-1, 1))
    leads = tuple((s * (sx / 2 - term / 2), 0.0, term, sy) for s in (-1, 1))
    ref = c.ref.upper()
    if pkg.startswith("LED") or ref.startswith("LED"):
        body = "lens"
    elif ref.startswith("C"):
        body = "ceramic"
    else:
        body = "body"
    height = 0.45 if max(sx, sy) <= 1.7 else 0.6
    kind = "chip" if re.match(r"^(\d{4}|LED.*)$", pkg) or not pkg else "generic"
    return ComponentShape(kind, sx, sy, height, pads, leads, body)


@dataclass(frozen=True)
class BoardFeatures:
    """Board features that are not components: where they are decides what a laser spot falls on."""

    width_mm: float
    height_mm: float
    label_box: tuple[float, float, float, float] | None = None     # solid silkscreen (cx, cy, w, h)
    copper_area: tuple[float, float, float, float] | None = None   # exposed copper (cx, cy, w, h)
    test_pads: tuple[tuple[float, float, float], ...] = ()          # (cx, cy, diameter)
    fiducials: tuple[tuple[float, float], ...] = ()
    holes: tuple[tuple[float, float], ...] = ()
    traces: bool = True


def plain_panel(width_mm: float, height_mm: float) -> BoardFeatures:
    """A bare solder-mask panel with nothing on it: the flat target a laser calibration is taken on."""
    return BoardFeatures(width_mm, height_mm, traces=False)


def default_features(layout: BoardLayout, margin_mm: float = 8.0) -> BoardFeatures:
    """A board outline around the components, with the usual extras placed along its edges."""
    _x0, _y0, x1, y1 = layout.extent_mm()
    w = max(40.0, x1 + margin_mm)
    h = max(30.0, y1 + margin_mm)
    return BoardFeatures(
        width_mm=w, height_mm=h,
        label_box=(w - 14.0, 5.0, 18.0, 6.0),
        copper_area=(12.0, 5.0, 12.0, 6.0),
        test_pads=((w * 0.45, 4.0, 2.5), (w * 0.55, 4.0, 2.5), (w - 4.0, h * 0.5, 2.5)),
        fiducials=((4.0, h - 4.0), (w - 4.0, h - 4.0), (4.0, h * 0.5)),
        holes=((3.5, 3.5), (w - 3.5, h - 10.0)),
    )


class BoardTexture:
    """The drawn board: colour and material images with and without components, and their pyramids."""

    def __init__(self, layout: BoardLayout, placements: dict[str, tuple[float, float, float]],
                 features: BoardFeatures, rng: np.random.Generator, *, px_per_mm: float = 20.0,
                 levels: int = 4) -> None:
        """`placements` gives each component's true (x, y, rotation_rad) on the board (placement
        jitter included); the pads are drawn where the file says, the bodies where they really are."""
        self.layout = layout
        self.features = features
        self.px_per_mm = float(px_per_mm)
        self.levels = int(levels)
        self.width_px = round(features.width_mm * px_per_mm)
        self.height_px = round(features.height_mm * px_per_mm)
        self.placements = dict(placements)
        self._rng = rng
        self.bare, self.bare_material = self._draw_board()
        self.colour = self.bare.copy()
        self.material = self.bare_material.copy()
        self._body_masks: dict[str, tuple[tuple[int, int, int, int], np.ndarray]] = {}
        for c in layout:
            self._draw_component(c)
        self._add_grain()
        self._rebuild_pyramid()

    # -- coordinates ------------------------------------------------------------------------------
    def to_texel(self, x_mm: float, y_mm: float) -> tuple[float, float]:
        """Board mm to texel (column, row); rows grow downwards, y grows upwards."""
        return (x_mm * self.px_per_mm - 0.5, (self.features.height_mm - y_mm) * self.px_per_mm - 0.5)

    def texel_to_board(self, level: int = 0) -> np.ndarray:
        """3x3 matrix from texel (col, row, 1) of a pyramid level to board (x_mm, y_mm, 1)."""
        s0 = self.px_per_mm
        s = s0 / (2 ** level)
        # cv2.pyrDown centres texel c of level L on level-0 texel c * 2^L, whose centre is at board
        # x = (c * 2^L + 0.5) / s0.
        return np.array([[1.0 / s, 0.0, 0.5 / s0],
                         [0.0, -1.0 / s, self.features.height_mm - 0.5 / s0],
                         [0.0, 0.0, 1.0]])

    def material_at(self, x_mm: float, y_mm: float) -> str:
        """What the board is made of at a point (board frame); ``table`` off the board."""
        c, r = self.to_texel(x_mm, y_mm)
        ci, ri = round(c), round(r)
        if not (0 <= ci < self.width_px and 0 <= ri < self.height_px):
            return "table"
        return MATERIALS[int(self.material[ri, ci])].name

    # -- drawing ----------------------------------------------------------------------------------
    def _poly(self, corners_mm: Sequence[tuple[float, float]]) -> np.ndarray:
        pts = [self.to_texel(x, y) for x, y in corners_mm]
        return np.round(np.array(pts) * 16.0).astype(np.int32).reshape(-1, 1, 2)

    def _fill(self, img: np.ndarray, mat: np.ndarray | None, corners_mm: Sequence[tuple[float, float]],
              bgr: tuple[int, int, int], material: str | None) -> None:
        poly = self._poly(corners_mm)
        cv2.fillPoly(img, [poly], bgr, lineType=cv2.LINE_AA, shift=4)
        if mat is not None and material is not None:
            cv2.fillPoly(mat, [poly], MATERIAL_INDEX[material], lineType=cv2.LINE_8, shift=4)

    def _circle(self, img: np.ndarray, mat: np.ndarray | None, x: float, y: float, d: float,
                bgr: tuple[int, int, int], material: str | None, thickness: int = -1) -> None:
        c, r = self.to_texel(x, y)
        centre = (round(c * 16), round(r * 16))
        radius = round(d / 2 * self.px_per_mm * 16)
        cv2.circle(img, centre, radius, bgr, thickness, lineType=cv2.LINE_AA, shift=4)
        if mat is not None and material is not None:
            cv2.circle(mat, centre, radius, MATERIAL_INDEX[material], thickness, lineType=cv2.LINE_8, shift=4)

    @staticmethod
    def _rect(cx: float, cy: float, w: float, h: float, x0: float = 0.0, y0: float = 0.0,
              angle: float = 0.0) -> list[tuple[float, float]]:
        """Corners of a w x h rectangle centred at (cx, cy) in a frame at (x0, y0) rotated by angle."""
        ca, sa = math.cos(angle), math.sin(angle)
        out = []
        for dx, dy in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)):
            px, py = cx + dx, cy + dy
            out.append((x0 + ca * px - sa * py, y0 + sa * px + ca * py))
        return out

    def _draw_board(self) -> tuple[np.ndarray, np.ndarray]:
        f = self.features
        rng = self._rng
        img = np.empty((self.height_px, self.width_px, 3), np.uint8)
        mat = np.full((self.height_px, self.width_px), MATERIAL_INDEX["mask"], np.uint8)
        # Slow shade of the mask (coating thickness, light falloff) over a few cm.
        coarse = rng.normal(0.0, 5.0, (max(2, int(f.height_mm / 12)), max(2, int(f.width_mm / 12)), 1))
        shade = cv2.resize(coarse, (self.width_px, self.height_px), interpolation=cv2.INTER_CUBIC)
        base = np.array(MATERIALS[MATERIAL_INDEX["mask"]].bgr, np.float32)
        img[:] = np.clip(base + shade.reshape(self.height_px, self.width_px, 1), 0, 255).astype(np.uint8)
        # Traces: Manhattan runs between component pads and across the board, under the mask.
        comps = list(self.layout)
        for i, c in enumerate(comps):
            other = comps[(i + 1) % len(comps)] if len(comps) > 1 else c
            width = float(rng.choice([0.25, 0.3, 0.5]))
            pts = [(c.x_mm, c.y_mm), (c.x_mm, other.y_mm), (other.x_mm, other.y_mm)]
            for (ax, ay), (bx, by) in itertools.pairwise(pts):
                self._segment(img, ax, ay, bx, by, width, _TRACE_BGR)
        for _ in range(int(f.width_mm * f.height_mm / 120) if f.traces else 0):
            x, y = rng.uniform(2, f.width_mm - 2), rng.uniform(2, f.height_mm - 2)
            horizontal = rng.random() < 0.5
            length = rng.uniform(5, 25)
            bx, by = (x + length, y) if horizontal else (x, y + length)
            self._segment(img, x, y, min(bx, f.width_mm - 1), min(by, f.height_mm - 1), 0.25, _TRACE_BGR)
            self._circle(img, None, x, y, 0.7, _TRACE_BGR, None)       # via ring under the mask
            self._circle(img, mat, x, y, 0.3, MATERIALS[MATERIAL_INDEX["hole"]].bgr, "hole")
        # Pads (HASL) where the board file puts each footprint.
        pad = MATERIALS[MATERIAL_INDEX["pad"]].bgr
        silk = MATERIALS[MATERIAL_INDEX["silkscreen"]].bgr
        for c in comps:
            shape = component_shape(c)
            a = c.rotation_rad
            for px, py, pw, ph in shape.pads:
                self._fill(img, mat, self._rect(px, py, pw, ph, c.x_mm, c.y_mm, a), pad, "pad")
            self._silk_outline(img, mat, c, shape, silk)
        # Board extras.
        if f.label_box is not None:
            cx, cy, w, h = f.label_box
            self._fill(img, mat, self._rect(cx, cy, w, h), silk, "silkscreen")
        if f.copper_area is not None:
            cx, cy, w, h = f.copper_area
            self._fill(img, mat, self._rect(cx, cy, w, h), pad, "pad")
        for x, y, d in f.test_pads:
            self._circle(img, mat, x, y, d, pad, "pad")
        for x, y in f.fiducials:
            self._circle(img, mat, x, y, 2.0, (110, 160, 175), "mask")   # mask opening: bare FR4
            self._circle(img, mat, x, y, 1.0, pad, "pad")
        for x, y in f.holes:
            self._circle(img, mat, x, y, 6.0, pad, "pad")
            self._circle(img, mat, x, y, 3.2, MATERIALS[MATERIAL_INDEX["hole"]].bgr, "hole")
        return img, mat

    def _segment(self, img: np.ndarray, ax: float, ay: float, bx: float, by: float, width: float,
                 bgr: tuple[int, int, int]) -> None:
        a = self.to_texel(ax, ay)
        b = self.to_texel(bx, by)
        cv2.line(img, (int(a[0] * 16), int(a[1] * 16)), (int(b[0] * 16), int(b[1] * 16)), bgr,
                 max(1, round(width * self.px_per_mm)), lineType=cv2.LINE_AA, shift=4)

    def _silk_outline(self, img: np.ndarray, mat: np.ndarray, c: BoardComponent, shape: ComponentShape,
                      silk: tuple[int, int, int]) -> None:
        xs = [abs(px) + pw / 2 for px, _, pw, _ in shape.pads] + [shape.body_x_mm / 2]
        ys = [abs(py) + ph / 2 for _, py, _, ph in shape.pads] + [shape.body_y_mm / 2]
        hx, hy = max(xs) + 0.35, max(ys) + 0.35
        corners = self._rect(0.0, 0.0, 2 * hx, 2 * hy, c.x_mm, c.y_mm, c.rotation_rad)
        poly = self._poly(corners)
        thick = max(1, round(0.15 * self.px_per_mm))
        cv2.polylines(img, [poly], True, silk, thick, lineType=cv2.LINE_AA, shift=4)
        cv2.polylines(mat, [poly], True, MATERIAL_INDEX["silkscreen"], thick, lineType=cv2.LINE_8, shift=4)
        # Reference designator above the outline, about 1 mm high.
        tx, ty = self.to_texel(c.x_mm - hx, c.y_mm + max(hx, hy) + 0.6)
        scale = 1.0 * self.px_per_mm / 22.0
        cv2.putText(img, c.ref, (int(tx), int(ty)), cv2.FONT_HERSHEY_SIMPLEX, scale, silk,
                    max(1, round(0.15 * self.px_per_mm)), cv2.LINE_AA)
        cv2.putText(mat, c.ref, (int(tx), int(ty)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    MATERIAL_INDEX["silkscreen"], max(1, round(0.15 * self.px_per_mm)), cv2.LINE_8)

    def _component_parts(self, c: BoardComponent) -> list[tuple[list[tuple[float, float]], str]]:
        shape = component_shape(c)
        x, y, a = self.placements.get(c.ref, (c.x_mm, c.y_mm, c.rotation_rad))
        parts: list[tuple[list[tuple[float, float]], str]] = []
        for px, py, pw, ph in shape.leads:
            parts.append((self._rect(px, py, pw, ph, x, y, a), "metal"))
        body = shape.body_x_mm, shape.body_y_mm
        if shape.kind in ("chip", "generic"):
            term = 0.2 * body[0]
            parts.append((self._rect(0.0, 0.0, body[0] - 2 * term, body[1], x, y, a), shape.body_material))
        else:
            parts.append((self._rect(0.0, 0.0, body[0], body[1], x, y, a), shape.body_material))
        return parts

    def _draw_component(self, c: BoardComponent) -> None:
        parts = self._component_parts(c)
        for corners, material in parts:
            self._fill(self.colour, self.material, corners, MATERIALS[MATERIAL_INDEX[material]].bgr, material)
        shape = component_shape(c)
        x, y, a = self.placements.get(c.ref, (c.x_mm, c.y_mm, c.rotation_rad))
        if shape.kind in ("soic", "qfp"):
            # Pin-1 dimple and a marking line: the texture a tracker locks on.
            d = 0.12 * min(shape.body_x_mm, shape.body_y_mm)
            px, py = -shape.body_x_mm / 2 + 1.5 * d, -shape.body_y_mm / 2 + 1.5 * d
            self._circle(self.colour, None, x + math.cos(a) * px - math.sin(a) * py,
                         y + math.sin(a) * px + math.cos(a) * py, d, (58, 57, 60), None)
            self._fill(self.colour, None, self._rect(0.0, 0.1 * shape.body_y_mm, 0.6 * shape.body_x_mm,
                                                     0.12 * shape.body_y_mm, x, y, a), (96, 96, 98), None)
        elif shape.body_material == "body" and shape.kind == "chip":
            self._fill(self.colour, None, self._rect(0.0, 0.0, 0.35 * shape.body_x_mm, 0.3 * shape.body_y_mm,
                                                     x, y, a), (80, 80, 82), None)
        # Where the component is, for removing it later (leads and body, not the pads).
        mask_parts = [self._poly(corners) for corners, _ in parts]
        allpts = np.concatenate(mask_parts).reshape(-1, 2) / 16.0
        x0 = max(0, math.floor(allpts[:, 0].min()) - 2)
        y0 = max(0, math.floor(allpts[:, 1].min()) - 2)
        x1 = min(self.width_px, math.ceil(allpts[:, 0].max()) + 3)
        y1 = min(self.height_px, math.ceil(allpts[:, 1].max()) + 3)
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        shift = np.array([x0 * 16, y0 * 16], np.int32)
        cv2.fillPoly(mask, [p - shift for p in mask_parts], 255, lineType=cv2.LINE_8, shift=4)
        mask = cv2.dilate(mask, np.ones((3, 3), np.uint8))
        self._body_masks[c.ref] = ((x0, y0, x1, y1), mask)

    def _add_grain(self) -> None:
        grain = self._rng.standard_normal((self.height_px, self.width_px, 1), dtype=np.float32) * np.float32(3.0)
        for img in (self.colour, self.bare):
            img[:] = np.clip(img.astype(np.float32) + grain, 0, 255).astype(np.uint8)
        # Solder left on the pads shows once a component is gone.
        pads = self.bare_material == MATERIAL_INDEX["pad"]
        self.bare[pads] = ((self.bare[pads].astype(np.uint16) + np.array(_SOLDER_BGR)) // 2).astype(np.uint8)

    def remove_component(self, ref: str) -> None:
        """Take a component's body and leads off the board: its pads (with solder) show again."""
        (x0, y0, x1, y1), mask = self._body_masks[ref]
        sel = mask > 0
        self.colour[y0:y1, x0:x1][sel] = self.bare[y0:y1, x0:x1][sel]
        self.material[y0:y1, x0:x1][sel] = self.bare_material[y0:y1, x0:x1][sel]
        self._rebuild_pyramid()

    def _rebuild_pyramid(self) -> None:
        self.colour_levels = [self.colour]
        self.material_levels = [self.material]
        for _ in range(1, self.levels):
            self.colour_levels.append(cv2.pyrDown(self.colour_levels[-1]))
            prev = self.material_levels[-1]
            # Materials are labels: take the texel pyrDown centres on, never blend them.
            self.material_levels.append(np.ascontiguousarray(prev[::2, ::2]))

    def level_for(self, mm_per_px: float) -> int:
        """The coarsest pyramid level whose texels are still no larger than one image pixel."""
        ratio = mm_per_px * self.px_per_mm          # level-0 texels per image pixel
        if ratio <= 1.0:
            return 0
        return max(0, min(self.levels - 1, math.floor(math.log2(ratio))))
