"""Reconnecting a device whose link was lost, when the operator asks for the way back.

A lost link (the cable pulled, a controller that stopped answering) stands until ``connect()`` is
called again: adapters never reconnect behind the station's back (a robot that silently came back
mid-recovery would surprise the person at the cell). So a command toward production (Clear, Reset,
...) refused for such a fault starts one reconnect attempt per device, on a thread of its own (a
real UR connect starts a worker and takes seconds; the tick goes on), and the refusal says so. Once
the health poll sees the fault gone, the same command is accepted. Each attempt is bounded by the
daemon's connect timeout.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping

from devices.base import Device

# The fault codes of a link that is gone (the UR adapter's and the simulators'): a connect can mend them.
LINK_CODES = frozenset({"link_lost", "stale", "timeout", "not_connected"})


class Reconnector:
    """One connect attempt at a time per device; results are collected for the tick thread to log."""

    def __init__(self, devices: Mapping[str, Device], timeout_s: float) -> None:
        self._devices = dict(devices)
        self.timeout_s = timeout_s
        self._lock = threading.Lock()
        self._running: dict[str, threading.Thread] = {}
        self._results: list[tuple[str, str]] = []

    def start(self, role: str) -> bool:
        """Start reconnecting `role` unless an attempt already runs; True when one runs now."""
        device = self._devices.get(role)
        if device is None:
            return False
        with self._lock:
            if role in self._running:
                return True
            thread = threading.Thread(target=self._attempt, args=(role, device), name=f"reconnect {role}",
                                      daemon=True)
            self._running[role] = thread
        thread.start()
        return True

    def _attempt(self, role: str, device: Device) -> None:
        try:
            device.connect(self.timeout_s)
            outcome = "reconnected"
        except Exception as exc:   # a failed attempt is reported; the operator may ask again
            outcome = f"reconnect failed: {exc}"
        with self._lock:
            self._results.append((role, outcome))
            self._running.pop(role, None)

    def drain(self) -> list[tuple[str, str]]:
        """(role, outcome) of the attempts that ended since the last call."""
        with self._lock:
            results, self._results = self._results, []
        return results

    def close(self, wait_s: float = 1.0) -> None:
        """Wait (bounded) for attempts still running; they are daemon threads and end with their timeout."""
        with self._lock:
            threads = list(self._running.values())
        for thread in threads:
            thread.join(wait_s)
