"""What ``/api/status`` of a line daemon says: each station as a station daemon describes itself, and
the line's own figures.

The shape extends the single station's: the line's ``state`` (the one every station is in, else each
station's), ``state_number`` (None while they differ), ``allowed`` (the commands every station takes
now: a line-level command), ``alarms`` (every station's, each naming its station), ``counters`` and
``oee`` of the line, and under ``stations`` one entry per station with the fields a station daemon's
status has for it (state, allowed, tree, causes, alarms, counters, last part, ``oee`` and ``production``,
reload); ``tree``, ``reload`` and ``causes`` at the top are the stations' (key -> running tree and
active node, key -> reload status, "KEY: cause"), so the live stream (`cell.daemon.status_stream`,
which watches those keys) pushes a change of any station at once. The page (`cell/daemon/page`) and
``cell ctl status`` read both shapes.

The line's part counters are its *output* station's (``[line] output``, else the last station): the
parts that left the line. The line's OEE is `cell.line.oee.line_oee` over the stations' own figures
(ISO 22400-2 per station as `cell.daemon.oee` reckons them; for the line: availability = least
production time over most planned time, effectiveness of the output against the slowest station's
ideal cycle, quality = the rolled yield).
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING, Any

from cell.daemon.controller import RESTING_STATES
from cell.daemon.station_parts import station_parts
from cell.lifecycle import Command
from cell.lifecycle import PackMLState as S
from cell.line.oee import UnitTimes, line_oee

if TYPE_CHECKING:
    from cell.daemon.counters import PartCounters
    from cell.daemon.line_controller import StationUnderLifecycle

EVENTS_SHOWN = 30
# In the order the reload docs name them (cell.daemon.reload).
RESTING = ", ".join(s.name for s in (S.Stopped, S.Idle, S.Held, S.Aborted) if s in RESTING_STATES)
# Left out of a station's entry: the line page draws no tree, the world is one for the whole line (it
# would be here once per station), and the station's version is the line snapshot's business.
_NOT_IN_ENTRY = frozenset({"tree", "world", "debugger", "version"})


def reload_entry(one: StationUnderLifecycle) -> dict[str, Any] | None:
    """The station's reload status, and why a valid new version waits (its state is not a resting one)."""
    watcher = one.controller.reload
    if watcher is None:
        return None
    status = watcher.status()
    state = one.controller.lifecycle.state
    pending = status.get("pending")
    status["waiting"] = (f"{one.key} is in {state.name}: version {pending['version']} applies when it rests "
                         f"({RESTING})" if pending and state not in RESTING_STATES else None)
    return status


def station_part(one: StationUnderLifecycle, counters: PartCounters | None, wall_origin: float
                 ) -> dict[str, Any]:
    """What the line daemon adds to one station's snapshot (on the tick thread, with the rest of it):
    the parts a station daemon adds, every alarm naming the station, and its reload status."""
    return {**station_parts(one.controller, counters, wall_origin, key=one.key),
            "key": one.key, "station": one.station.config.name, "reload": reload_entry(one)}


def station_entry(snapshot: dict[str, Any]) -> dict[str, Any]:
    """One station's entry under ``stations``, from its controller's snapshot."""
    tree = {k: v for k, v in (snapshot.get("tree") or {}).items() if k != "live"}
    return {**{k: v for k, v in snapshot.items() if k not in _NOT_IN_ENTRY}, "tree": tree}


def line_view(stations: dict[str, dict[str, Any]], output: str) -> dict[str, Any]:
    """The line's part of its status from its stations' entries (their ``events`` merged into the line's)."""
    events = line_events(stations)
    stations = {key: {k: v for k, v in entry.items() if k != "events"} for key, entry in stations.items()}
    states = {entry.get("state") for entry in stations.values()}
    only = states.pop() if len(states) == 1 else None
    common = S[only] if isinstance(only, str) else None
    allowed = set.intersection(*(set(e.get("allowed") or []) for e in stations.values())) if stations else set()
    return {
        "state": common.name if common is not None else
        ", ".join(f"{key} {entry.get('state')}" for key, entry in stations.items()),
        "state_number": common.value if common is not None else None,
        "allowed": [c.name for c in Command if c.name in allowed],
        "stations": stations,
        "alarms": [a for entry in stations.values() for a in entry.get("alarms") or []],
        "shelved": [a for entry in stations.values() for a in entry.get("shelved") or []],
        **line_figures(stations, output),
        "events": events,
        # Each station's running tree and active node, reload status and causes, also at the top:
        # the live stream pushes at once when one of its watched keys changes (status_body.WATCHED).
        "tree": {k: {"running": e["tree"].get("running"), "active": e["tree"].get("active")}
                 for k, e in stations.items()},
        "reload": {k: e.get("reload") for k, e in stations.items()},
        "causes": [f"{k}: {cause}" for k, e in stations.items() for cause in e.get("causes") or []],
    }


class LineSnapshot:
    """The line's snapshot: taken on the tick thread once every station has ticked, from each station's
    own (`StationController.snapshot`), so one status read is one line tick boundary. A new version
    whenever a station's snapshot has one; other threads read it with `get()`."""

    def __init__(self, stations: list[StationUnderLifecycle], output: str) -> None:
        self.stations = stations
        self.output = output
        self._lock = threading.Lock()
        self._of: tuple[Any, ...] | None = None
        self._version = 0
        self._snapshot: dict[str, Any] = {}
        self.publish()

    def publish(self) -> None:
        snapshots = {one.key: one.controller.snapshot() for one in self.stations}
        versions = tuple(s.get("version") for s in snapshots.values())
        if versions == self._of:
            return
        self._of = versions
        self._version += 1
        snapshot = {**line_view({key: station_entry(s) for key, s in snapshots.items()}, self.output),
                    "version": self._version}
        with self._lock:
            self._snapshot = snapshot

    def get(self) -> dict[str, Any]:
        with self._lock:
            return dict(self._snapshot)


def unit_times(entry: dict[str, Any]) -> UnitTimes:
    production = entry.get("production") or {}
    ideal = production.get("ideal_cycle_s")
    good, bad = int(production.get("good") or 0), int(production.get("bad") or 0)
    return UnitTimes(apt_s=float(production.get("execute_s") or 0.0), pbt_s=float(production.get("planned_s") or 0.0),
                     produced=good + bad, good=good, design_ppm=60.0 / ideal if ideal else 0.0)


def line_figures(stations: dict[str, dict[str, Any]], output: str) -> dict[str, Any]:
    """The line's ``oee``, ``counters`` and ``last_finished`` from its stations' entries."""
    units = {key: unit_times(entry) for key, entry in stations.items()}
    oee = line_oee(units, output)
    oee.pop("cells", None)   # each station's own figures are in its entry
    if not any(u.design_ppm > 0 for u in units.values()):
        # No station names its ideal cycle ([production] ideal_cycle_s): no effectiveness, and no OEE.
        oee["performance"] = oee["oee"] = None
    out = stations.get(output, {})
    return {"output": output, "oee": {k: (round(v, 4) if isinstance(v, float) else v) for k, v in oee.items()},
            "counters": out.get("counters"), "last_finished": out.get("last_finished")}


def line_events(stations: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The stations' recent events in time order, each naming its station."""
    merged = [{**e, "source": f"{key}.{e.get('source')}"} for key, entry in stations.items()
              for e in entry.get("events") or []]
    merged.sort(key=lambda e: float(e.get("time") or 0.0))
    return merged[-EVENTS_SHOWN:]
