"""The PCB repair world's flange camera as the second image model forms it (`[sim] image_model =
"independent"` in the PCB world, issue 19).

What is where comes from the world: the board file's footprints, each body's true placement, the
board's pose on the fixture, the camera's plane homography, the laser beams as mounted and where
they meet the board. How it looks is drawn here, apart from `worlds.pcb.render`:

- the board face is a material map at `TEXEL_MM` (solder mask, pads, silkscreen, vias, epoxy,
  ceramic, a red lens, leads, holes), coloured through this module's own table with the mask's
  weave and coating shade (`textures.smooth_noise`); a removed part's body is taken off the map and
  its pads show again;
- the view is sampled at twice the camera's resolution and averaged down (2 x 2 supersampling),
  where the first model picks a mip level and samples once per pixel;
- illumination is cos^4 vignetting times a light gradient drawn once for the cell, the laser spots
  Gaussian beams with speckle and a sub-surface halo on what they fall on (as `laser_image`), the
  lens a Gaussian x defocus disc x a short motion path (`sensor.Lens`), then Poisson and read noise,
  8-bit saturation and MJPEG (the C270 at 720p sends MJPEG).

What does not change between frames is cached: the face's colour at each averaging factor, the
illumination map, the PSF kernels (by defocus and motion, quantised).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from worlds.imaging.camera_model.board_art import TEXEL_MM
from worlds.imaging.camera_model.sensor import Lens, Sensor, illumination
from worlds.imaging.camera_model.textures import smooth_noise

if TYPE_CHECKING:
    from algo.geometry import Pose
    from catalog.boards import BoardLayout
    from worlds.pcb.optics import SpotGeometry
    from worlds.pcb.render import BoardFeatures
    from worlds.pcb.world import PcbWorld


@dataclass(frozen=True, slots=True)
class Surface:
    """One surface of the board face: its colour in the cell's white light (BGR), its diffuse
    reflectance at 650 nm, and the share of laser light it scatters back from below its top and
    how far (1 sigma, mm)."""

    name: str
    bgr: tuple[float, float, float]
    reflectance: float
    halo_fraction: float
    halo_mm: float


SURFACES: tuple[Surface, ...] = (
    Surface("mask", (50, 108, 36), 0.27, 0.5, 1.0),
    Surface("pad", (172, 182, 190), 0.78, 0.03, 0.2),
    Surface("silkscreen", (218, 224, 222), 0.82, 0.3, 0.5),
    Surface("via", (116, 126, 136), 0.5, 0.05, 0.2),
    Surface("epoxy", (36, 34, 38), 0.07, 0.1, 0.3),
    Surface("ceramic", (64, 82, 108), 0.3, 0.25, 0.4),
    Surface("lens", (58, 58, 196), 0.5, 0.4, 0.5),
    Surface("lead", (160, 166, 172), 0.7, 0.02, 0.2),
    Surface("hole", (16, 16, 18), 0.02, 0.0, 0.2),
    Surface("fr4", (104, 150, 168), 0.45, 0.4, 0.6),        # a fiducial's mask opening
    Surface("table", (26, 26, 28), 0.05, 0.05, 0.3),
)
_INDEX = {s.name: i for i, s in enumerate(SURFACES)}
_BODY_SURFACE = {"body": "epoxy", "ceramic": "ceramic", "lens": "lens"}
_TRACE_SHADE = 1.18              # the mask over a copper trace is a lighter green
_MARKING_BGR = (92, 92, 96)      # laser-etched marking on an IC body
_SUPER = 2                       # supersampling per axis
_FOCUS_MM = 280.0                # the fixed-focus lens is sharpest at the station's inspect depth
_DEFOCUS_PX_PER_INV_MM = 900.0   # blur-disc radius (px) per |1/Z - 1/Z_focus| (1/mm)
# Peak level of a beam on a white diffuse surface at exposure 1 for the default power (4) and a
# 0.75 mm beam radius: a class-3R diode into a webcam with a manual exposure saturates red by far.
_LASER_PEAK = 8000.0
_LASER_BGR = np.array([0.04, 0.09, 1.0], np.float32)      # the Bayer filters' response to 650 nm


def _rect(cx: float, cy: float, w: float, h: float, x0: float, y0: float, angle: float) -> np.ndarray:
    """Corners (4, 2) of a w x h rectangle centred at (cx, cy) in a frame at (x0, y0) turned by angle."""
    c, s = math.cos(angle), math.sin(angle)
    local = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0 + (cx, cy)
    return np.column_stack([x0 + c * local[:, 0] - s * local[:, 1], y0 + s * local[:, 0] + c * local[:, 1]])


class PcbFace:
    """The board's top face as a material map (board frame: mm, x right, y up, origin lower left),
    with the bodies on it, and its colour."""

    def __init__(self, layout: BoardLayout, placements: dict[str, tuple[float, float, float]],
                 features: BoardFeatures, rng: np.random.Generator) -> None:
        from worlds.pcb.render import component_shape

        self.width_mm, self.height_mm = features.width_mm, features.height_mm
        self.cols, self.rows = round(self.width_mm / TEXEL_MM), round(self.height_mm / TEXEL_MM)
        self._shape = {c.ref: component_shape(c) for c in layout}
        self._placements = dict(placements)
        self._present = [c.ref for c in layout]
        bare = np.full((self.rows, self.cols), _INDEX["mask"], np.uint8)
        trace = np.zeros((self.rows, self.cols), np.uint8)
        self._draw_traces(trace, layout, features, rng)
        for c in layout:
            shape = self._shape[c.ref]
            for px, py, pw, ph in shape.pads:
                self._fill(bare, _rect(px, py, pw, ph, c.x_mm, c.y_mm, c.rotation_rad), "pad")
            # Silkscreen: a courtyard line around the land pattern and the designator beside it.
            ext_x = max([abs(px) + pw / 2 for px, _, pw, _ in shape.pads] + [shape.body_x_mm / 2]) + 0.4
            ext_y = max([abs(py) + ph / 2 for _, py, _, ph in shape.pads] + [shape.body_y_mm / 2]) + 0.4
            self._outline(bare, _rect(0.0, 0.0, 2 * ext_x, 2 * ext_y, c.x_mm, c.y_mm, c.rotation_rad), 0.15)
            self._text(bare, c.ref, c.x_mm + max(ext_x, ext_y) + 0.5, c.y_mm - 0.5, 1.0)
        if features.label_box is not None:
            cx, cy, w, h = features.label_box
            self._fill(bare, _rect(cx, cy, w, h, 0.0, 0.0, 0.0), "silkscreen")
        if features.copper_area is not None:
            cx, cy, w, h = features.copper_area
            self._fill(bare, _rect(cx, cy, w, h, 0.0, 0.0, 0.0), "pad")
        for x, y, d in features.test_pads:
            self._disc(bare, x, y, d / 2, "pad")
        for x, y in features.fiducials:
            self._disc(bare, x, y, 1.1, "fr4")
            self._disc(bare, x, y, 0.5, "pad")
        for x, y in features.holes:
            self._disc(bare, x, y, 3.0, "pad")
            self._disc(bare, x, y, 1.6, "hole")
        self.bare = bare
        # Shade per texel: the glass weave under the mask, the coating's slow unevenness, the
        # lighter green over copper, the grain of HASL metal; drawn once.
        shade = 1.0 + 0.05 * smooth_noise(bare.shape, 3.0, rng) + 0.06 * smooth_noise(bare.shape, 80.0, rng)
        shade = np.where(trace > 0, shade * _TRACE_SHADE, shade)
        self._metal_grain = 0.07 * smooth_noise(bare.shape, 1.5, rng)
        self._shade = shade.astype(np.float32)
        self._colour_by_factor: dict[int, np.ndarray] = {}
        self.material = bare.copy()
        self._markings: list[np.ndarray] = []
        self._redraw()

    # -- drawing (texel coordinates: column, row; rows grow downwards) -----------------------------
    def _texels(self, pts_mm: np.ndarray) -> np.ndarray:
        cols = pts_mm[:, 0] / TEXEL_MM - 0.5
        rows = (self.height_mm - pts_mm[:, 1]) / TEXEL_MM - 0.5
        return np.round(np.column_stack([cols, rows]) * 16.0).astype(np.int32)

    def _fill(self, mat: np.ndarray, corners_mm: np.ndarray, surface: str) -> None:
        cv2.fillConvexPoly(mat, self._texels(corners_mm), _INDEX[surface], lineType=cv2.LINE_8, shift=4)

    def _outline(self, mat: np.ndarray, corners_mm: np.ndarray, width_mm: float) -> None:
        cv2.polylines(mat, [self._texels(corners_mm)], True, _INDEX["silkscreen"], max(1, round(width_mm / TEXEL_MM)),
                      lineType=cv2.LINE_8, shift=4)

    def _disc(self, mat: np.ndarray, x: float, y: float, r: float, surface: str) -> None:
        centre = self._texels(np.array([[x, y]]))[0]
        cv2.circle(mat, (int(centre[0]), int(centre[1])), round(r / TEXEL_MM * 16), _INDEX[surface], -1,
                   lineType=cv2.LINE_8, shift=4)

    def _text(self, mat: np.ndarray, text: str, x: float, y: float, height_mm: float) -> None:
        org = self._texels(np.array([[x, y]]))[0] // 16
        cv2.putText(mat, text, (int(org[0]), int(org[1])), cv2.FONT_HERSHEY_PLAIN, height_mm / TEXEL_MM / 11.0,
                    _INDEX["silkscreen"], max(1, round(0.15 / TEXEL_MM)), cv2.LINE_8)

    def _draw_traces(self, trace: np.ndarray, layout: BoardLayout, features: BoardFeatures,
                     rng: np.random.Generator) -> None:
        """Copper runs under the mask: from each part to the next in the file, L-shaped."""
        comps = list(layout)
        if not features.traces:
            return
        for a, b in zip(comps, comps[1:] + comps[:1]):
            width = max(1, round(float(rng.choice([0.2, 0.3, 0.4])) / TEXEL_MM))
            pts = self._texels(np.array([[a.x_mm, a.y_mm], [b.x_mm, a.y_mm], [b.x_mm, b.y_mm]])) // 16
            cv2.polylines(trace, [pts.astype(np.int32)], False, 1, width, lineType=cv2.LINE_8)

    def _body_parts(self, ref: str) -> list[tuple[np.ndarray, str]]:
        shape = self._shape[ref]
        x, y, a = self._placements[ref]
        parts = [(_rect(px, py, pw, ph, x, y, a), "lead") for px, py, pw, ph in shape.leads]
        length = shape.body_x_mm
        if shape.kind in ("chip", "generic"):
            length -= 2 * 0.2 * shape.body_x_mm      # the terminals are the chip's ends
        parts.append((_rect(0.0, 0.0, length, shape.body_y_mm, x, y, a), _BODY_SURFACE[shape.body_material]))
        return parts

    def _redraw(self) -> None:
        """The material map from the bare face and the bodies still on it; the colour caches reset."""
        mat = self.bare.copy()
        marks = np.zeros(mat.shape, np.uint8)
        for ref in self._present:
            for corners, surface in self._body_parts(ref):
                self._fill(mat, corners, surface)
            shape = self._shape[ref]
            if shape.kind in ("soic", "qfp", "sot23"):
                x, y, a = self._placements[ref]
                # A marking line across the body and a pin-1 dot: what a tracker holds on to.
                cv2.fillConvexPoly(marks, self._texels(_rect(0.0, 0.15 * shape.body_y_mm, 0.55 * shape.body_x_mm,
                                                             0.1 * shape.body_y_mm, x, y, a)), 1, shift=4)
                d = 0.1 * min(shape.body_x_mm, shape.body_y_mm)
                dot = _rect(-shape.body_x_mm / 2 + 2 * d, -shape.body_y_mm / 2 + 2 * d, d, d, x, y, a)
                cv2.fillConvexPoly(marks, self._texels(dot), 1, shift=4)
        self.material = mat
        self._marks = marks
        self._colour_by_factor.clear()

    def remove(self, ref: str) -> None:
        """Take a part's body and leads off the face (the vacuum lifted it): its pads show again."""
        if ref in self._present:
            self._present.remove(ref)
            self._redraw()

    # -- colour ------------------------------------------------------------------------------------
    def colour(self, factor: int) -> np.ndarray:
        """BGR uint8 of the face averaged over `factor` x `factor` texels (cached)."""
        cached = self._colour_by_factor.get(factor)
        if cached is not None:
            return cached
        lut = np.array([s.bgr for s in SURFACES], np.float32)
        colour = lut[self.material] * self._shade[:, :, None]
        metal = (self.material == _INDEX["pad"]) | (self.material == _INDEX["lead"])
        colour[metal] *= (1.0 + self._metal_grain[metal])[:, None]
        marked = (self._marks > 0) & (self.material == _INDEX["epoxy"])
        colour[marked] = _MARKING_BGR
        full = np.clip(colour, 0, 255).astype(np.uint8)
        if factor > 1:
            full = cv2.resize(full, (self.cols // factor, self.rows // factor), interpolation=cv2.INTER_AREA)
        self._colour_by_factor[factor] = full
        return full

    def texel_from_board(self) -> np.ndarray:
        """3x3: texel (col, row, 1) of board mm (homogeneous)."""
        return np.array([[1.0 / TEXEL_MM, 0.0, -0.5], [0.0, -1.0 / TEXEL_MM, self.height_mm / TEXEL_MM - 0.5],
                         [0.0, 0.0, 1.0]])

    def surfaces_at(self, x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        """Surface index at board points (nearest texel); off the face: the table."""
        cols = np.rint(x_mm / TEXEL_MM - 0.5).astype(np.int64)
        rows = np.rint((self.height_mm - y_mm) / TEXEL_MM - 0.5).astype(np.int64)
        inside = (cols >= 0) & (cols < self.cols) & (rows >= 0) & (rows < self.rows)
        out = np.full(x_mm.shape, _INDEX["table"], np.intp)
        out[inside] = self.material[rows[inside], cols[inside]]
        return out


class IndependentPcbCamera:
    """Renders the PCB world's flange camera on the second image model (see the module docstring)."""

    def __init__(self, world: PcbWorld, rng: np.random.Generator) -> None:
        self.world = world
        self._rng = rng
        self.face = PcbFace(world.layout, world.texture.placements, world.features, rng)
        cam = world.config.camera
        gradient = (float(rng.uniform(-0.12, 0.12)), float(rng.uniform(-0.12, 0.12)))
        self._light = illumination((cam.width, cam.height), cam.focal_px, gradient, 0.18)
        self._kernels: dict[tuple[int, int, int], np.ndarray] = {}
        self._sensor = Sensor(full_well_e=5000.0, read_noise_dn=2.2, jpeg_quality=88)
        self._props = np.array([(s.reflectance, s.halo_fraction, s.halo_mm) for s in SURFACES], np.float32)

    def remove_component(self, ref: str) -> None:
        self.face.remove(ref)

    def render(self, pose: Pose, depth_mm: float, spots: Sequence[SpotGeometry | None], exposure: float) -> np.ndarray:
        """One BGR frame from the tool `pose` (the camera `depth_mm` above the board) with `spots`
        (the beams that are on), at `exposure` relative to the diffuse light's white."""
        cfg = self.world.config
        w, h = cfg.camera.width, cfg.camera.height
        plane = cfg.camera.plane_homography(pose, cfg.board_z_mm)
        bx, by, ba = self.world.board_pose
        c, s = math.cos(ba), math.sin(ba)
        to_image = plane @ np.array([[c, -s, bx], [s, c, by], [0.0, 0.0, 1.0]])
        px_per_mm = cfg.camera.focal_px / depth_mm
        # Averaging factor: face texels no finer than about half a supersample.
        factor = max(1, int(0.5 / (_SUPER * px_per_mm * TEXEL_MM) + 0.5))
        colour = self.face.colour(factor)
        texel_of_level = np.array([[factor, 0.0, 0.5 * (factor - 1)], [0.0, factor, 0.5 * (factor - 1)],
                                   [0.0, 0.0, 1.0]])
        board_of_texel = np.linalg.inv(self.face.texel_from_board()) @ texel_of_level
        # Supersample j of pixel u sits at u - 1/4 + j/2: j = 2u + 1/2.
        sup = np.array([[_SUPER, 0.0, 0.5 * (_SUPER - 1)], [0.0, _SUPER, 0.5 * (_SUPER - 1)], [0.0, 0.0, 1.0]])
        table = SURFACES[_INDEX["table"]].bgr
        fine = cv2.warpPerspective(colour, sup @ to_image @ board_of_texel, (_SUPER * w, _SUPER * h),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=table)
        scene = cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
        scene *= (self._light * np.float32(exposure))[:, :, None]
        for spot, ray in zip(spots, self._rays_world(pose)):
            if spot is not None:
                self._add_spot(scene, spot, ray, to_image, exposure)
        blurred = np.asarray(cv2.filter2D(scene, cv2.CV_32F, self._kernel(depth_mm), borderType=cv2.BORDER_REFLECT))
        return self._sensor.expose(blurred, self._rng)

    def _rays_world(self, pose: Pose) -> list[tuple[np.ndarray, np.ndarray]]:
        centre, r_wc = self.world.config.camera.world_pose(pose)
        return [(centre + r_wc @ e, r_wc @ d) for e, d in self.world.laser_rays]

    def _kernel(self, depth_mm: float) -> np.ndarray:
        """The PSF for this frame: defocus from the depth, a short motion path while the arm rings
        down after its move (up to 0.8 px, any direction); quantised so kernels are reused."""
        defocus = min(_DEFOCUS_PX_PER_INV_MM * abs(1.0 / depth_mm - 1.0 / _FOCUS_MM), 3.0)
        motion = float(self._rng.uniform(0.0, 0.8))
        angle = float(self._rng.uniform(0.0, math.pi))
        key = (round(defocus * 20), round(motion * 5), round(angle / math.pi * 12) % 12)
        kernel = self._kernels.get(key)
        if kernel is None:
            kernel = Lens(sigma_px=0.7, defocus_radius_px=key[0] / 20, motion_px=key[1] / 5,
                          motion_angle_rad=key[2] * math.pi / 12).kernel()
            self._kernels[key] = kernel
        return kernel

    def _add_spot(self, scene: np.ndarray, spot: SpotGeometry, ray: tuple[np.ndarray, np.ndarray],
                  to_image: np.ndarray, exposure: float) -> None:
        """One beam's light around its spot: Gaussian irradiance by distance from the beam's axis
        (Siegman, "Lasers", ch. 17) times the surface's reflectance and fully developed speckle
        (Goodman, "Speckle Phenomena in Optics", ch. 3), plus the halo scattered under the surface."""
        h, w = scene.shape[:2]
        lasers = self.world.config.lasers
        beam = lasers.beam_radius_mm(spot.path_mm)
        reach = (4.0 * beam + 2.5) * spot.px_per_mm
        u, v = float(spot.pixel[0]), float(spot.pixel[1])
        x0, x1 = max(0, int(u - reach)), min(w, int(u + reach) + 1)
        y0, y1 = max(0, int(v - reach)), min(h, int(v + reach) + 1)
        if x1 <= x0 or y1 <= y0:
            return
        yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
        q = np.linalg.inv(to_image) @ np.stack([xx.ravel(), yy.ravel(), np.ones(xx.size)])
        bx, by = q[0] / q[2], q[1] / q[2]                       # board frame, mm
        bxr, byr, ba = self.world.board_pose
        c, s = math.cos(ba), math.sin(ba)
        pts = np.stack([bxr + c * bx - s * by, byr + s * bx + c * by,
                        np.full(bx.shape, self.world.config.board_z_mm)])
        _exit, d = ray
        rel = pts - spot.point_mm[:, None]
        along = d @ rel
        rho2 = (rel * rel).sum(axis=0) - along * along
        irr = np.exp(-2.0 * rho2 / (beam * beam)).reshape(xx.shape)
        props = self._props[self.face.surfaces_at(bx, by)].reshape(*xx.shape, 3)
        refl, share, spread = props[:, :, 0], props[:, :, 1], props[:, :, 2]
        field = (self._rng.standard_normal((2, 2 * (y1 - y0), 2 * (x1 - x0)))).astype(np.float32)
        re = cv2.GaussianBlur(field[0], (0, 0), 0.6)
        im = cv2.GaussianBlur(field[1], (0, 0), 0.6)
        speckle = (re * re + im * im).reshape(y1 - y0, 2, x1 - x0, 2).mean(axis=(1, 3))
        speckle /= float(speckle.mean())
        level = _LASER_PEAK * lasers.power / 4.0 * (0.75 / beam) ** 2 * exposure
        direct = level * irr * refl * (1.0 - share) * speckle
        scattered = (level * irr * refl * share).astype(np.float32)
        sigma = max(float(np.median(spread)) * spot.px_per_mm, 0.5)
        light = direct + cv2.GaussianBlur(scattered, (0, 0), sigma)
        light *= self._light[y0:y1, x0:x1]
        scene[y0:y1, x0:x1] += light.astype(np.float32)[:, :, None] * _LASER_BGR
