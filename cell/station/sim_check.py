"""`cell validate`'s check of a ``[sim]`` table: the world it names is built as ``--sim`` builds it.

A world reads its whole table (parameters, ``[sim.places.*]``, ``[sim.inputs.*]``, cameras, ...) when
it is made, and builds a device only when a station asks for one; so making it checks the table with
file:line errors and starts nothing: no device, pty, thread or connection. It is made on a simulated
clock and dropped.
"""

from __future__ import annotations

from pathlib import Path

from cell.clock import SimClock
from cell.errors import ConfigError, ConfigErrors
from cell.station.config import SimSpec
from cell.station.devices import build_sim_world


def sim_table_errors(sim: SimSpec, directory: Path, *, what: str = "station") -> list[ConfigError]:
    """The problems of a station's or line's ``[sim]`` table (none when it names no world: such a
    station runs on real devices only, and ``--sim`` says so when asked)."""
    if sim.world is None:
        return []
    try:
        build_sim_world(sim, SimClock(0.02), directory, what=what)
    except ConfigErrors as exc:
        return list(exc.errors)
    except ConfigError as exc:
        return [exc]
    except ValueError as exc:        # a world's own check of what the table says, without a key to name
        return [sim.params.error(None, str(exc))]
    return []
