"""Where to put the cup on a part the catalog does not know: found in the flange camera's image.

A part of an unknown shape still has to be carried to the reject bin, so the station grips it by the
rule it uses for catalog parts (`catalog.grip`): at its centroid when the cup fits there, else at the
nearest point where the whole lip rests on material. Here the material is the part's blob in the
image, its holes cut out; a distance transform gives every pixel's clearance.
"""

from __future__ import annotations

import cv2
import numpy as np

from algo.vision.locate import Located
from algo.vision.part_view import min_blob_area_px
from algo.vision.plane import ImagePlane
from algo.vision.segment import segment
from catalog.parts import Catalog


def grip_in_image(image: np.ndarray, found: Located, plane: ImagePlane, catalog: Catalog,
                  need_mm: float) -> tuple[float, float] | None:
    """Image px of the grip point of the part at `found`, or None when the cup fits nowhere on it."""
    seg = segment(image, min_area_px=min_blob_area_px(catalog, plane))
    cx, cy = found.center_px
    inside = [b for b in seg.blobs if cv2.pointPolygonTest(b.outer.reshape(-1, 1, 2).astype(np.int32),
                                                           (float(cx), float(cy)), False) >= 0]
    if not inside:
        return None
    blob = max(inside, key=lambda b: b.area_px)
    x, y, w, h = blob.bbox
    pad = 2
    x0, y0 = max(0, x - pad), max(0, y - pad)
    mask = np.zeros((h + 2 * pad, w + 2 * pad), np.uint8)
    offset = np.array([x0, y0], dtype=np.int32)
    cv2.fillPoly(mask, [(blob.outer - offset).astype(np.int32)], 1)
    if blob.holes:
        cv2.fillPoly(mask, [(hole - offset).astype(np.int32) for hole in blob.holes], 0)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    need_px = need_mm / plane.mm_per_px((float(cx), float(cy)))
    rows, cols = np.nonzero(dist >= need_px)
    if rows.size == 0:
        return None
    px = np.column_stack((cols + x0, rows + y0)).astype(float)
    best = int(np.argmin(np.hypot(px[:, 0] - cx, px[:, 1] - cy)))
    return (float(px[best, 0]), float(px[best, 1]))
