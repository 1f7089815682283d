"""A null-modem cable between two pseudo-terminals, with a seam for line faults.

Two `os.openpty()` pairs are bridged by one thread: whatever is written to ``port_a`` arrives on
``port_b`` and back. Both ends are real ``/dev/pts/N`` paths, so the adapter under test and the
simulated controller each open their end with pyserial (or pymodbus) exactly as they would open a
USB-RS485 dongle, and the real serial code runs in tests (the transport seam of pymodbus' `NullModem`,
on a real tty).

Faults are injected on the wire, not in the code under test:
- ``delay_s``: extra latency per direction;
- ``baud``: throttle to the line time of a real UART (10 bits per byte: start, 8 data, stop);
- ``manipulator``: a callable ``(direction, data) -> data`` that may drop, corrupt or split bytes;
  ``direction`` is ``"a>b"`` or ``"b>a"``;
- ``silence(direction)``: swallow everything in that direction until `restore()`.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import select
import termios
import threading
import time
import tty
from collections.abc import Callable

Manipulator = Callable[[str, bytes], bytes]

_BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit


class NullModem:
    """Bridge two ptys; use as a context manager or call `close()`."""

    def __init__(self, *, baud: int | None = None, delay_s: float = 0.0,
                 manipulator: Manipulator | None = None) -> None:
        self.baud = baud
        self.delay_s = {"a>b": delay_s, "b>a": delay_s}
        self.manipulator = manipulator
        self._silent: set[str] = set()
        self._masters: dict[str, int] = {}
        self._slaves: dict[str, int] = {}
        for end in ("a", "b"):
            master, slave = os.openpty()
            tty.setraw(slave, termios.TCSANOW)
            os.set_blocking(master, False)
            self._masters[end] = master
            self._slaves[end] = slave   # kept open: a pty master reads EIO while no slave is open
        self.port_a = os.ttyname(self._slaves["a"])
        self.port_b = os.ttyname(self._slaves["b"])
        self.bytes_carried = {"a>b": 0, "b>a": 0}
        self._queue: list[tuple[float, int, str, bytes]] = []
        self._line_free = {"a>b": 0.0, "b>a": 0.0}
        self._seq = 0
        self._lock = threading.Lock()
        self._stop_r, self._stop_w = os.pipe()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=f"nullmodem {self.port_a}<->{self.port_b}",
                                        daemon=True)
        self._thread.start()

    # -- fault controls ---------------------------------------------------------------------------
    def silence(self, direction: str = "b>a") -> None:
        with self._lock:
            self._silent.add(direction)

    def restore(self) -> None:
        with self._lock:
            self._silent.clear()

    # -- lifecycle --------------------------------------------------------------------------------
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        os.write(self._stop_w, b"x")
        self._thread.join(timeout=2.0)
        for fd in (*self._masters.values(), *self._slaves.values(), self._stop_r, self._stop_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> NullModem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- the bridge ---------------------------------------------------------------------------------
    def _run(self) -> None:
        sources = {self._masters["a"]: "a>b", self._masters["b"]: "b>a"}
        targets = {"a>b": self._masters["b"], "b>a": self._masters["a"]}
        while True:
            timeout = None
            with self._lock:
                if self._queue:
                    timeout = max(0.0, self._queue[0][0] - time.monotonic())
            readable, _, _ = select.select([*sources, self._stop_r], [], [], timeout)
            if self._stop_r in readable:
                return
            for fd in readable:
                try:
                    data = os.read(fd, 4096)
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:
                    data = b""
                if data:
                    self._accept(sources[fd], data)
            self._deliver(targets)

    def _accept(self, direction: str, data: bytes) -> None:
        with self._lock:
            if direction in self._silent:
                return
            manipulator = self.manipulator
        if manipulator is not None:
            data = manipulator(direction, data)
            if not data:
                return
        now = time.monotonic()
        with self._lock:
            release = now + self.delay_s[direction]
            if self.baud:
                start = max(release, self._line_free[direction])
                release = start + len(data) * _BITS_PER_BYTE / self.baud
                self._line_free[direction] = release
            self._seq += 1
            heapq.heappush(self._queue, (release, self._seq, direction, data))

    def _deliver(self, targets: dict[str, int]) -> None:
        now = time.monotonic()
        while True:
            with self._lock:
                if not self._queue or self._queue[0][0] > now:
                    return
                _, _, direction, data = heapq.heappop(self._queue)
            try:
                os.write(targets[direction], data)
                self.bytes_carried[direction] += len(data)
            except OSError:
                pass  # the far end's buffer is full or closed: a real cable loses the bytes too
