"""Simulated stereo cameras over the master's table: flat objects and coloured markers, with the truth.

The sorting line's rig (paper 002, section VI) is two 640 x 480 cameras mounted parallel, 60 mm apart,
looking down at the table; `paper_rig` builds it. Any other pair of `PinholeCamera` works too (a
verged, non-rectified pair for the marker triangulation of paper 003), because images are formed
by projecting 3D geometry through each camera's own 3x4 matrix ``P = K [R | t]``:

- objects are thin plates: their top face, a plane polygon at the top height, is what both cameras
  see (a planar polygon projects to a polygon, so the projected outline is exact);
- markers are balls: each camera sees the ball's exact silhouette (the circle where the viewing cone
  touches the sphere), projected;
- pixels get their exact-to-1/64 area coverage by 8x8 supersampling, then a Gaussian blur (optics),
  an illumination gradient and Gaussian sensor noise from the seeded generator passed in, rounded to
  8 bits (BGR, OpenCV's order).

`render_stereo` returns both images and the truth: every object's top-face centroid and every
marker's centre in the world (robot base) frame, in the left camera's frame and projected into both
images. `SimStereoCamera` wraps one camera as a station `Camera` device. World units are mm; the
world frame is the master robot's base frame, z up, the table top at ``table_z_mm``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from devices.base import Clock, DeviceFault, OpStatus
from devices.interfaces import Camera, Frame
from devices.kinds import DeviceKind

PAPER_SIZE = (640, 480)          # paper 002 section VI: "two cameras with resolution of 480x640 pixels"
PAPER_BASELINE_MM = 60.0         # paper 002 section VI: "The distance between two camera is 60mm"
_SUPERSAMPLE = 8
_SHIFT = 8                       # cv2.fillPoly sub-pixel bits

MARKER_BGR: dict[str, tuple[int, int, int]] = {
    "red": (40, 40, 210),
    "green": (50, 180, 50),
    "blue": (200, 80, 30),
}


# -- cameras --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """An ideal pinhole camera: ``x_cam = R x_world + t``, pixels ``K x_cam`` (OpenCV conventions)."""

    K: np.ndarray                     # 3x3 intrinsics (fx, fy, cx, cy in px)
    R: np.ndarray                     # 3x3 rotation world -> camera
    t: np.ndarray                     # (3,) translation world -> camera, mm
    size: tuple[int, int] = PAPER_SIZE

    @classmethod
    def look_at(cls, eye: Sequence[float], target: Sequence[float], up: Sequence[float], focal_px: float,
                size: tuple[int, int] = PAPER_SIZE, principal: tuple[float, float] | None = None
                ) -> PinholeCamera:
        """A camera at `eye` whose optical axis passes through `target`; image -y points along `up`."""
        eye_v, target_v, up_v = (np.asarray(v, dtype=float) for v in (eye, target, up))
        z = target_v - eye_v
        z /= np.linalg.norm(z)
        x = np.cross(z, up_v)
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("`up` is parallel to the viewing direction")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        rot = np.vstack([x, y, z])
        w, h = size
        cx, cy = principal if principal is not None else ((w - 1) / 2.0, (h - 1) / 2.0)
        k = np.array([[focal_px, 0.0, cx], [0.0, focal_px, cy], [0.0, 0.0, 1.0]])
        return cls(k, rot, -rot @ eye_v, size)

    def projection(self) -> np.ndarray:
        """The 3x4 projection matrix ``K [R | t]``."""
        return np.asarray(self.K @ np.hstack([self.R, self.t.reshape(3, 1)]))

    def center(self) -> np.ndarray:
        """Optical centre in the world frame."""
        return np.asarray(-self.R.T @ self.t)

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(np.asarray(points, dtype=float).reshape(-1, 3) @ self.R.T + self.t)

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) to pixels (N, 2); points behind the camera are an error."""
        cam = self.to_camera(points)
        if np.any(cam[:, 2] <= 1e-6):
            raise ValueError("a point is behind the camera")
        px = cam @ self.K.T
        return np.asarray(px[:, :2] / px[:, 2:3])

    def robot_from_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) with ``x_world = R x_cam + t`` (paper 002 eq. 4, the world being the robot frame)."""
        return np.asarray(self.R.T), np.asarray(-self.R.T @ self.t)


def paper_rig(height_mm: float = 250.0, focal_px: float = 600.0, baseline_mm: float = PAPER_BASELINE_MM,
              center_mm: tuple[float, float] = (0.0, 0.0), table_z_mm: float = 0.0,
              size: tuple[int, int] = PAPER_SIZE) -> tuple[PinholeCamera, PinholeCamera]:
    """The paper's parallel pair looking straight down: left camera above `center_mm`, right one
    `baseline_mm` along the world +x (the image x axis), both `height_mm` above the table.

    Image x runs along world +x and image y along world -y (a camera looking down sees the table
    mirrored in OpenCV's image coordinates). The focal length is not in the paper; 600 px (a 56 deg
    horizontal field of view) is a common webcam figure, and 250 mm over the table gives 2.4 px/mm
    on the objects and a 267 x 200 mm field, enough for the master's table.
    """
    cx, cy = center_mm
    z = table_z_mm + height_mm
    left = PinholeCamera.look_at((cx, cy, z), (cx, cy, table_z_mm), (0.0, 1.0, 0.0), focal_px, size)
    right = PinholeCamera.look_at((cx + baseline_mm, cy, z), (cx + baseline_mm, cy, table_z_mm),
                                  (0.0, 1.0, 0.0), focal_px, size)
    return left, right


# -- scene ----------------------------------------------------------------------------------------
def outline(kind: str, radius_mm: float, **shape: Any) -> np.ndarray:
    """A plane outline (N, 2) in mm, centred on the origin, counter-clockwise.

    ``gear``: `teeth`, `root` (root radius / tip radius), `duty` (fraction of a pitch at the tip);
    ``star``: `points`, `inner` (inner radius / outer radius); ``circle``; ``rectangle``: `aspect`
    (height / width, the width being 2 x radius); ``plus``: `arm` (arm width / overall width).
    """
    r = float(radius_mm)
    if not r > 0:
        raise ValueError(f"radius must be positive, got {radius_mm!r}")
    if kind == "circle":
        t = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
        return np.column_stack([r * np.cos(t), r * np.sin(t)])
    if kind == "star":
        n, inner = int(shape.get("points", 5)), float(shape.get("inner", 0.38))
        a = math.pi / 2.0 + np.arange(2 * n) * math.pi / n
        rad = np.where(np.arange(2 * n) % 2 == 0, r, r * inner)
        return np.column_stack([rad * np.cos(a), rad * np.sin(a)])
    if kind == "gear":
        teeth, root, duty = int(shape.get("teeth", 8)), float(shape.get("root", 0.7)), float(shape.get("duty", 0.5))
        if teeth < 3 or not 0 < root < 1 or not 0 < duty < 0.7:
            raise ValueError("a gear has >= 3 teeth, 0 < root < 1 and 0 < duty < 0.7")
        pitch = 2.0 * math.pi / teeth
        pts: list[tuple[float, float]] = []
        for k in range(teeth):
            a0 = k * pitch
            # Tooth top (arc at the tip radius), then flank down to the root arc; flanks take 15 %
            # of the pitch each so the tooth is a trapezoid, not a square notch.
            for a in np.linspace(a0, a0 + duty * pitch, 6):
                pts.append((r * math.cos(a), r * math.sin(a)))
            for a in np.linspace(a0 + (duty + 0.15) * pitch, a0 + (1.0 - 0.15) * pitch, 6):
                pts.append((r * root * math.cos(a), r * root * math.sin(a)))
        return np.array(pts)
    if kind == "rectangle":
        aspect = float(shape.get("aspect", 0.6))
        w, h = r, r * aspect
        return np.array([(-w, -h), (w, -h), (w, h), (-w, h)])
    if kind == "plus":
        b = r * float(shape.get("arm", 0.42))
        return np.array([(b, r), (-b, r), (-b, b), (-r, b), (-r, -b), (-b, -b), (-b, -r), (b, -r), (b, -b),
                         (r, -b), (r, b), (b, b)])
    raise ValueError(f"unknown outline kind {kind!r} (known: circle, star, gear, rectangle, plus)")


def outline_from_table(table: dict[str, Any], radius_mm: float) -> np.ndarray:
    """`outline` from a catalog's ``outline = { kind = "gear", teeth = 5, ... }`` table."""
    shape = dict(table)
    kind = shape.pop("kind", None)
    if not isinstance(kind, str):
        raise ValueError("an outline table needs kind = \"gear\" | \"star\" | \"circle\" | ...")
    return outline(kind, radius_mm, **shape)


