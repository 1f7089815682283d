"""Camera frames into the recording without slowing a tick: compressed on a worker thread.

A 1292 x 964 frame takes about 3.5 ms to JPEG-encode, a fifth of a 50 Hz tick. The tick thread only
puts the frame (a reference, no copy) and its overlays into a bounded queue; a worker thread scales
it (``image_scale``), encodes it (``cv2.imencode``, which releases the GIL) and sends it. When the
queue is full the frame is dropped and counted: recording never blocks a tick. A frame must not be
modified after it was published (cameras hand out a new array per grab).

Building the SDK's columns is Python (about 0.3 ms per entity) and holds the GIL, which the tick
thread needs too; the worker gives the GIL up between entities (``time.sleep(0)``), so a tick that
wants it waits for at most one entity's worth of work, not a whole frame's.

Entities per camera role ``CAM`` (the overlays are in the recorded image's pixels, so they line up):

- ``cameras/CAM/image``: `rr.EncodedImage` (``image/jpeg``);
- ``cameras/CAM/overlays/contours`` and ``.../lines`` (`rr.LineStrips2D`), ``.../arrows``
  (`rr.Arrows2D`: principal axes, IBVS error), ``.../circles`` (`rr.Ellipses2D`: holes),
  ``.../points`` (`rr.Points2D`: centroids, laser spots), ``.../labels`` (`rr.Points2D` with labels:
  measured dimensions, verdicts);
- ``cameras/CAM/dropped``: `rr.Scalars`, the count of frames dropped so far (only when it grows).
"""

from __future__ import annotations

import functools
import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import rerun as rr

from cell.recording.columns import send_row
from cell.telemetry import Overlay

log = logging.getLogger("cell.recording")

OVERLAY_KINDS = ("contours", "lines", "arrows", "circles", "points", "labels")


@dataclass
class FrameJob:
    tick: int
    time_s: float
    camera: str
    image: np.ndarray
    overlays: Sequence[Overlay]


class ImagePipeline:
    """The worker thread and its bounded queue. `submit` never blocks; `close` drains and joins."""

    def __init__(self, rec: rr.RecordingStream, *, quality: int = 80, scale: float = 1.0, queue_size: int = 4,
                 every: int = 1, on_drop: Callable[[str, int, int, float], None] | None = None) -> None:
        self.rec = rec
        self.quality = int(quality)
        self.scale = float(scale)
        self.every = max(1, int(every))
        self.on_drop = on_drop
        self._queue: queue.Queue[FrameJob | None] = queue.Queue(maxsize=queue_size)
        self._seen: dict[str, int] = {}
        self._had: dict[str, set[str]] = {}      # overlay kinds sent with a camera's previous frame
        self.dropped: dict[str, int] = {}
        self.written = 0
        self.failed = 0
        self.bytes = 0
        self._thread = threading.Thread(target=self._run, name="cell-recording-images", daemon=True)
        self._thread.start()

    def submit(self, tick: int, time_s: float, camera: str, image: Any, overlays: Sequence[Overlay] = ()) -> bool:
        """Queue a frame for the worker; False when it was skipped (``image_every``) or dropped."""
        seen = self._seen.get(camera, 0)
        self._seen[camera] = seen + 1
        if seen % self.every:
            return False
        if not isinstance(image, np.ndarray) or image.size == 0:
            return False
        try:
            self._queue.put_nowait(FrameJob(tick, time_s, camera, image, tuple(overlays)))
        except queue.Full:
            count = self.dropped.get(camera, 0) + 1
            self.dropped[camera] = count
            if self.on_drop is not None:
                self.on_drop(camera, count, tick, time_s)
            return False
        return True

    def close(self, timeout_s: float = 10.0) -> None:
        """Encode what is queued, then stop the worker (bounded by `timeout_s`)."""
        if not self._thread.is_alive():
            return
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            log.warning("recording: the image worker did not take the stop request within %.0f s", timeout_s)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.warning("recording: the image worker is still encoding after %.0f s", timeout_s)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    # -- worker ---------------------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            job = self._queue.get()
            if job is None:
                return
            try:
                self._write(job)
            except Exception as exc:  # one bad frame must not end the recording of all the others
                self.failed += 1
                log.warning("recording: frame of %s at tick %d not recorded: %s", job.camera, job.tick, exc)

    def _write(self, job: FrameJob) -> None:
        image = to_uint8(job.image)
        scale = self.scale
        if scale != 1.0:
            height, width = image.shape[:2]
            size = (max(1, round(width * scale)), max(1, round(height * scale)))
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            raise ValueError("JPEG encoding failed")
        data = jpeg.tobytes()
        base = f"cameras/{rr.escape_entity_path_part(job.camera)}"
        send_row(self.rec, f"{base}/image", job.tick, job.time_s,
                 rr.EncodedImage.columns(blob=[data], media_type=["image/jpeg"]))
        time.sleep(0)  # let a waiting tick have the GIL (see the module docstring)
        groups = overlay_groups(job.overlays, scale)
        previous = self._had.get(job.camera, set())
        for kind in OVERLAY_KINDS:
            archetype = groups.get(kind)
            if archetype is not None or kind in previous:
                time.sleep(0)
            if archetype is not None:
                send_row(self.rec, f"{base}/overlays/{kind}", job.tick, job.time_s, archetype())
            elif kind in previous:
                # Nothing of this kind on this frame: clear what the previous frame drew.
                send_row(self.rec, f"{base}/overlays/{kind}", job.tick, job.time_s,
                         rr.Clear.columns(is_recursive=[False]))
        self._had[job.camera] = set(groups)
        self.written += 1
        self.bytes += len(data)


