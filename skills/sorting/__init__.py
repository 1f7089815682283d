"""Sorting-line skills (paper 002): locate objects in 3D, classify them, command the slave arms.

Registered in the ``cell.skills`` entry-point group as ``sorting``.
"""

from __future__ import annotations

from typing import Any


def register(registry: Any) -> None:
    from skills.sorting.classify import ClassifyObject
    from skills.sorting.locate import LocateObjects3D
    from skills.sorting.records import RecordPart
    from skills.sorting.slaves import TellSlave, WaitSlaveDone, WaitSlaveObject

    for cls in (LocateObjects3D, ClassifyObject, TellSlave, WaitSlaveDone, WaitSlaveObject, RecordPart):
        registry.register(cls, origin="skills.sorting")
