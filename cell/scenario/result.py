"""The result of one scenario run: passed or not, its broken expectations, times, its event log."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cell.scenario.failures import Failure


@dataclass
class ScenarioResult:
    name: str
    path: str
    passed: bool
    failures: list[Failure]
    sim_time_s: float
    wall_time_s: float
    ticks: int
    ended_by: str
    log: list[str] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    records: list[dict[str, Any]] = field(default_factory=list)
    known_failure: str = ""

    @property
    def outcome(self) -> str:
        """pass, fail, or for a scenario with a known failure: xfail (still failing) or xpass (fixed)."""
        if self.known_failure:
            return "xpass" if self.passed else "xfail"
        return "pass" if self.passed else "fail"

    @property
    def ok(self) -> bool:
        """Nothing to look at: it passed, or it still fails as known."""
        return self.outcome in ("pass", "xfail")

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "path": self.path, "passed": self.passed, "outcome": self.outcome,
                "known_failure": self.known_failure or None,
                "sim_time_s": round(self.sim_time_s, 3), "wall_time_s": round(self.wall_time_s, 3),
                "ticks": self.ticks, "ended_by": self.ended_by,
                "failures": [f.to_json() for f in self.failures]}
