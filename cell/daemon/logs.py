"""The daemon's log lines: one per event on stderr, with journald's priority prefixes under systemd.

Both the daemon and its control API's process (`cell.daemon.http_process`) log this way, to the same
stderr.
"""

from __future__ import annotations

import logging
import os
import sys
from typing import Any, ClassVar


def configure_logging(*, verbose: bool) -> None:
    """One line per event on stderr; journald's priority prefixes when stderr is the journal."""
    handler = logging.StreamHandler(sys.stderr)
    if os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(_JournalFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s.%(msecs)03d %(levelname)s %(message)s",
                                               datefmt="%Y-%m-%d %H:%M:%S"))
    root = logging.getLogger("cell")
    root.handlers[:] = [handler]
    root.setLevel(logging.DEBUG if verbose else logging.INFO)
    root.propagate = False


class _JournalFormatter(logging.Formatter):
    # sd-daemon(3): "<N>" at the start of a line sets its syslog priority; journald adds the time.
    _PRIORITY: ClassVar[dict[int, int]] = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4,
                                           logging.ERROR: 3, logging.CRITICAL: 2}

    def format(self, record: logging.LogRecord) -> str:
        return f"<{self._PRIORITY.get(record.levelno, 6)}>{super().format(record)}"


class StationLog(logging.LoggerAdapter):
    """The daemon's log with the station's name before each line (``ur5: alarm #3 ...``): a line
    daemon's stations share one log, so each line says whose it is. Without a name, the lines as
    a station daemon writes them."""

    def process(self, msg: object, kwargs: Any) -> tuple[object, Any]:
        name = (self.extra or {}).get("name")
        return (f"{name}: {msg}" if name else msg), kwargs


def station_log(name: str | None) -> StationLog:
    return StationLog(logging.getLogger("cell.daemon"), {"name": name})
