"""Locating parts in the picking zone from the flange camera: which part, where, turned how far.

Seed 004, section 2, first vision sequence (steps 1-5): threshold, external contours, size filter,
Hu-moment match against the catalog, centroid and orientation from the first- and second-order
moments. Here the outline behind the moments is sub-pixel and rebuilt with sharp corners, the
orientation is the major principal axis turned onto the part's drawn direction by the registered
drawing, so it is defined over the full turn wherever the outline or the hole pattern is
asymmetric (and modulo 360/k degrees for a part with k-fold symmetry), and every part in the image
is reported. Positions are the area centroid of the outline in the plane's mm (with a plain scale:
from the image's top-left corner, x right, y down), angles from the plane's +x toward its +y.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from algo.vision.part_view import PartView, min_blob_area_px, reported_angle, view_part
from algo.vision.plane import ImagePlane
from algo.vision.segment import segment
from catalog.parts import Catalog


@dataclass(frozen=True, eq=False)
class Located:
    """One part found by the flange camera."""

    part: str | None              # None: a blob no catalog part fits
    x_mm: float
    y_mm: float
    angle_deg: float
    score: float                  # 0..1, shape similarity to the catalog part (0 for an unknown one)
    # For drawing:
    center_px: tuple[float, float] = (0.0, 0.0)
    angle_image_deg: float = 0.0
    outline_px: np.ndarray | None = field(default=None, repr=False)
    length_px: float = 0.0        # half the width along the reported axis, for drawing the axes

    def to_json(self) -> dict[str, Any]:
        return {"part": self.part, "x_mm": round(self.x_mm, 4), "y_mm": round(self.y_mm, 4),
                "angle_deg": round(self.angle_deg, 3), "score": round(self.score, 4)}


@dataclass(frozen=True, eq=False)
class LocateResult:
    """Everything one locate call found, in image order (top to bottom, then left to right)."""

    parts: tuple[Located, ...]

    def to_json(self) -> dict[str, Any]:
        return {"parts": [p.to_json() for p in self.parts]}


def locate(image: np.ndarray, catalog: Catalog, plane: ImagePlane) -> LocateResult:
    """Every part lying wholly in view, recognised against `catalog` where possible."""
    seg = segment(image, min_area_px=min_blob_area_px(catalog, plane))
    found: list[Located] = []
    for blob in seg.blobs:
        if blob.touches_border:
            continue                      # cut by the image edge: neither its centroid nor its shape is known
        view = view_part(seg.gray, blob, plane, catalog, measuring=False)
        if view is not None:
            found.append(_located(view, plane))
    found.sort(key=lambda p: (round(p.center_px[1] / 8.0), p.center_px[0]))
    return LocateResult(tuple(found))


def _located(view: PartView, plane: ImagePlane) -> Located:
    at = plane.plane_from_top_view(np.array([view.centroid_mm]))[0]
    centre_px = plane.to_image(at[None, :])[0]
    outline_px = plane.from_top_view(view.outline_mm)
    scale = plane.mm_per_px((float(centre_px[0]), float(centre_px[1])))
    return Located(
        part=view.part,
        x_mm=float(at[0]),
        y_mm=float(at[1]),
        angle_deg=reported_angle(view, plane, in_image=False),
        score=view.match.score if view.match.spec is not None else 0.0,
        center_px=(float(centre_px[0]), float(centre_px[1])),
        angle_image_deg=reported_angle(view, plane, in_image=True),
        outline_px=outline_px,
        length_px=0.5 * view.width_mm / scale,
    )
