"""A harness for the zone-line tests: the test line (stations/mini_line.toml) ticked as an operator runs it.

`LineHarness` builds the line of `stations/`: a UR5-side and a SCARA-side station sharing a collision
zone (gantries for arms), and an AMR the UR5 hands parts to. It ticks it the way a cell is run: each
station's main tree; a station that is stopped (`stop`, or its main tree ended: a fault, a reactive
guard that halted the visit) has its main tree halted, ticks its ``Stopping`` tree (out of the zone,
give the zone back) until that succeeds, waits, and starts its main tree again.

A `Segment` is one schedule: wire delays, wire faults, stops and reactive pauses at given ticks, the
SCARA's dwell in the zone; `LineHarness.segment` runs one and then drains the line (stops both zone
stations and runs until everything is at rest), so one built line runs several independent schedules
in a row. Every tick it checks what the tests assert and collects what went wrong in `violations`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache, partial
from pathlib import Path
from typing import Any

from cell.station.line import Line, LineConfig, LineOptions, load_line_config
from cell.station.runtime import Station
from cell.tree.registry import NodeRegistry
from cell.tree.status import FAILURE, RUNNING, SUCCESS, status_name
from cell.tree.tree import Tree
from skills.zone.protocol import ArbiterState, ZoneRequester, ZoneState, ZoneTransition
from skills.zone.service import ZoneService, ZoneSide
from worlds.line.world import ZoneLineWorld

STATIONS = Path(__file__).parent / "stations"
# The inputs the zone's six wires reach (REQ, GNT, CLR from the UR5, then from the SCARA), the AMR's two.
ZONE_WIRES = ["scara.in2", "scara.in0", "scara.in1", "ur5.digital_in4", "ur5.digital_in0", "ur5.digital_in3"]
AMR_WIRES = ["ur5.digital_in2", "amr.in0"]
ZONE_STATIONS = ("ur5", "scara")


@cache
def registry() -> NodeRegistry:
    return NodeRegistry.default()


@cache
def mini_config() -> LineConfig:
    return load_line_config(STATIONS / "mini_line.toml")


@dataclass(frozen=True)
class WireFault:
    wire: str          # the input it reaches: "scara.in2"
    kind: str          # drop, bounce, stick_high, stick_low
    start: int         # tick of the segment
    ticks: int


@dataclass(frozen=True)
class Stop:
    station: str
    tick: int
    restart_after: int = 3     # ticks stopped before the main tree starts again


@dataclass(frozen=True)
class Pause:
    station: str
    tick: int
    ticks: int


@dataclass(frozen=True)
class Segment:
    ticks: int = 100
    delays: dict[str, int] = field(default_factory=dict)      # input -> delay in ticks
    faults: tuple[WireFault, ...] = ()
    stops: tuple[Stop, ...] = ()
    pauses: tuple[Pause, ...] = ()
    dwell_ms: int = 100


@dataclass
class _Run:
    station: Station
    main: Tree
    stopping: Tree | None          # None: the station just starts again
    mode: str = "run"              # run, stopping, retry, stopped, held, off
    wait: int = 0
    restart_after: int = 3
    ended: list[str] = field(default_factory=list)    # how each run of the main tree ended


class LineHarness:
    def __init__(self, config: LineConfig | None = None, *, seed: int = 0, parts: int = 0,
                 blackboard: dict[str, dict[str, Any]] | None = None, restart: bool = True) -> None:
        # restart=False: a zone station whose main tree ended stays as it is (no Stopping, no restart).
        self.restart = restart
        overrides = {"parts": parts} if parts else {}
        self.line = Line(config or mini_config(), registry(), LineOptions(
            sim=True, seed=seed, sim_overrides=overrides, world_factory=ZoneLineWorld, blackboard=blackboard or {}))
        self.line.build()
        self.line.connect()
        world = self.line.world
        assert isinstance(world, ZoneLineWorld)
        self.world = world
        self.runs: dict[str, _Run] = {}
        for key, station in self.line.stations.items():
            assert station.tree is not None
            stopping = station.build_tree("Stopping") if key in ZONE_STATIONS else None
            self.runs[key] = _Run(station, station.tree, stopping)
        self.tick = 0
        self.violations: list[str] = []
        self._both_seen = 0               # the world's both_inside_ticks already reported
        self.fault_reasons: list[str] = []
        self.halts = 0
        self._requested_at: dict[str, float | None] = dict.fromkeys(ZONE_STATIONS)
        self._leaving_since: dict[str, float | None] = dict.fromkeys(ZONE_STATIONS)
        for key in ZONE_STATIONS:
            self.requester(key).subscribe(partial(self._on_change, key))
        self._events: list[tuple[int, Callable[[], None]]] = []
        self._wires = {f"{w.dest.name}.{w.input}": w for w in self.world.wiring.wires()}

    # -- access -------------------------------------------------------------------------------------
    def station(self, key: str) -> Station:
        return self.line.stations[key]

    def zones(self, key: str) -> ZoneService:
        service = self.station(key).context.services.plugins["zones"]
        assert isinstance(service, ZoneService)
        return service

    def side(self, key: str) -> ZoneSide:
        return self.zones(key).side("pick")

    def requester(self, key: str) -> ZoneRequester:
        return self.side(key).need_requester()

    @property
    def tick_s(self) -> float:
        return self.line.clock.step_s

    # -- running ------------------------------------------------------------------------------------
    def step(self) -> None:
        clock = self.line.clock
        clock.advance()
        self.tick += 1
        now = clock.now()
        due = [action for at, action in self._events if at <= self.tick]
        self._events = [(at, action) for at, action in self._events if at > self.tick]
        for action in due:
            action()
        self.world.step(now)
        for run in self.runs.values():
            self._tick_station(run)
        self._check(now)

    def run(self, ticks: int) -> None:
        for _ in range(ticks):
            self.step()

    def run_until(self, predicate: Callable[[], bool], limit: int) -> int:
        for n in range(limit):
            if predicate():
                return n
            self.step()
        raise AssertionError(f"not reached within {limit} ticks")

    def at(self, tick: int, action: Callable[[], None]) -> None:
        """Do `action` at the start of tick `tick` (absolute)."""
        self._events.append((tick, action))

    def stop(self, key: str, restart_after: int | None = 3) -> None:
        """The operator stops station `key`: its main tree is halted, its Stopping tree runs; then the
        main tree starts again after `restart_after` ticks (None: it stays stopped, `resume` starts it)."""
        run = self.runs[key]
        if run.stopping is None:
            return
        if run.mode == "run":
            run.main.halt()
            self.halts += 1
            run.mode = "stopping"
        elif run.mode == "held":
            run.mode = "stopping"
        if restart_after is None:
            run.restart_after = -1
        else:
            run.restart_after = restart_after

    def resume(self, key: str) -> None:
        run = self.runs[key]
        run.restart_after = 3
        if run.mode == "held":
            run.mode, run.wait = "stopped", 0

    def power_off(self, key: str) -> None:
        """Station `key`'s controller is off: nothing of it ticks, not even its zone arbiter."""
        self.runs[key].mode = "off"

    def _tick_station(self, run: _Run) -> None:
        station = run.station
        if run.mode == "off":
            return
        if run.mode == "run":
            result = station.tick(run.main)
            if result is not RUNNING:
                run.ended.append(status_name(result))
                if not self.restart and run.stopping is not None:
                    run.mode = "held"
                elif run.stopping is not None:
                    run.mode = "stopping"    # the tree ended (a fault, a guard that halted the visit): stop it
                else:
                    run.mode, run.wait = "stopped", run.restart_after
            return
        if run.mode == "stopping":
            assert run.stopping is not None
            result = station.tick(run.stopping)
            if result is SUCCESS:
                run.mode, run.wait = ("held", 0) if run.restart_after < 0 else ("stopped", run.restart_after)
            elif result is FAILURE:
                run.mode, run.wait = "retry", 5    # the operator tries the Stopping again
            return
        station.step_world()                       # no tree ticks; its pollers (the arbiter) still run
        station.tick_count += 1
        if run.wait > 0:
            run.wait -= 1
        elif run.mode == "retry":
            run.mode = "stopping"
        elif run.mode == "stopped":
            run.mode = "held" if run.restart_after < 0 else "run"

    # -- a schedule ---------------------------------------------------------------------------------
    def segment(self, seg: Segment, drain_limit: int = 400) -> int:
        """Run one schedule from now, then drain; returns the ticks the drain took (`drain_limit`: never)."""
        for wire, delay in seg.delays.items():
            self._wires[wire].delay_s = delay * self.tick_s
        self.runs["scara"].main.blackboard.set("dwell_ms", seg.dwell_ms)
        start = self.tick
        for fault in seg.faults:
            self.at(start + fault.start, partial(self._wire_fault, fault))
        for stop in seg.stops:
            self.at(start + stop.tick, partial(self.stop, stop.station, stop.restart_after))
        for pause in seg.pauses:
            board = self.runs[pause.station].main.blackboard
            self.at(start + pause.tick, partial(board.set, "pause", True))
            self.at(start + pause.tick + pause.ticks, partial(board.set, "pause", False))
        self.run(seg.ticks)
        drained = self.drain(drain_limit)
        for key in ZONE_STATIONS:
            self.resume(key)
        return drained

    def drain(self, limit: int) -> int:
        """Stop both zone stations (and keep them stopped) and run until everything is at rest."""
        self._events.clear()
        for io in self.world.sides.values():
            io.sim_restore()   # one schedule's wire faults end with it: never two bad bits at once
        for key in ZONE_STATIONS:
            self.runs[key].main.blackboard.set("pause", False)
            self.stop(key, restart_after=None)
        for n in range(limit):
            if self.at_rest():
                return n
            self.step()
        return limit

    def _wire_fault(self, fault: WireFault) -> None:
        station, signal = fault.wire.split(".")
        io = self.world.sides[station]
        duration = fault.ticks * self.tick_s
        if fault.kind == "drop":
            io.sim_drop(signal, duration)
        elif fault.kind == "bounce":
            io.sim_bounce(signal, duration)
        else:
            io.sim_stick(signal, fault.kind == "stick_high", duration)

    # -- checks -------------------------------------------------------------------------------------
    def _on_change(self, key: str, change: ZoneTransition) -> None:
        if change.new == "REQUESTED" and change.old == "FREE":
            self._requested_at[key] = change.time
        elif change.new != "REQUESTED":
            self._requested_at[key] = None
        if change.new == "FAULT" and change.old != "FAULT":
            self.fault_reasons.append(f"{key}: {change.reason}")
            if not change.reason:
                self.violations.append(f"tick {self.tick}: {key} in FAULT without a reason")

    def _check(self, now: float) -> None:
        if self.world.zone_violations:
            # The world's proof, from the arms' bodies: both in the zone, or nearer than its clearance.
            both = self.world.both_inside_ticks > self._both_seen
            self._both_seen = self.world.both_inside_ticks
            self.violations.append(f"tick {self.tick}: " + ("both robots in the zone" if both else
                                   f"the robots nearer each other than {self.world.clearance_mm:g} mm"))
            self.world.zone_violations = 0
        step = self.tick_s
        for key in ZONE_STATIONS:
            req = self.requester(key)
            timing = req.timing
            since = self._requested_at[key]
            if since is not None and req.state is ZoneState.REQUESTED and (
                    now - since > timing.grant_timeout_s + 2 * step):
                self.violations.append(f"tick {self.tick}: {key}'s request neither granted nor timed out")
            if req.state is ZoneState.LEAVING and req.robot_clear:
                leaving = self._leaving_since[key]
                if leaving is None:
                    self._leaving_since[key] = now
                elif now - leaving > timing.release_timeout_s + 2 * step:
                    self.violations.append(f"tick {self.tick}: {key}'s release neither done nor timed out")
            else:
                self._leaving_since[key] = None

    def at_rest(self) -> bool:
        """Both zone stations stopped, nobody holds, requests or grants the zone, both robots out of it,
        every bit at rest (REQ 0, CLR 1, GNT 0)."""
        for key in ZONE_STATIONS:
            if self.runs[key].mode != "held":
                return False
            side = self.side(key)
            req = side.need_requester()
            arbiter = side.arbiter
            assert arbiter is not None
            if req.state is not ZoneState.FREE or arbiter.state is not ArbiterState.IDLE:
                return False
            if side.exit_pending or not req.robot_clear or side.robot_in_zone():
                return False
            signals = req.signals
            assert signals.clear_out is not None and signals.peer_grant_out is not None
            io = side.io
            if io.read(signals.request_out) or not io.read(signals.clear_out) or io.read(signals.peer_grant_out):
                return False
        return True

    def parts_problems(self) -> list[str]:
        """Parts lost or duplicated in the hand-offs (the world's truth)."""
        summary = self.world.summary()
        problems = []
        if summary["parts_lost"]:
            problems.append(f"{summary['parts_lost']} part(s) dropped: {summary['where']}")
        if summary["parts_duplicated"]:
            problems.append(f"{summary['parts_duplicated']} part(s) delivered twice")
        if sum(summary["where"].values()) != summary["parts_in"]:
            problems.append(f"parts out of place: {summary['where']} for {summary['parts_in']}")
        return problems

    def summary(self) -> dict[str, Any]:
        return self.line.summary()

    def intrusions(self) -> int:
        return sum(self.zones(key).run_summary()["zone_intrusions"] for key in ZONE_STATIONS)

    def visits(self) -> dict[str, int]:
        return {key: self.side(key).counts.visits for key in ZONE_STATIONS}


