"""The scenario's event log: one line per thing that happened, the same on every run of a scenario.

Lines carry the station time and the scenario's tick, never wall time: the station's own events
(state changes, commands, skills' warnings and halts, part fates), every alarm with its class and
code, and the scenario's events as they fire. Some messages of the station quote wall-clock
moments or process ids (the daemon's note about an unclean previous exit); those parts are written
as ``<wall time>`` and ``<pid>``, so two runs of one scenario give identical logs and a test can
compare them. Skills keep wall-clock figures (an image's compute time) out of their events.
"""

from __future__ import annotations

import re

from cell.scenario.times import format_time

_WALL = re.compile(r"\d{4}-\d{2}-\d{2}[ T]\d{2}:\d{2}:\d{2}(\.\d+)?")
_PID = re.compile(r"\bpid \d+")
_RUN = re.compile(r"-\d{8}T\d{6}-\d+(-\d+)?")


def scrub(text: str) -> str:
    """`text` without the parts that differ between two runs of the same scenario."""
    text = _WALL.sub("<wall time>", text)
    return _RUN.sub("-<run>", _PID.sub("pid <pid>", text))


class ScenarioLog:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def add(self, time: float, tick: int, kind: str, source: str, message: str) -> None:
        text = " ".join(scrub(message).split())
        self.lines.append(f"{format_time(time)} {tick:>7} {kind:<8} {source}: {text}")

    def tail(self, count: int) -> list[str]:
        return self.lines[-count:]

    def text(self) -> str:
        return "\n".join(self.lines) + ("\n" if self.lines else "")
