"""What a station's alarms, part counters, OEE and cameras add to its controller's snapshot.

Both daemons take these with the snapshot, on the tick thread (`StationController.add_snapshot_part`),
so that one status read is one instant: never an alarm from a tick whose state change is not in it.
A station daemon shows them at the top of its status; a line daemon under each station's entry, every
alarm naming its station (`key`).
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from cell.alarms import Alarm
    from cell.daemon.controller import StationController
    from cell.daemon.counters import PartCounters
    from cell.daemon.last_frames import LastFrames

HISTORY_SHOWN = 20


def alarm_json(controller: StationController, alarm: Alarm, key: str | None = None) -> dict[str, Any]:
    """One alarm as the page shows it (cause present, consequences); with `key`, naming its station."""
    entry: dict[str, Any] = {**alarm.to_json(), "cause_present": controller.cause_present(alarm),
                             "text": str(alarm)}
    if key is not None:
        entry.update(station=key, text=f"{key}: {alarm}")
    if alarm.caused_by is None:
        entry["consequences"] = [{**c.to_json(), "text": str(c)}
                                 for c in controller.station.alarms.consequences(alarm.id)]
    return entry


def alarms_body(stations: list[tuple[str | None, StationController]], wall_origin: float) -> dict[str, Any]:
    """``GET /api/alarms``: the active root alarms, the history, the counts and the shelf of one station
    (key None) or of a line's stations together, where each alarm names its station and the shelf's
    keys are ``STATION:SOURCE/CODE``."""
    history: list[dict[str, Any]] = []
    shelf: dict[str, str] = {}
    counts: list[dict[str, Any]] = []
    for key, controller in stations:
        log = controller.station.alarms
        history += [alarm_json(controller, alarm, key) for alarm in log.all()]
        prefix = "" if key is None else f"{key}:"
        shelf.update({prefix + what: reason for what, reason in log.shelf().items()})
        counts.append(log.counts(wall_origin))
    return {"active": [a for a in history if a["active"] and a["caused_by"] is None], "history": history,
            "wall_origin": wall_origin, "counts": _added_counts(counts), "shelf": shelf}


def _added_counts(counts: list[dict[str, Any]]) -> dict[str, Any]:
    """Several stations' alarm counts (`AlarmLog.counts`) as one."""
    per_code: Counter[str] = Counter()
    per_hour: Counter[str] = Counter()
    for one in counts:
        per_code.update(one["per_code"])
        per_hour.update(one["per_hour"])
    return {"total": sum(one["total"] for one in counts), "per_code": dict(per_code),
            "per_hour": dict(sorted(per_hour.items()))}


def history_entry(alarm: Alarm) -> dict[str, Any]:
    """One line of the alarm history: raised, acknowledged, cleared (station times), grouped by cause."""
    return {"id": alarm.id, "source": alarm.source, "code": alarm.code, "alarm_class": alarm.alarm_class,
            "reason": alarm.reason, "time": alarm.time, "acknowledged_time": alarm.acknowledged_time,
            "cleared_time": alarm.cleared_time, "caused_by": alarm.caused_by, "first_out": alarm.first_out,
            "shelved": alarm.shelved}


def station_parts(controller: StationController, counters: PartCounters | None, wall_origin: float, *,
                  frames: LastFrames | None = None, key: str | None = None) -> dict[str, Any]:
    """The parts of a station's status the tick changes besides the controller's own (tick thread)."""
    log_ = controller.station.alarms
    first_out = log_.first_out()
    parts = counters.read() if counters is not None else {}
    figures = controller.production_figures(counters.finished() if counters is not None else [])
    return {
        "alarms": [alarm_json(controller, a, key) for a in log_.annunciated()],
        "shelved": [alarm_json(controller, a, key) for a in log_.active()
                    if a.shelved is not None and a.caused_by is None],
        # PackML StopReason (TR88.00.02 PackTags Admin.StopReason): the first-out alarm of the stop.
        "first_out": alarm_json(controller, first_out, key) if first_out is not None else None,
        "alarm_counts": log_.counts(wall_origin),
        "alarm_history": [history_entry(a) for a in log_.all()[-HISTORY_SHOWN:]],
        "cameras": frames.summary() if frames is not None else {},
        **(figures or {}),
        **parts,
    }
