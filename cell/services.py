"""What a station gives its trees besides the clock and the devices: `Services`, one typed object.

A skill reads them as ``self.ctx.services.records``, ``.telemetry``, ``.station`` ...: every use is
checked by mypy, where a string-keyed dict of ``Any`` checked nothing. `Station` builds them in one
place (`cell.station.runtime.Station`, from its own logs and what the run hands it in
`StationOptions`); a tree run without a station (``cell tick``, a unit test) gets `Services()`, in
which every service a run may lack is None, and a skill that needs one says so (`require`).

The core knows every service's type but the plugged-in ones (``cell.services`` entry points, such as
the zone arbiter of `skills.zone`): those sit in `plugins` by name, typed ``object``, and the package
that made one narrows it with ``isinstance``. The core only asks them for `RunCounts`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from cell.alarms import AlarmLog, EventLog
    from cell.line.handoff import Handoff
    from cell.records import PartRecords
    from cell.station.config import StationConfig
    from cell.station.line import LineInfo
    from cell.telemetry import Telemetry
    from devices.factory import World

# Called with the station time at the start of every tick, before the tree (`Station.pollers`).
Poller = Callable[[float], None]


@runtime_checkable
class RunCounts(Protocol):
    """A service that counts something for the run's summary (`Station.summary`)."""

    def run_summary(self) -> Mapping[str, Any]: ...


@dataclass(frozen=True)
class Services:
    """The station's services, as its trees' nodes see them (``ctx.services``)."""

    station: StationConfig | None = None   # the checked station file: tables, tick rate; None outside one
    alarms: AlarmLog | None = None
    events: EventLog | None = None
    telemetry: Telemetry | None = None     # numbers for the recording (`cell.telemetry`)
    records: PartRecords | None = None     # the run's part database; None when the run keeps none
    world: World | None = None             # the simulated world under --sim (the real one, never a wrapper)
    line: LineInfo | None = None           # wires and neighbours of a station in a line of several
    handoff: Handoff | None = None         # a cell's part handoff to/from its neighbour cells (`cell.line.handoff`)
    # What the station runs at the start of every tick whatever the tree does; a service that must keep
    # answering (a zone arbiter) adds itself here. None: no station ticks this tree.
    pollers: list[Poller] | None = None
    # Plugged-in services by entry-point name (`cell.station.services`), added when the station is built.
    plugins: dict[str, object] = field(default_factory=dict)

    def counters(self) -> list[RunCounts]:
        """The plugged-in services that add counts to the run's summary (a zone arbiter's)."""
        return [s for s in self.plugins.values() if isinstance(s, RunCounts)]