def centred(poly: np.ndarray) -> np.ndarray:
    """The outline moved so its area centroid is at the origin (shoelace moments)."""
    p = np.asarray(poly, dtype=float)
    q = np.roll(p, -1, axis=0)
    cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
    area = cross.sum() / 2.0
    cx = ((p[:, 0] + q[:, 0]) * cross).sum() / (6.0 * area)
    cy = ((p[:, 1] + q[:, 1]) * cross).sum() / (6.0 * area)
    return np.asarray(p - (cx, cy))


@dataclass(frozen=True, eq=False)
class SceneObject:
    """A thin plate lying on the table: `outline_mm` (centred on its centroid) turned by `yaw_rad`,
    its centroid at (`x_mm`, `y_mm`), its top face at height `top_z_mm`."""

    name: str
    outline_mm: np.ndarray
    x_mm: float
    y_mm: float
    yaw_rad: float = 0.0
    top_z_mm: float = 10.0
    bgr: tuple[int, int, int] = (215, 215, 210)

    def top_face(self) -> np.ndarray:
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        xy = centred(self.outline_mm) @ np.array([[c, s], [-s, c]]) + (self.x_mm, self.y_mm)
        return np.column_stack([xy, np.full(len(xy), self.top_z_mm)])

    def centroid(self) -> np.ndarray:
        return np.array([self.x_mm, self.y_mm, self.top_z_mm])


