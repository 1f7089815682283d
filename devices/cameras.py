"""Cameras for a station: an OpenCV capture device and a folder of saved frames.

`OpenCVCamera` is a USB webcam (the QC station's flange camera, a Savio CAK-01 grabbed "through
the mechanism for capturing system USB interfaces available in OpenCV", paper section 3), a
network stream (a URL) or a video file. Frames are read on a background thread, as the paper's
station does ("the cameras' image acquisition processes ... are launched as independent threads",
section 3), so `grab()` only registers interest in the next frame and never blocks a tick; a grab
that sees no new frame within the camera's timeout fails with code ``no_frame`` and the camera's
name. A device that is not plugged in fails `connect` with code ``absent``.

`ImageFolderCamera` replays saved frames in name order, for trying the vision on real pictures
without the cell.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from devices.base import Clock, DeviceFault, OpStatus
from devices.factory import BuildContext
from devices.interfaces import Camera, Frame
from devices.kinds import DeviceKind

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class _GrabQueue:
    """Grabs waiting for a frame, and the thread that fails the ones past their deadline."""

    def __init__(self, camera: str, timeout_s: float) -> None:
        self.camera = camera
        self.timeout_s = timeout_s
        self._cond = threading.Condition()
        self._waiting: list[tuple[float, int, OpStatus[Frame]]] = []
        self._closed = False
        self._thread = threading.Thread(target=self._watch, name=f"camera {camera} deadlines", daemon=True)
        self._thread.start()

    def add(self, status: OpStatus[Frame], after_seq: int) -> None:
        with self._cond:
            if self._closed:
                status.set_exception(DeviceFault(self.camera, "the camera is closed", code="not_connected"))
                return
            self._waiting.append((time.monotonic() + self.timeout_s, after_seq, status))
            self._cond.notify()

    def deliver(self, frame: Frame) -> None:
        with self._cond:
            ready = [s for _, after, s in self._waiting if frame.seq > after]
            self._waiting = [w for w in self._waiting if frame.seq <= w[1]]
        for status in ready:
            status.set_finished(frame)

    def fail_all(self, fault: DeviceFault) -> None:
        with self._cond:
            waiting, self._waiting = self._waiting, []
        for _, _, status in waiting:
            status.set_exception(fault)

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(1.0)
        self.fail_all(DeviceFault(self.camera, "the camera was closed", code="not_connected"))

    def _watch(self) -> None:
        with self._cond:
            while not self._closed:
                now = time.monotonic()
                late = [w for w in self._waiting if w[0] <= now]
                if late:
                    self._waiting = [w for w in self._waiting if w[0] > now]
                    self._cond.release()
                    try:
                        for _, _, status in late:
                            status.set_exception(DeviceFault(
                                self.camera, f"no frame within {self.timeout_s:g} s", code="no_frame"))
                    finally:
                        self._cond.acquire()
                    continue
                nearest = min((w[0] for w in self._waiting), default=now + 1.0)
                self._cond.wait(max(0.001, nearest - now))


class OpenCVCamera:
    """`devices.interfaces.Camera` over `cv2.VideoCapture`: a device index, a stream URL or a file."""

    def __init__(self, name: str, source: int | str, clock: Clock, *, width: int | None = None,
                 height: int | None = None, fps: float | None = None, exposure: float | None = None,
                 auto_exposure: bool | None = None, mono: bool = False, timeout_s: float = 1.0) -> None:
        self.name = name
        self.source = source
        self.clock = clock
        self.requested = {"width": width, "height": height, "fps": fps, "exposure": exposure,
                          "auto_exposure": auto_exposure}
        self.mono = mono
        self.timeout_s = timeout_s
        self.applied: dict[str, Any] = {}    # what the driver reports after the settings were sent
        self.ignored: list[str] = []         # settings the driver did not take
        self._capture: Any = None
        self._size = (0, 0)
        self._seq = 0
        self._latest: Frame | None = None
        self._fault: DeviceFault | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._grabs: _GrabQueue | None = None
        self._file_period = 0.0

    # -- Device ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        self.close()
        self._fault = None
        self._stop = threading.Event()
        self._check_present()
        capture = self._open(timeout_s)
        self._apply_settings(capture)
        ok, image = capture.read()
        if not ok or image is None:
            capture.release()
            raise DeviceFault(self.name, f"{self._describe()} opened but gave no frame", code="no_frame")
        self._size = (int(image.shape[1]), int(image.shape[0]))
        self._capture = capture
        self._grabs = _GrabQueue(self.name, self.timeout_s)
        self._publish(image)
        self._thread = threading.Thread(target=self._run, name=f"camera {self.name}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the capture thread (it releases the device; a read stuck in the driver ends it later)."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(2.0)
        if self._grabs is not None:
            self._grabs.close()
            self._grabs = None
        self._capture = None

    def fault(self) -> DeviceFault | None:
        if self._fault is not None:
            return self._fault
        if self._thread is None:
            return DeviceFault(self.name, "not connected", code="not_connected")
        return None

    # -- Camera ---------------------------------------------------------------------------------
    def resolution(self) -> tuple[int, int]:
        return self._size

    def grab(self) -> OpStatus[Frame]:
        status: OpStatus[Frame] = OpStatus(f"grab {self.name}")
        fault = self.fault()
        if fault is not None or self._grabs is None:
            status.set_exception(fault or DeviceFault(self.name, "not connected", code="not_connected"))
            return status
        self._grabs.add(status, self._seq)
        return status

    def latest(self) -> Frame | None:
        """The newest frame already captured (for a live view), or None."""
        return self._latest

    # -- internals ------------------------------------------------------------------------------
    def _describe(self) -> str:
        return f"camera index {self.source}" if isinstance(self.source, int) else f"camera source {self.source!r}"

    def _check_present(self) -> None:
        if isinstance(self.source, int) and sys.platform.startswith("linux"):
            node = Path(f"/dev/video{self.source}")
            if not node.exists():
                raise DeviceFault(self.name, f"no camera at index {self.source}: {node} does not exist "
                                             "(not plugged in?)", code="absent")
        elif isinstance(self.source, str) and "://" not in self.source and not Path(self.source).exists():
            raise DeviceFault(self.name, f"no camera source {self.source!r}: the file does not exist",
                              code="absent")

    def _open(self, timeout_s: float) -> Any:
        ms = int(max(0.1, timeout_s) * 1000)
        holder: list[Any] = []

        def opener() -> None:
            if isinstance(self.source, int):
                holder.append(cv2.VideoCapture(self.source))
            else:
                # FFmpeg honours open/read timeouts, so a dead stream URL cannot block for long.
                holder.append(cv2.VideoCapture(self.source, cv2.CAP_FFMPEG,
                                               [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms,
                                                cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]))

        thread = threading.Thread(target=opener, name=f"camera {self.name} open", daemon=True)
        thread.start()
        thread.join(timeout_s)
        if thread.is_alive() or not holder:
            raise DeviceFault(self.name, f"{self._describe()} did not open within {timeout_s:g} s", code="timeout")
        capture = holder[0]
        if not capture.isOpened():
            capture.release()
            raise DeviceFault(self.name, f"could not open {self._describe()} (unplugged, in use by another "
                                         "program, or not a camera)", code="absent")
        return capture

    def _apply_settings(self, capture: Any) -> None:
        props = {"width": cv2.CAP_PROP_FRAME_WIDTH, "height": cv2.CAP_PROP_FRAME_HEIGHT,
                 "fps": cv2.CAP_PROP_FPS, "exposure": cv2.CAP_PROP_EXPOSURE}
        auto = self.requested["auto_exposure"]
        # V4L2 convention: 3 = aperture priority (auto), 1 = manual.
        if auto is not None and not capture.set(cv2.CAP_PROP_AUTO_EXPOSURE, 3 if auto else 1):
            self.ignored.append("auto_exposure")
        for key, prop in props.items():
            value = self.requested[key]
            if value is None:
                continue
            accepted = capture.set(prop, float(value))
            actual = capture.get(prop)
            self.applied[key] = actual
            if not accepted or (actual > 0 and not math.isclose(actual, float(value), rel_tol=0.02)):
                self.ignored.append(key)
        fps = capture.get(cv2.CAP_PROP_FPS)
        self._file_period = 1.0 / fps if isinstance(self.source, str) and "://" not in self.source and fps > 0 \
            else 0.0

    def _publish(self, image: np.ndarray) -> None:
        if self.mono and image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        self._seq += 1
        frame = Frame(image=image, timestamp=self.clock.now(), camera=self.name, seq=self._seq)
        self._latest = frame
        if self._grabs is not None:
            self._grabs.deliver(frame)

    def _run(self) -> None:
        capture = self._capture
        failures = 0
        try:
            while not self._stop.is_set():
                started = time.monotonic()
                ok, image = capture.read()
                if self._stop.is_set():
                    break
                if not ok or image is None:
                    failures += 1
                    if failures >= 3:
                        self._fault = DeviceFault(self.name, f"{self._describe()} stopped delivering frames "
                                                             "(unplugged, or the stream ended)", code="no_frame")
                        if self._grabs is not None:
                            self._grabs.fail_all(self._fault)
                        return
                    time.sleep(0.05)
                    continue
                failures = 0
                self._publish(image)
                if self._file_period:
                    # A video file plays at its own frame rate, like a camera would deliver it.
                    self._stop.wait(max(0.0, self._file_period - (time.monotonic() - started)))
        finally:
            capture.release()


class ImageFolderCamera:
    """Replays the images of a folder in name order, one per grab (``loop``: start over at the end)."""

    def __init__(self, name: str, folder: str | Path, clock: Clock, *, pattern: str = "*",
                 loop: bool = True, mono: bool = False) -> None:
        self.name = name
        self.folder = Path(folder)
        self.clock = clock
        self.pattern = pattern
        self.loop = loop
        self.mono = mono
        self.files: list[Path] = []
        self._next = 0
        self._seq = 0
        self._size = (0, 0)
        self._cond = threading.Condition()
        self._queue: list[OpStatus[Frame]] = []
        self._closed = True
        self._thread: threading.Thread | None = None

    def connect(self, timeout_s: float) -> None:
        self.close()
        if not self.folder.is_dir():
            raise DeviceFault(self.name, f"image folder {self.folder} does not exist", code="absent")
        self.files = sorted(p for p in self.folder.glob(self.pattern)
                            if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise DeviceFault(self.name, f"no images ({', '.join(IMAGE_SUFFIXES)}) matching {self.pattern!r} "
                                         f"in {self.folder}", code="no_frame")
        first = self._load(self.files[0])
        self._size = (int(first.shape[1]), int(first.shape[0]))
        self._next = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"camera {self.name}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            queue, self._queue = self._queue, []
            self._cond.notify()
        for status in queue:
            status.set_exception(DeviceFault(self.name, "the camera was closed", code="not_connected"))
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None

    def fault(self) -> DeviceFault | None:
        if self._thread is None:
            return DeviceFault(self.name, "not connected", code="not_connected")
        return None

    def resolution(self) -> tuple[int, int]:
        return self._size

    def grab(self) -> OpStatus[Frame]:
        """The next image; decoding happens on the camera's thread, not the caller's."""
        status: OpStatus[Frame] = OpStatus(f"grab {self.name}")
        with self._cond:
            if self._closed:
                status.set_exception(DeviceFault(self.name, "not connected", code="not_connected"))
                return status
            self._queue.append(status)
            self._cond.notify()
        return status

    def remaining(self) -> int:
        return len(self.files) - self._next

    def _load(self, path: Path) -> np.ndarray:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE if self.mono else cv2.IMREAD_COLOR)
        if image is None:
            raise DeviceFault(self.name, f"cannot read image {path}", code="no_frame")
        return image

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._closed:
                    self._cond.wait()
                if self._closed:
                    return
                status = self._queue.pop(0)
            if self._next >= len(self.files):
                if not self.loop:
                    status.set_exception(DeviceFault(self.name, f"all {len(self.files)} images of "
                                                                f"{self.folder} were replayed", code="no_frame"))
                    continue
                self._next = 0
            path = self.files[self._next]
            self._next += 1
            try:
                image = self._load(path)
            except DeviceFault as fault:
                status.set_exception(fault)
                continue
            self._seq += 1
            status.set_finished(Frame(image=image, timestamp=self.clock.now(), camera=self.name, seq=self._seq))


def _source(params: Any) -> int | str:
    has_index, has_url = "index" in params, "url" in params
    if has_index == has_url:
        raise params.error(None, "give exactly one of 'index' (a device number) or 'url' (a stream URL "
                                 "or a video file)")
    if has_index:
        return int(params.get_int("index", min=0))
    url = params.get_str("url")
    if not url.strip():
        raise params.error("url", "expected a stream URL or a file path, got an empty string")
    return str(url)


def build_opencv(ctx: BuildContext) -> OpenCVCamera:
    """Factory for ``kind = "opencv"``.

    Keys: ``index`` (device number) or ``url`` (stream URL or video file, relative paths from the
    station folder), ``width``, ``height`` (px), ``fps``, ``exposure`` (driver units),
    ``auto_exposure``, ``mono``, ``timeout_s`` (a grab without a frame in this time fails).
    """
    p = ctx.params
    source = _source(p)
    if isinstance(source, str) and "://" not in source and not Path(source).is_absolute():
        source = str(ctx.station_dir / source)
    camera = OpenCVCamera(
        ctx.role, source, ctx.clock,
        width=p.get_int("width", None, min=1), height=p.get_int("height", None, min=1),
        fps=p.get_float("fps", None, positive=True), exposure=p.get_float("exposure", None),
        auto_exposure=p.get_bool("auto_exposure", None), mono=p.get_bool("mono", False),
        timeout_s=p.get_float("timeout_s", 1.0, positive=True))
    p.finish()
    return camera


def build_image_folder(ctx: BuildContext) -> ImageFolderCamera:
    """Factory for ``kind = "image_folder"``: keys ``path`` (folder, from the station folder),
    ``pattern`` (glob, default every image), ``loop`` (default true), ``mono``."""
    p = ctx.params
    camera = ImageFolderCamera(ctx.role, p.get_path("path", base=ctx.station_dir), ctx.clock,
                               pattern=p.get_str("pattern", "*"), loop=p.get_bool("loop", True),
                               mono=p.get_bool("mono", False))
    p.finish()
    return camera


OPENCV = DeviceKind("opencv", build=build_opencv, simulated_as="simulate_camera", provides=(Camera,))
IMAGE_FOLDER = DeviceKind("image_folder", build=build_image_folder, simulated_as="simulate_camera", provides=(Camera,))
