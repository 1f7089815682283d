"""Skills of the PCB repair station (issue 11; paper seed 000): find each faulty SMD component by
visual servoing, measure the depth to the board with two lasers, desolder it with hot air and lift
it off with the vacuum, check with the camera that it is gone, and keep one part record per
component. The station is ``trees/pcb_repair.xml``; docs/pcb-station.md describes it.
"""

from __future__ import annotations

from typing import Any


def register(registry: Any) -> None:
    from skills.pcb.align import IBVSAlign
    from skills.pcb.depth import LaserDepth
    from skills.pcb.desolder import Desolder
    from skills.pcb.job import NextComponent
    from skills.pcb.move import MoveAbove
    from skills.pcb.nozzle import PartOnNozzle
    from skills.pcb.record import RecordComponent, RecordStep
    from skills.pcb.verify import VerifyRemoved

    for cls in (NextComponent, MoveAbove, IBVSAlign, LaserDepth, Desolder, PartOnNozzle, VerifyRemoved, RecordStep,
                RecordComponent):
        registry.register(cls, origin="skills.pcb")
