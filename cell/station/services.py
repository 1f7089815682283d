"""Station services that plug in: what must run with a station whatever its tree does.

A package registers a starter in the ``cell.services`` entry-point group (``zones =
"skills.zone.service:start"``). `Station.build` calls every starter once, after the devices are built
and before the trees, with the station's `TreeContext`: its clock, devices and `cell.services.Services`
(the station config, alarms, events, telemetry, and ``pollers``, the list of callables the station
runs at the start of every tick). A starter keeps what it made in ``services.plugins`` under its name
(the core knows it only as ``object``, and as `RunCounts` if it has ``run_summary()``). A starter that
has nothing to do for this station (no ``[zones]`` table) returns at once; one that finds a bad
configuration raises `ConfigError` with the file and line, and the station does not start.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from importlib.metadata import entry_points

from cell.errors import CellError
from cell.tree.node import TreeContext

SERVICE_GROUP = "cell.services"

ServiceStarter = Callable[[TreeContext], None]


@cache
def service_starters() -> tuple[tuple[str, ServiceStarter], ...]:
    """Every installed starter, by entry-point name (loaded once per process)."""
    starters: list[tuple[str, ServiceStarter]] = []
    for ep in sorted(entry_points(group=SERVICE_GROUP), key=lambda e: e.name):
        try:
            starters.append((ep.name, ep.load()))
        except Exception as exc:
            raise CellError(f"station service '{ep.name}' ({ep.value}) failed to load: "
                            f"{type(exc).__name__}: {exc}") from exc
    return tuple(starters)


def start_services(context: TreeContext) -> None:
    for _, start in service_starters():
        start(context)