@dataclass(frozen=True, eq=False)
class SceneMarker:
    """A coloured ball (paper 003's RGB marker) centred at `position_mm`."""

    colour: str
    position_mm: tuple[float, float, float]
    radius_mm: float = 6.0

    @property
    def bgr(self) -> tuple[int, int, int]:
        return MARKER_BGR[self.colour]


@dataclass(frozen=True)
class Scene:
    objects: Sequence[SceneObject] = ()
    markers: Sequence[SceneMarker] = ()
    table_bgr: tuple[int, int, int] = (70, 75, 80)
    table_z_mm: float = 0.0


@dataclass(frozen=True, slots=True)
class Optics:
    """Blur, illumination and noise of a camera."""

    blur_sigma_px: float = 0.8
    noise_sd: float = 2.0                 # Gaussian sensor noise, 8-bit levels
    gradient: tuple[float, float] = (0.06, -0.04)   # relative brightness change across width, height


# -- truth ----------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class ObjectTruth:
    name: str
    world_mm: tuple[float, float, float]       # top-face centroid
    left_camera_mm: tuple[float, float, float]
    left_px: tuple[float, float]               # centroid of the projected top face (area moments)
    right_px: tuple[float, float]
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class MarkerTruth:
    colour: str
    world_mm: tuple[float, float, float]
    left_px: tuple[float, float]               # projection of the ball's centre
    right_px: tuple[float, float]


@dataclass(frozen=True, eq=False)
class StereoPair:
    left: np.ndarray
    right: np.ndarray
    objects: tuple[ObjectTruth, ...] = ()
    markers: tuple[MarkerTruth, ...] = ()


