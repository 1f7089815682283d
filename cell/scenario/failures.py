"""A broken expectation, as the runner reports it: what was expected (and where it is written), what
happened instead, and when, with the signals that matter."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cell.scenario.times import format_time


@dataclass
class Failure:
    expectation: str                 # the expectation as the file says it ("state Held by 9 s")
    where: str                       # FILE:LINE of the expectation (or event)
    message: str                     # what happened instead
    tick: int | None = None          # the tick it broke at (None: checked after the run)
    time: float | None = None
    signals: dict[str, Any] = field(default_factory=dict)

    def headline(self) -> str:
        when = f" at tick {self.tick}, t={format_time(self.time).strip()} s" if self.time is not None else \
            " after the run"
        return f"{self.where}: expected {self.expectation}: {self.message}{when}"

    def lines(self) -> list[str]:
        out = [self.headline()]
        for name, value in self.signals.items():
            out.append(f"    {name} = {_show(value)}")
        return out

    def to_json(self) -> dict[str, Any]:
        return {"expectation": self.expectation, "where": self.where, "message": self.message,
                "tick": self.tick, "time": None if self.time is None else round(self.time, 6),
                "signals": {k: _plain(v) for k, v in self.signals.items()}}


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_show(v) for v in value) + "]" if value else "[]"
    return str(value)


def _plain(value: Any) -> Any:
    if isinstance(value, bool | int | str) or value is None:
        return value
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return str(value)