def with_delays(config: LineConfig, delays: dict[str, float]) -> LineConfig:
    """The line with the wire into each named input (``scara.in2``) delayed by the given seconds."""
    wires = [dataclasses.replace(w, delay_s=delays.get(f"{w.dest}.{w.input}", w.delay_s)) for w in config.wires]
    return dataclasses.replace(config, wires=wires)


def station_variant(tmp_path: Path, key: str, *, xml: str | None = None,
                    replace: dict[str, str] | None = None, config: LineConfig | None = None) -> LineConfig:
    """The test line with station `key` changed: its tree replaced by `xml` and/or text of its TOML
    replaced (old -> new), written under `tmp_path`."""
    config = config or mini_config()
    original = config.stations[key]
    text = original.path.read_text(encoding="utf-8")
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    toml = tmp_path / f"{key}_variant.toml"
    toml.write_text(text, encoding="utf-8")
    tree = toml.with_suffix(".xml")
    tree.write_text(xml if xml is not None else original.tree_path.read_text(encoding="utf-8"), encoding="utf-8")
    from cell.station.config import load_station_config

    return dataclasses.replace(config, stations={**config.stations, key: load_station_config(toml)})


def tree_xml(main: str, stopping: str = '<MoveTo pose="clear"/>') -> str:
    """A station tree file with the Main tree `main` and a Stopping tree."""
    return (f'<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">{main}</BehaviorTree>'
            f'<BehaviorTree ID="Stopping">{stopping}</BehaviorTree></root>')
