"""What a daemon does when a tick raises: the one station's and the line's alike.

A tick that raises (something no skill, device or world guard turned into an alarm) is logged with its
traceback, once per distinct message, and the daemon ticks on: one bad tick must not stop a cell that
runs for months. Only `MAX_FAILING_TICKS` failing ticks *in a row* end it, with exit code 1, so that the
service manager restarts it (it comes back in Stopped). The plant interfaces' per-tick call (OPC UA,
MQTT) is guarded the same way, without counting: their failure never stops the cell.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

log = logging.getLogger("cell.daemon")

MAX_FAILING_TICKS = 50


class FailingTicks:
    """Runs a daemon's tick body and counts the ticks in a row that raised; `report(what, exc)` logs one
    (`StationController._report_unexpected`: once per distinct message)."""

    def __init__(self, report: Callable[[str, BaseException], None], limit: int = MAX_FAILING_TICKS) -> None:
        self.report = report
        self.limit = limit
        self.in_a_row = 0

    def tick(self, body: Callable[[], None]) -> bool:
        """Run one tick's body; False once `limit` ticks in a row have raised: the daemon exits 1."""
        try:
            body()
        except Exception as exc:
            self.in_a_row += 1
            self.report("the tick", exc)
            if self.in_a_row >= self.limit:
                log.error("the tick failed %d times in a row: exiting, so the service manager restarts the "
                          "daemon (it comes back in Stopped)", self.in_a_row)
                return False
            return True
        self.in_a_row = 0
        return True

    def guarded(self, what: str, call: Callable[[], None]) -> None:
        """Run a per-tick call whose failure is reported and never stops the tick (the plant interfaces)."""
        try:
            call()
        except Exception as exc:
            self.report(what, exc)
