"""systemd's notification protocol (sd_notify(3)), spoken with the standard library.

Under a unit with ``Type=notify`` the daemon says ``READY=1`` once it listens and ticks (so
``systemctl start`` returns when the cell is really up), ``STATUS=...`` with the PackML state, and
``STOPPING=1`` on the way out. With ``WatchdogSec=`` it sends ``WATCHDOG=1`` from the tick thread at
half the interval: a tick thread that hangs stops the pings and systemd restarts the daemon (which
comes back in Stopped). Without ``$NOTIFY_SOCKET`` (not under systemd) every call does nothing.

The socket is non-blocking: a notification never waits, and a lost one only costs a status line.
"""

from __future__ import annotations

import contextlib
import os
import socket
from collections.abc import Mapping


class SystemdNotifier:
    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self._address: str | bytes | None = None
        self._socket: socket.socket | None = None
        if address.startswith("@"):
            self._address = b"\0" + address[1:].encode()   # an abstract socket (sd_notify(3))
        elif address.startswith("/"):
            self._address = address
        if self._address is not None:
            self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._socket.setblocking(False)
        self.watchdog_s: float | None = None
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_s = int(usec) / 1e6 / 2.0
        self._next_ping = 0.0

    @property
    def enabled(self) -> bool:
        return self._socket is not None

    def notify(self, *fields: str) -> None:
        if self._socket is None or self._address is None:
            return
        # systemd went away or its queue is full: the next notification tries again.
        with contextlib.suppress(OSError):
            self._socket.sendto("\n".join(fields).encode(), self._address)

    def ready(self, status: str) -> None:
        self.notify("READY=1", f"STATUS={status}", f"MAINPID={os.getpid()}")

    def status(self, status: str) -> None:
        self.notify(f"STATUS={status}")

    def stopping(self) -> None:
        self.notify("STOPPING=1")

    def watchdog(self, now: float) -> None:
        """Ping the watchdog when due; call it from the tick thread (monotonic `now`)."""
        if self.watchdog_s is not None and now >= self._next_ping:
            self._next_ping = now + self.watchdog_s
            self.notify("WATCHDOG=1")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None
