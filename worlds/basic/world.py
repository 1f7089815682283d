"""The simplest simulated cell: a UR5 with its controller I/O, a vacuum cup, and the places parts go.

By default there is one part source at `pick`: a part appears there every `part_every_s` seconds once
the previous one was taken, and `digital_in0` is true while a part waits; parts put down anywhere
else are counted as placed where they landed. This is the world of the starter station `cell new`
writes, and of the skill tests: small enough to reason about, real enough that a pick that misses
the part does not seal.

A station's peripherals are written in its ``[sim]`` table, with no Python: named places with a role
(`worlds.common.places`: sources, fixtures and machines where a part put down can be picked again,
exits such as a conveyor where it counts as delivered) and inputs that answer
(`worlds.common.io_rules`: follow an output after a delay, pulse, fail at a seeded rate). The
machine-tending starter (``cell new NAME --template machine-tending``) is the worked example.

Stand-ins it offers (`devices.kinds`): a UR5 (``ur_rtde``) -> `SimUR5`; a vacuum cup (``io_vacuum``)
-> `SimVacuumGripper` on the robot's tool.

Test-only hooks: ``sim_jam(place)`` / ``sim_unjam(place)``: a machine's cycles never finish while
jammed (the press never answers).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from algo.geometry import Pose
from devices.base import Device
from devices.factory import BuildContext, World, WorldContext
from devices.kinds import simulate
from devices.ur.sim import SimUR5, ur_signals
from devices.vacuum.sim import SimVacuumGripper
from worlds.common.places import HOLDS_PARTS, Place, read_input_rules, read_places


@dataclass
class SimPart:
    id: str
    pose: Pose
    where: str                  # "source", "gripper", "placed", "dropped", "delivered", or a fixture's name
    source: str = "source"      # the place it appeared at
    processed: bool = False     # a machine finished a cycle on it


class BasicCellWorld(World):
    title = "the basic simulated cell"

    def __init__(self, ctx: WorldContext) -> None:
        p = ctx.params
        self.clock = ctx.clock
        part_every_s = p.get_float("part_every_s", 5.0, positive=True)
        self.catch_mm = p.get_float("catch_mm", 5.0, positive=True)
        self.max_parts = p.get_int("parts", 0, min=0)
        p.mark_read("parts")
        signals = ur_signals()
        self.places = read_places(p, signals=signals, default_catch_mm=self.catch_mm,
                                  default_every_s=part_every_s, seed=ctx.seed)
        sources = [place for place in self.places.values() if place.role == "source"]
        if sources and "pick" in p:
            raise p.error("pick", f"parts appear at the source place {sources[0].name}: leave pick out")
        if not sources:
            pick = Pose.from_seq(p.get_floats("pick", [400.0, -200.0, 100.0]))
            source = Place("source", "source", pick, self.catch_mm, signal="digital_in0", every_s=part_every_s)
            if "digital_in0" in {pl.cycle.input for pl in self.places.values() if pl.cycle is not None}:
                raise p.error("places", "digital_in0 says a part waits at the default source: give the machine "
                                        "another done input, or a source place of its own signal")
            self.places = {"source": source, **self.places}
            sources = [source]
        self.sources = sources
        self.pick = sources[0].at
        self.inputs = read_input_rules(p, signals=signals, places=self.places, seed=ctx.seed)
        p.finish()
        self.parts: list[SimPart] = []
        self.robot: SimUR5 | None = None
        self.gripper: SimVacuumGripper | None = None
        for place in sources:
            place.last_taken = ctx.clock.now() - place.every_s

    def device(self, ctx: BuildContext) -> Device:
        return simulate(self, ctx)

    # -- stand-ins (devices.kinds) ----------------------------------------------------------------------
    def simulate_ur5(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())  # the real device's parameters (host, port, ...) do not apply here
        if self.robot is None:
            self.robot = SimUR5(self.clock, name=ctx.role)
        return self.robot

    def simulate_vacuum(self, ctx: BuildContext) -> Device:
        ctx.params.mark_read(*ctx.params.keys())
        if self.robot is None:
            # The gripper rides on the robot: build it first through its role.
            ctx.device(ctx.params.data.get("io", "robot"))
        assert self.robot is not None
        robot = self.robot
        self.gripper = SimVacuumGripper(self.clock, robot.tcp_pose, pick=self._pick_part,
                                        release=self._release_part, name=ctx.role)
        return self.gripper

    # -- parts ----------------------------------------------------------------------------------------
    def _waiting(self, source: Place) -> SimPart | None:
        return next((part for part in self.parts if part.where == "source" and part.source == source.name), None)

    def _held_at(self, place: Place) -> SimPart | None:
        return next((part for part in self.parts if part.where == place.name), None)

    def _pick_part(self, tool: Pose) -> str | None:
        # A part can be picked where it waits: at a source, or in a fixture or machine it was put in.
        for part in self.parts:
            place = self.places.get(part.source if part.where == "source" else part.where)
            if place is None or tool.distance_to(part.pose) > place.catch_mm:
                continue
            if part.where == "source":
                place.last_taken = self.clock.now()
            part.where = "gripper"
            return part.id
        return None

    def _release_part(self, part_id: str, tool: Pose) -> None:
        part = next(p for p in self.parts if p.id == part_id)
        part.pose = tool
        place = self._place_at(tool)
        if place is None:
            # Put down on the table (no higher than the parts' source) or let go in the air.
            part.where = "placed" if tool.z <= self.pick.z + self.catch_mm else "dropped"
        elif place.role == "exit":
            part.where = "delivered"
            place.delivered += 1
        elif place.role in HOLDS_PARTS:
            # A fixture holds one part: a second one put on top falls off.
            part.where = "dropped" if self._held_at(place) is not None else place.name
        else:
            part.where = "dropped"   # put back onto a source: it is not a place to store parts

    def _place_at(self, tool: Pose) -> Place | None:
        near = [(tool.distance_to(place.at), place) for place in self.places.values()
                if tool.distance_to(place.at) <= place.catch_mm]
        return min(near, key=lambda pair: pair[0])[1] if near else None

    # -- signals ----------------------------------------------------------------------------------------
    def _read(self, name: str) -> bool:
        place, dot, state = name.partition(".")
        if dot:
            where = self.places[place]
            loaded = (self._waiting(where) if where.role == "source" else self._held_at(where)) is not None
            return loaded if state == "loaded" else not loaded
        assert self.robot is not None
        return self.robot.read(name)

    def _machines(self, now: float) -> None:
        for place in self.places.values():
            rule = place.cycle
            if rule is None:
                continue
            answered = rule.answers
            done = rule.step(now, self._read)
            if rule.answers > answered:        # the done input just turned on: a cycle finished
                place.cycles += 1
                part = self._held_at(place)
                if part is None:
                    place.empty_cycles += 1
                else:
                    part.processed = True
            assert self.robot is not None
            self.robot.sim_set_input(rule.input, done)

    def step(self, now: float) -> None:
        if self.robot is not None:
            self.robot.step(now)
        if self.gripper is not None:
            self.gripper.step(now)
        for source in self.sources:
            more = self.max_parts == 0 or len(self.parts) < self.max_parts
            if self._waiting(source) is None and more and now - source.last_taken >= source.every_s:
                self.parts.append(SimPart(f"P{len(self.parts) + 1:04d}", source.at, "source", source.name))
        if self.robot is None:
            return
        for source in self.sources:
            assert source.signal is not None
            self.robot.sim_set_input(source.signal, self._waiting(source) is not None)
        self._machines(now)
        for name, rule in self.inputs.items():
            self.robot.sim_set_input(name, rule.step(now, self._read))

    def finished(self) -> bool:
        """Every part there is to make was made and left the cell's hands: none waits at a source, none is
        held, none sits in a fixture or machine."""
        busy = ("source", "gripper", *(name for name, pl in self.places.items() if pl.role in HOLDS_PARTS))
        return self.max_parts > 0 and len(self.parts) >= self.max_parts and not any(
            part.where in busy for part in self.parts)

    def summary(self) -> dict[str, Any]:
        counts: dict[str, int] = {}
        for part in self.parts:
            counts[part.where] = counts.get(part.where, 0) + 1
        out: dict[str, Any] = {"parts_in": len(self.parts), "where": counts,
                               "delivered": sum(1 for part in self.parts if part.where == "delivered"),
                               "processed": sum(1 for part in self.parts if part.processed)}
        machines = {name: {"cycles": pl.cycles, "empty_cycles": pl.empty_cycles,
                           "missed": pl.cycle.missed if pl.cycle else 0}
                    for name, pl in self.places.items() if pl.role == "machine"}
        if machines:
            out["machines"] = machines
        return out

    # -- test-only hooks ------------------------------------------------------------------------------
    def _machine(self, place: str) -> Place:
        found = self.places.get(place)
        if found is None or found.cycle is None:
            machines = [name for name, pl in self.places.items() if pl.cycle is not None]
            raise KeyError(f"no machine {place!r} (machines: {', '.join(machines) or 'none'})")
        return found

    def sim_jam(self, place: str) -> None:
        """The machine's cycles stop finishing (its done input never comes) until `sim_unjam`."""
        rule = self._machine(place).cycle
        assert rule is not None
        rule.blocked = True

    def sim_unjam(self, place: str) -> None:
        rule = self._machine(place).cycle
        assert rule is not None
        rule.blocked = False


def build(ctx: WorldContext) -> BasicCellWorld:
    return BasicCellWorld(ctx)
