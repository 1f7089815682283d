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

from typing import TYPE_CHECKING, Any

from cell.daemon.controller import RESTING_STATES
from cell.lifecycle import PackMLState as S
from cell.line.oee import UnitTimes, line_oee

if TYPE_CHECKING:
    from cell.alarms import Alarm
    from cell.daemon.controller import StationController
    from cell.daemon.counters import PartCounters
    from cell.daemon.line_controller import StationUnderLifecycle

EVENTS_SHOWN = 30
# In the order the reload docs name them (cell.daemon.reload).
RESTING = ", ".join(s.name for s in (S.Stopped, S.Idle, S.Held, S.Aborted) if s in RESTING_STATES)


def alarm_entry(controller: StationController, alarm: Alarm, key: str) -> dict[str, Any]:
    """One alarm as the station daemon shows it (cause present, consequences), naming its station."""
    entry: dict[str, Any] = {**alarm.to_json(), "station": key, "text": f"{key}: {alarm}",
                             "cause_present": controller.cause_present(alarm)}
    if alarm.caused_by is None:
        entry["consequences"] = [{**c.to_json(), "text": str(c)}
                                 for c in controller.station.alarms.consequences(alarm.id)]
    return entry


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


def station_entry(one: StationUnderLifecycle, counters: PartCounters | None) -> dict[str, Any]:
    controller = one.controller
    snapshot = controller.snapshot()
    # The live tree and the world's ground truth stay out: the line page draws no tree, and the world
    # is one for the whole line (it would be here once per station).
    tree = {k: v for k, v in (snapshot.get("tree") or {}).items() if k != "live"}
    alarms_of = controller.station.alarms
    first_out = alarms_of.first_out()
    parts = counters.read() if counters is not None else {}
    figures = controller.production_figures(counters.finished() if counters is not None else []) or {}
    return {
        **{k: v for k, v in snapshot.items() if k not in ("tree", "world", "debugger")},
        "tree": tree,
        "key": one.key,
        "station": controller.station.config.name,
        "alarms": [alarm_entry(controller, a, one.key) for a in alarms_of.annunciated()],
        "first_out": alarm_entry(controller, first_out, one.key) if first_out is not None else None,
        "shelved": [alarm_entry(controller, a, one.key) for a in alarms_of.active()
                    if a.shelved is not None and a.caused_by is None],
        **figures,
        **parts,
        "reload": reload_entry(one),
    }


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
