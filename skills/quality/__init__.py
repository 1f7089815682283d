"""Quality-control skills of the UR5 station of seed 004: locate, measure, route, and record parts.

`LocatePart` (flange camera), `MeasurePart` (fixed camera over the backlight), `AcceptOrReject`
(storage slot or reject bin), `StoredPart` (the part to take back out of storage for the mobile robot),
the record keepers `RecordPartStep`, `FinishPart`, `PartLost`, and the two ends of a handoff between
the cells of a line, `HandOver` and `TakeHandedPart`.
Registered through the ``cell.skills`` entry point ``quality``.
"""

from __future__ import annotations

from typing import Any


def register(registry: Any) -> None:
    from skills.quality.accept_or_reject import AcceptOrReject
    from skills.quality.handoff import HandOver, TakeHandedPart
    from skills.quality.locate_part import LocatePart
    from skills.quality.measure_part import MeasurePart
    from skills.quality.part_steps import FinishPart, PartLost, RecordPartStep
    from skills.quality.stored_part import StoredPart

    for cls in (LocatePart, MeasurePart, AcceptOrReject, StoredPart, RecordPartStep, FinishPart, PartLost,
                HandOver, TakeHandedPart):
        registry.register(cls, origin="skills.quality")