def _strips(strips: list[np.ndarray], colours: list[tuple[int, int, int]], names: list[str]) -> Any:
    return rr.LineStrips2D.columns(strips=strips, colors=colours, labels=names).partition([len(strips)])


def to_uint8(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.dtype != np.uint8:
        img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def overlay_groups(overlays: Sequence[Overlay], scale: float) -> dict[str, Callable[[], Any]]:
    """The overlays of one frame, one maker of a rerun column bundle per kind (only kinds present)."""
    strips: dict[str, list[np.ndarray]] = {"contours": [], "lines": []}
    strip_style: dict[str, tuple[list[tuple[int, int, int]], list[str]]] = {"contours": ([], []), "lines": ([], [])}
    arrows: tuple[list[Any], list[Any], list[Any], list[str]] = ([], [], [], [])
    circles: tuple[list[Any], list[Any], list[Any], list[str]] = ([], [], [], [])
    points: tuple[list[Any], list[Any], list[str]] = ([], [], [])
    labels: tuple[list[Any], list[Any], list[str]] = ([], [], [])
    for ov in overlays:
        kind = ov.kind
        pts = np.asarray(ov.points, dtype=np.float64).reshape(-1, 2) * scale if len(ov.points) else None
        if kind in ("contour", "line") and pts is not None and len(pts) >= 2:
            group = "contours" if kind == "contour" else "lines"
            if kind == "contour":
                pts = np.vstack([pts, pts[:1]])   # closed outline
            strips[group].append(pts)
            strip_style[group][0].append(ov.colour)
            strip_style[group][1].append(ov.label)
        elif kind == "arrow" and pts is not None and len(pts) >= 2:
            arrows[0].append(pts[0])
            arrows[1].append(pts[1] - pts[0])
            arrows[2].append(ov.colour)
            arrows[3].append(ov.label)
        elif kind == "circle" and ov.center is not None:
            circles[0].append(np.asarray(ov.center, dtype=np.float64) * scale)
            circles[1].append((ov.radius * scale, ov.radius * scale))
            circles[2].append(ov.colour)
            circles[3].append(ov.label)
        elif kind == "point" and (ov.center is not None or pts is not None):
            centre = np.asarray(ov.center, dtype=np.float64) * scale if ov.center is not None else pts[0]  # type: ignore[index]
            points[0].append(centre)
            points[1].append(ov.colour)
            points[2].append(ov.label)
        elif kind == "text" and ov.center is not None:
            labels[0].append(np.asarray(ov.center, dtype=np.float64) * scale)
            labels[1].append(ov.colour)
            labels[2].append(ov.label)
    # Each kind is built only when it is sent, so the worker can yield the GIL between kinds.
    out: dict[str, Callable[[], Any]] = {}
    for group in ("contours", "lines"):
        if strips[group]:
            colours, names = strip_style[group]
            out[group] = functools.partial(_strips, strips[group], colours, names)
    if arrows[0]:
        out["arrows"] = lambda: rr.Arrows2D.columns(origins=arrows[0], vectors=arrows[1], colors=arrows[2],
                                                    labels=arrows[3]).partition([len(arrows[0])])
    if circles[0]:
        out["circles"] = lambda: rr.Ellipses2D.columns(centers=circles[0], half_sizes=circles[1], colors=circles[2],
                                                       labels=circles[3]).partition([len(circles[0])])
    if points[0]:
        out["points"] = lambda: rr.Points2D.columns(positions=points[0], colors=points[1], labels=points[2],
                                                    radii=[3.0] * len(points[0])).partition([len(points[0])])
    if labels[0]:
        out["labels"] = lambda: rr.Points2D.columns(positions=labels[0], colors=labels[1], labels=labels[2],
                                                    radii=[0.5] * len(labels[0]),
                                                    show_labels=[True] * len(labels[0])).partition([len(labels[0])])
    return out
