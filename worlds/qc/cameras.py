"""Simulated cameras of the QC cell: the webcam on the flange and the Mako over the backlight.

Both implement `devices.interfaces.Camera` and render with `worlds.imaging.render`, the physics the
vision benchmark uses (exact pixel coverage, blur, uneven light, sensor noise). A grab takes a
picture of the scene as it is at that moment (the world hands the camera a view and the parts in
it) and its status finishes an exposure plus a transfer time later on the station clock. On a
simulated clock the frame is rendered at once, so a run is the same on every machine; on a wall
clock (the daemon running the simulated cell in real time) it is rendered on the camera's own
thread so a tick never waits for it.

``sim_no_frame(n)``: the next `n` grabs get no frame and fail with code ``no_frame`` after the
camera's timeout, as a real camera does when its stream stalls.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from devices.base import Clock, DeviceFault, OpStatus
from devices.interfaces import Frame
from worlds.imaging.render import CameraView, Lighting, Optics, PlacedPart, render

Scene = Callable[[], tuple[CameraView, Sequence[PlacedPart]]]
Renderer = Callable[[CameraView, Sequence[PlacedPart], Lighting, Optics, np.random.Generator], np.ndarray]


@dataclass(frozen=True)
class CameraTiming:
    """How long a grab takes (s): exposure, then the transfer to the PC; and when it gives up."""

    exposure_s: float = 0.02
    transfer_s: float = 0.03
    timeout_s: float = 1.0


class SimCamera:
    """A camera that sees what `scene()` returns at the moment of each grab."""

    def __init__(self, name: str, clock: Clock, scene: Scene, *, lighting: Lighting, optics: Optics,
                 size: tuple[int, int], rng: np.random.Generator, timing: CameraTiming | None = None,
                 renderer: Renderer = render) -> None:
        self.name = name
        self.clock = clock
        self.scene = scene
        self.lighting = lighting
        self.optics = optics
        self.size = size
        self.rng = rng
        self.timing = timing or CameraTiming()
        self.renderer = renderer          # the image model: worlds.imaging.render or worlds.imaging.camera_model
        self._pending: list[tuple[float, OpStatus[Frame], Frame | None]] = []
        self._seq = 0
        self._no_frame = 0
        self._connected = False
        self._worker: _RenderThread | None = None
        self.grabs = 0                    # for tests and benchmarks: grabs asked for

    # -- Device ---------------------------------------------------------------------------------
    def connect(self, timeout_s: float) -> None:
        self._connected = True
        if not self.clock.simulated and self._worker is None:
            self._worker = _RenderThread(self.name)

    def close(self) -> None:
        self._connected = False
        for _, status, _ in self._pending:
            status.set_exception(DeviceFault(self.name, "the camera was closed", code="not_connected"))
        self._pending.clear()
        if self._worker is not None:
            self._worker.stop()
            self._worker = None

    def fault(self) -> DeviceFault | None:
        return None

    # -- Camera ---------------------------------------------------------------------------------
    def resolution(self) -> tuple[int, int]:
        return self.size

    def grab(self) -> OpStatus[Frame]:
        status: OpStatus[Frame] = OpStatus(f"grab {self.name}")
        if not self._connected:
            status.set_exception(DeviceFault(self.name, "not connected", code="not_connected"))
            return status
        self.grabs += 1
        now = self.clock.now()
        if self._no_frame > 0:
            self._no_frame -= 1
            self._pending.append((now + self.timing.timeout_s, status, None))
            return status
        view, parts = self.scene()
        self._seq += 1
        seq = self._seq
        due = now + self.timing.exposure_s + self.timing.transfer_s
        # Noise is drawn here, in grab order, from the camera's own generator: the same on every run.
        noise = np.random.default_rng(self.rng.integers(1 << 62))
        if self._worker is None:
            frame = Frame(self.renderer(view, parts, self.lighting, self.optics, noise), now, self.name, seq)
            self._pending.append((due, status, frame))
        else:
            self._worker.submit(lambda: Frame(self.renderer(view, parts, self.lighting, self.optics, noise), now,
                                              self.name, seq), due, status, self.clock)
        return status

    # -- simulation -----------------------------------------------------------------------------
    def step(self, now: float) -> None:
        if not self._pending:
            return
        keep = []
        for due, status, frame in self._pending:
            if now < due:
                keep.append((due, status, frame))
            elif frame is None:
                status.set_exception(DeviceFault(self.name, f"no frame within {self.timing.timeout_s:g} s",
                                                 code="no_frame"))
            else:
                status.set_finished(frame)
        self._pending = keep

    def sim_no_frame(self, grabs: int = 1) -> None:
        """The next `grabs` grabs get no frame (each fails ``no_frame`` after the timeout)."""
        self._no_frame += max(0, int(grabs))


class _RenderThread:
    """Renders frames off the tick thread (wall-clock runs only) and finishes their statuses."""

    def __init__(self, camera: str) -> None:
        self._jobs: queue.Queue[tuple[Callable[[], Frame], float, OpStatus[Frame], Clock] | None] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name=f"sim camera {camera}", daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], Frame], due: float, status: OpStatus[Frame], clock: Clock) -> None:
        self._jobs.put((job, due, status, clock))

    def stop(self) -> None:
        self._jobs.put(None)
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while True:
            item = self._jobs.get()
            if item is None:
                return
            job, due, status, clock = item
            try:
                frame = job()
            except Exception as exc:  # a rendering bug must not kill the thread silently
                status.set_exception(DeviceFault(frame_name(status), f"render failed: {exc}", code="no_frame"))
                continue
            wait = due - clock.now()
            if wait > 0:
                threading.Event().wait(wait)
            status.set_finished(frame)


def frame_name(status: OpStatus[Frame]) -> str:
    return status.description.removeprefix("grab ")
