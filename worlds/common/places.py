"""Named places of a simulated cell, each with a role: where parts appear, wait, get worked on, and leave.

A station file lists them in ``[sim.places]``, one table per place, so a new station's peripherals
can be simulated without Python (docs/stations.md, "Simulated peripherals")::

    [sim.places.feeder]
    role = "source"                   # parts appear here, one at a time
    at = [400.0, -200.0, 100.0]       # mm, robot base frame (where the tool is when it picks)
    signal = "digital_in0"            # true while a part waits
    every_s = 3.0                     # a new part this long after the last one was taken

    [sim.places.press]
    role = "machine"                  # a fixture that works on the part it holds
    at = [650.0, 0.0, 150.0]
    start = "digital_out0"            # a cycle starts when this turns true (a condition)
    done = "digital_in1"              # ... and this input turns true cycle_s later, until start drops
    cycle_s = 2.0
    fault_rate = 0.0                  # share of cycles that never finish (seeded)

    [sim.places.conveyor]
    role = "exit"                     # a part put down here leaves the cell: delivered
    at = [400.0, 300.0, 100.0]
    catch_mm = 30.0

Roles: ``source``, ``fixture`` (a part put down can be picked again), ``machine`` (a fixture with a
cycle), ``exit``. A part released within `catch_mm` of a place's `at` lands there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from algo.geometry import Pose
from devices.params import Params
from worlds.common.io_rules import InputRule, parse_signal_condition

ROLES = ("source", "fixture", "machine", "exit")
HOLDS_PARTS = ("fixture", "machine")
# What a part's `where` says besides a fixture's name; a place may not take one of these names.
RESERVED = ("source", "gripper", "placed", "dropped", "delivered")
PLACE_STATES = ("loaded", "empty")


@dataclass
class Place:
    name: str
    role: str
    at: Pose
    catch_mm: float
    signal: str | None = None           # a source: the input that says a part waits
    every_s: float = 0.0                # a source: the time from one part taken to the next
    cycle: InputRule | None = None      # a machine: its done input, following its start
    cycles: int = 0                     # a machine: finished cycles
    empty_cycles: int = 0               # ... of them with no part in it
    delivered: int = 0                  # an exit: parts that left here
    last_taken: float = 0.0             # a source: when its last part was taken


def read_places(p: Params, *, signals: Mapping[str, str], default_catch_mm: float, default_every_s: float,
                seed: int) -> dict[str, Place]:
    """The ``[sim.places]`` table of `p` (the world's [sim] parameters), checked; `signals` are the
    robot's (name -> "in" / "out"). Errors are `ConfigError` at the line of the key."""
    table = p.table("places", {})
    places: dict[str, Place] = {}
    entries: dict[str, Params] = {}
    for name in list(table.keys()):
        entry = table.table(name)
        if name in RESERVED or not name.isidentifier():
            raise table.error(name, f"a place is named with a word that is not one of {', '.join(RESERVED)}")
        role = entry.get_str("role", choices=ROLES)
        at = Pose.from_seq(entry.get_floats("at", length=3))
        catch = entry.get_float("catch_mm", default_catch_mm, positive=True)
        places[name] = Place(name, role, at, catch)
        entries[name] = entry
    known = set(signals) | place_states(places)
    driven: dict[str, str] = {}
    for name, place in places.items():
        entry = entries[name]
        if place.role == "source":
            place.signal = _input(entry, "signal", "digital_in0", signals)
            place.every_s = entry.get_float("every_s", default_every_s, positive=True)
            _drive(entry, "signal", place.signal, f"place {name}", driven)
        if place.role == "machine":
            start = _condition(entry, "start", known)
            done = _input(entry, "done", None, signals)
            _drive(entry, "done", done, f"place {name}", driven)
            place.cycle = InputRule(done, start, delay_s=entry.get_float("cycle_s", positive=True),
                                    fault_rate=entry.get_float("fault_rate", 0.0, min=0.0, max=1.0), seed=seed)
        entry.finish()
    return places


def read_input_rules(p: Params, *, signals: Mapping[str, str], places: dict[str, Place],
                     seed: int) -> dict[str, InputRule]:
    """The ``[sim.inputs]`` table of `p`: one rule per input (see `worlds.common.io_rules`)."""
    table = p.table("inputs", {})
    known = set(signals) | place_states(places)
    driven = {place.signal: f"place {place.name}" for place in places.values() if place.signal} | {
        place.cycle.input: f"place {place.name}" for place in places.values() if place.cycle}
    rules: dict[str, InputRule] = {}
    for name in list(table.keys()):
        if signals.get(name) != "in":
            raise table.error(name, f"not an input of the robot (inputs: "
                                    f"{', '.join(s for s, d in signals.items() if d == 'in')})")
        if name in driven:
            raise table.error(name, f"already driven by {driven[name]}: an input has one source")
        entry = table.table(name)
        condition = _condition(entry, "follows", known) if "follows" in entry else None
        kwargs: dict[str, Any] = {
            "delay_s": entry.get_float("delay_s", 0.0, min=0.0),
            "off_delay_s": entry.get_float("off_delay_s", 0.0, min=0.0),
            "pulse_s": entry.get_float("pulse_s", 0.0, min=0.0),
            "every_s": entry.get_float("every_s", 0.0, min=0.0),
            "fault_rate": entry.get_float("fault_rate", 0.0, min=0.0, max=1.0),
            "invert": entry.get_bool("invert", False),
        }
        try:
            rules[name] = InputRule(name, condition, seed=seed, **kwargs)
        except ValueError as exc:
            raise table.error(name, str(exc).removeprefix(f"{name}: ")) from None
        entry.finish()
    return rules


def place_states(places: Mapping[str, Place]) -> set[str]:
    """The names conditions may read of places: ``PLACE.loaded`` / ``PLACE.empty`` of the places that
    hold a part (a part waits at a source, sits in a fixture or machine); an exit holds none."""
    return {f"{name}.{state}" for name, place in places.items() if place.role != "exit" for state in PLACE_STATES}


def _input(entry: Params, key: str, default: str | None, signals: Mapping[str, str]) -> str:
    name = entry.get_str(key) if default is None else entry.get_str(key, default)
    if signals.get(name) != "in":
        raise entry.error(key, f"{name!r} is not an input of the robot (inputs: "
                               f"{', '.join(s for s, d in signals.items() if d == 'in')})")
    return str(name)


def _condition(entry: Params, key: str, known: set[str]) -> Any:
    try:
        return parse_signal_condition(entry.get_str(key), known)
    except ValueError as exc:
        raise entry.error(key, str(exc)) from None


def _drive(entry: Params, key: str, signal: str, owner: str, driven: dict[str, str]) -> None:
    if signal in driven:
        raise entry.error(key, f"{signal} is already driven by {driven[signal]}: an input has one source")
    driven[signal] = owner
