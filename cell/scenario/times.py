"""Times in scenario files: when an event happens, how long a window is, how long a run may take.

A time is a number of seconds (``2.5``) or a string with a unit: ``"250 ms"``, ``"2.5 s"``,
``"1.5 min"``. Times are on the station clock (simulated seconds), never wall time. Anything else is
a malformed time, reported with the file and line of the key.
"""

from __future__ import annotations

import math
import re
from typing import Any

_TEXT = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*(ms|s|min)?\s*$")
_UNITS = {"ms": 0.001, "s": 1.0, "min": 60.0, None: 1.0}

# Events and windows are compared with the tick times of a fixed-step clock (k * step): a time written
# as 5.3 s must match the tick at 265 * 0.02 s, which floating point puts a hair above or below it.
EPS_S = 1e-9


class TimeError(ValueError):
    """A value that is not a time; the message says what a time looks like."""


def parse_time(value: Any) -> float:
    """Seconds from a number or a ``"N ms|s|min"`` string; `TimeError` for anything else."""
    if isinstance(value, bool):
        raise TimeError(f"expected a time such as 2.5, \"250 ms\" or \"3 s\", got {value!r}")
    if isinstance(value, int | float):
        seconds = float(value)
    elif isinstance(value, str):
        match = _TEXT.match(value)
        if match is None:
            raise TimeError(f"malformed time {value!r}: write seconds (2.5) or a number and a unit "
                            "(\"250 ms\", \"2.5 s\", \"1 min\")")
        seconds = float(match.group(1)) * _UNITS[match.group(2)]
    else:
        raise TimeError(f"expected a time such as 2.5, \"250 ms\" or \"3 s\", got {type(value).__name__}")
    if not math.isfinite(seconds):
        raise TimeError(f"a time must be finite, got {value!r}")
    if seconds < 0:
        raise TimeError(f"a time cannot be negative, got {value!r}")
    return seconds


def format_time(seconds: float) -> str:
    """The fixed-width text of a station time in logs and reports (ms resolution, always the same)."""
    return f"{seconds:8.3f}"