# -- rendering ------------------------------------------------------------------------------------
def _coverage(poly_px: np.ndarray, width: int, height: int) -> tuple[int, int, np.ndarray] | None:
    """Area coverage (0..1) of each pixel by a polygon, in its clipped bounding box.

    Pixel (c, r) spans [c - 0.5, c + 0.5) x [r - 0.5, r + 0.5) (OpenCV centres at integers).
    """
    lo = np.floor(poly_px.min(axis=0) + 0.5).astype(int) - 1
    hi = np.ceil(poly_px.max(axis=0) + 0.5).astype(int) + 1
    x0, y0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    x1, y1 = min(int(hi[0]), width), min(int(hi[1]), height)
    if x1 <= x0 or y1 <= y0:
        return None
    ss = _SUPERSAMPLE
    # Supersampled canvas: sub-pixel (i, j) of the box covers [x0 - 0.5 + i/ss, ...); its centre is
    # at canvas coordinate i + 0.5, i.e. image x0 - 0.5 + (i + 0.5) / ss.
    local = ((poly_px - (x0 - 0.5, y0 - 0.5)) * ss - 0.5) * (1 << _SHIFT)
    canvas = np.zeros(((y1 - y0) * ss, (x1 - x0) * ss), np.uint8)
    cv2.fillPoly(canvas, [np.round(local).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=_SHIFT)
    cov = canvas.reshape(y1 - y0, ss, x1 - x0, ss).mean(axis=(1, 3), dtype=np.float32)
    return x0, y0, cov


def _paint(image: np.ndarray, poly_px: np.ndarray, bgr: tuple[int, int, int]) -> None:
    found = _coverage(poly_px, image.shape[1], image.shape[0])
    if found is None:
        return
    x0, y0, cov = found
    region = image[y0:y0 + cov.shape[0], x0:x0 + cov.shape[1]]
    a = cov[..., None]
    region[...] = region * (1.0 - a) + np.asarray(bgr, np.float32) * a


def _ball_silhouette(camera: PinholeCamera, marker: SceneMarker, corners: int = 96) -> np.ndarray:
    """Projected outline of a ball: the circle where the tangent cone from the camera touches it."""
    c = np.asarray(marker.position_mm, dtype=float)
    eye = camera.center()
    d = c - eye
    dist = float(np.linalg.norm(d))
    r = marker.radius_mm
    if dist <= r:
        raise ValueError("the camera is inside a marker")
    axis = d / dist
    # Tangent circle: centre c - axis * r^2 / dist, radius r * sqrt(1 - r^2 / dist^2).
    centre = c - axis * (r * r / dist)
    radius = r * math.sqrt(1.0 - (r / dist) ** 2)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    t = np.linspace(0.0, 2.0 * math.pi, corners, endpoint=False)
    ring = centre + radius * (np.outer(np.cos(t), u) + np.outer(np.sin(t), v))
    return camera.project(ring)


def render_view(camera: PinholeCamera, scene: Scene, optics: Optics, rng: np.random.Generator) -> np.ndarray:
    """One camera's 8-bit BGR image of the scene."""
    w, h = camera.size
    image: np.ndarray = np.empty((h, w, 3), np.float32)
    image[...] = np.asarray(scene.table_bgr, np.float32)
    # Painter's order: farthest first, so nearer plates and markers cover what is behind them.
    items: list[tuple[float, np.ndarray, tuple[int, int, int]]] = []
    eye = camera.center()
    for obj in scene.objects:
        face = obj.top_face()
        items.append((float(np.linalg.norm(obj.centroid() - eye)), camera.project(face), obj.bgr))
    for marker in scene.markers:
        dist = float(np.linalg.norm(np.asarray(marker.position_mm) - eye)) - marker.radius_mm
        items.append((dist, _ball_silhouette(camera, marker), marker.bgr))
    for _, poly, bgr in sorted(items, key=lambda item: -item[0]):
        _paint(image, poly, bgr)
    if optics.blur_sigma_px > 0:
        image = cv2.GaussianBlur(image, (0, 0), optics.blur_sigma_px)
    gx, gy = optics.gradient
    ramp = (1.0 + gx * (np.arange(w, dtype=np.float32) / max(w - 1, 1) - 0.5))[None, :] * (
        1.0 + gy * (np.arange(h, dtype=np.float32) / max(h - 1, 1) - 0.5))[:, None]
    image *= ramp[..., None]
    if optics.noise_sd > 0:
        image += rng.normal(0.0, optics.noise_sd, image.shape).astype(np.float32)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def _area_centroid(poly: np.ndarray) -> tuple[float, float]:
    c = centred(poly)
    shift = poly[0] - c[0]
    return float(shift[0]), float(shift[1])


def render_stereo(left: PinholeCamera, right: PinholeCamera, scene: Scene, rng: np.random.Generator,
                  optics: Optics | None = None) -> StereoPair:
    """Both images of `scene` and the truth, with one generator (left image's noise first)."""
    optics = optics or Optics()
    left_image = render_view(left, scene, optics, rng)
    right_image = render_view(right, scene, optics, rng)
    objects = tuple(
        ObjectTruth(obj.name, _triple(obj.centroid()), _triple(left.to_camera(obj.centroid())[0]),
                    _area_centroid(left.project(obj.top_face())), _area_centroid(right.project(obj.top_face())),
                    obj.yaw_rad)
        for obj in scene.objects)
    markers = tuple(
        MarkerTruth(m.colour, _triple(np.asarray(m.position_mm)),
                    _pair(left.project(np.asarray([m.position_mm]))[0]),
                    _pair(right.project(np.asarray([m.position_mm]))[0]))
        for m in scene.markers)
    return StereoPair(left_image, right_image, objects, markers)


def _triple(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _pair(v: np.ndarray) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


# -- a station camera -----------------------------------------------------------------------------
@dataclass(eq=False)
class SimStereoCamera:
    """One camera of a simulated stereo pair as a station `Camera` device.

    `scene` returns the scene at the moment of the grab (the world owns it); images are rendered on
    the calling thread and the grab finishes at once, stamped with the station clock.
    """

    name: str
    camera: PinholeCamera
    scene: Callable[[], Scene]
    clock: Clock
    rng: np.random.Generator
    optics: Optics = field(default_factory=Optics)
    _seq: int = field(default=0, init=False)
    _connected: bool = field(default=False, init=False)

    def connect(self, timeout_s: float) -> None:
        self._connected = True

    def close(self) -> None:
        self._connected = False

    def fault(self) -> DeviceFault | None:
        return None if self._connected else DeviceFault(self.name, "not connected", code="not_connected")

    def resolution(self) -> tuple[int, int]:
        return self.camera.size

    def grab(self) -> OpStatus[Frame]:
        if not self._connected:
            return OpStatus.failed(DeviceFault(self.name, "grab before connect", code="no_frame"), "grab")
        self._seq += 1
        image = render_view(self.camera, self.scene(), self.optics, self.rng)
        return OpStatus.finished(Frame(image, self.clock.now(), self.name, self._seq), "grab")


# Simulated only (no real adapter yet): a station names it and runs under --sim.
KIND = DeviceKind("stereo_camera", simulated_as="simulate_camera", provides=(Camera,))
