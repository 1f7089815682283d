"""The visual servo's progress as an operator sees it: each iteration's image error on the blackboard (while
it runs) and on the telemetry bus (the recording's `ibvs` scalars), converging to the stopping threshold."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest
from pcb_station_kit import PcbStation, tree_xml

from cell.tree.status import SUCCESS

BODY = """<Sequence>
      <NextComponent name="next"/>
      <MoveAbove name="above" target="{target}" point="camera" height_mm="280" surface_z="{nominal_z}"/>
      <IBVSAlign name="align" target="{target}" size="{size}" surface_z="{nominal_z}" position="{position}"
                 iteration="{iteration}" error_px="{error_px}" errors_px="{errors_px}" iterations="{iterations}"/>
    </Sequence>"""


def test_every_iteration_is_on_the_blackboard_and_the_bus(make_station: Callable[..., PcbStation]) -> None:
    pcb = make_station(xml=tree_xml(BODY))
    published: list[dict[str, Any]] = []
    pcb.station.telemetry.subscribe(lambda topic, payload: published.append(dict(payload)), topics=["ibvs"])
    seen_while_running: list[tuple[int, float]] = []

    def watch(p: PcbStation) -> bool:
        if p.node("align").status.name == "RUNNING" and p.blackboard.contains("iteration"):
            seen_while_running.append((p.blackboard.get("iteration"), p.blackboard.get("error_px")))
        return False

    assert pcb.run(until=watch, max_s=120.0) is SUCCESS
    errors = pcb.blackboard.get("errors_px")
    iterations = pcb.blackboard.get("iterations")
    assert iterations >= 2 and len(errors) == iterations
    assert errors[-1] < errors[0] and errors[-1] <= 2.0          # it converged
    # The blackboard followed the servo while it ran, one iteration after the other.
    steps = sorted({i for i, _ in seen_while_running})
    assert steps == list(range(steps[0], steps[-1] + 1)) and len(steps) >= 2
    # One bus message per iteration, with the same errors the final list holds.
    assert [m["iteration"] for m in published] == list(range(1, iterations + 1))
    assert [m["error_px"] for m in published] == pytest.approx(errors, abs=1e-3)   # the list keeps 4 decimals
    assert all(m["node"].endswith("align") and "ex_px" in m and "ey_px" in m for m in published)
