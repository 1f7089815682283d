"""A test-only line world for the line daemon's tests: the zone line (`worlds.line.world`) with two more
hooks on each station's view of it, reached as ``{"station": KEY, "device": "world", "hook": ...}``:

- ``sim_fail_steps(count)``: the line's next `count` world steps raise (a fault no guard turns into an
  alarm, so the daemon's tick raises);
- ``sim_holds_part()``: whether this station's gripper holds a part now (the line's status shows no world).

Registered in ``cell.worlds`` by the ``daemon_test_skills-1.0.dist-info`` next to this file.
"""

from __future__ import annotations

from typing import Any

from devices.factory import World, WorldContext
from worlds.line.world import StationView, ZoneLineWorld


class HookedStationView(StationView):
    line: HookedZoneLine

    def sim_fail_steps(self, count: int) -> int:
        self.line.failing_steps = int(count)
        return self.line.failing_steps

    def sim_holds_part(self) -> bool:
        return bool(self.line._at(f"gripper:{self.station}"))


class HookedZoneLine(ZoneLineWorld):
    def __init__(self, ctx: WorldContext) -> None:
        super().__init__(ctx)
        self.failing_steps = 0

    def station_world(self, station: str) -> World:
        view = self._views.get(station)
        if view is None:
            view = self._views[station] = HookedStationView(self, station)
        return view

    def step(self, now: float) -> None:
        if self.failing_steps > 0:
            self.failing_steps -= 1
            raise RuntimeError("test world: this step raises")
        super().step(now)


def build(ctx: WorldContext) -> Any:
    return HookedZoneLine(ctx)
