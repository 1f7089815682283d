"""A cheap two-station zone simulation for the zone tests: plain objects stepped on a `SimClock`.

Two sides, A (wins ties) and B, each a `ZonePeer` on a `WiredIO`, wired to each other with six wires
(REQ, GNT and CLR each way). A `ZoneRobot` per side drives its requester the way a skill would: it
requests, moves in only when `may_enter()` is true, dwells, leaves; it stops where it is when its
requester faults, retreats, then resets; a halt (Stop/Abort of the station) releases the zone at any
moment. The harness checks, every tick, what the property test asserts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cell.clock import SimClock
from devices.interfaces import Direction
from skills.zone.protocol import ArbiterState, ZonePeer, ZoneSignals, ZoneState, ZoneTiming, ZoneTransition
from worlds.common.wiring import WiredIO, Wiring

SIGNALS = ZoneSignals(request_out="digital_out0", grant_in="digital_in0", clear_out="digital_out2",
                      peer_clear_in="digital_in3", peer_request_in="digital_in4", peer_grant_out="digital_out4")
UR_SIGNALS: dict[str, Direction] = {
    **{f"digital_in{i}": "in" for i in range(8)}, **{f"digital_out{i}": "out" for i in range(8)}}

# (from output, to input): REQ, GNT, CLR from A to B, then from B to A.
WIRES = [(SIGNALS.request_out, SIGNALS.peer_request_in), (SIGNALS.peer_grant_out, SIGNALS.grant_in),
         (SIGNALS.clear_out, SIGNALS.peer_clear_in)]
WIRE_NAMES = ["REQ A>B", "GNT A>B", "CLR A>B", "REQ B>A", "GNT B>A", "CLR B>A"]


@dataclass
class ZoneRobot:
    """A simulated robot that uses the zone through its requester, as the zone skills will."""

    name: str
    peer: ZonePeer
    rng: np.random.Generator
    dwell: tuple[int, int] = (2, 15)     # ticks inside
    idle: tuple[int, int] = (0, 20)      # ticks between visits
    exit_ticks: tuple[int, int] = (1, 4)
    halt_probability: float = 0.0        # per tick: the station is stopped (tree halted)
    inside: bool = False
    phase: str = "idle"
    wait: int = 0
    visits: int = 0
    halts: int = 0
    faults: list[str] = field(default_factory=list)
    requested_at: float | None = None
    working: bool = True                 # False: finish the visit, then make no new request

    def _draw(self, bounds: tuple[int, int]) -> int:
        return int(self.rng.integers(bounds[0], bounds[1] + 1))

    def tick(self, now: float) -> None:
        req = self.peer.requester
        if req.state is ZoneState.FAULT and self.phase not in ("stopped", "retreat", "reset"):
            self.faults.append(req.fault_reason)
            self.requested_at = None
            self.phase, self.wait = ("stopped", self._draw(self.exit_ticks)) if self.inside else ("reset", 2)
        if (self.halt_probability and self.phase in ("waiting", "inside")
                and self.rng.random() < self.halt_probability):
            self.halts += 1
            req.release()
            self.requested_at = None
            self.phase, self.wait = ("retreat", self._draw(self.exit_ticks)) if self.inside else ("idle", 3)
            return
        if self.wait > 0:
            self.wait -= 1
            return
        if self.phase == "idle":
            if self.working and req.state is ZoneState.FREE:
                req.request()
                self.requested_at = now
                self.phase = "waiting"
        elif self.phase == "waiting":
            if req.state is ZoneState.GRANTED and req.may_enter():
                req.entered()
                self.inside = True
                self.requested_at = None
                self.visits += 1
                self.phase, self.wait = "inside", self._draw(self.dwell)
        elif self.phase == "inside":
            req.leaving()
            self.phase, self.wait = "retreat", self._draw(self.exit_ticks)
        elif self.phase == "stopped":       # stopped in the zone by the fault; the Stopping tree retreats
            self.phase, self.wait = "retreat", self._draw(self.exit_ticks)
        elif self.phase == "retreat":
            self.inside = False
            req.left()
            self.phase, self.wait = ("reset", 2) if req.state is ZoneState.FAULT else ("idle", self._draw(self.idle))
        elif self.phase == "reset":
            if req.state is ZoneState.FAULT:
                req.reset()
            self.phase, self.wait = "idle", self._draw(self.idle)


@dataclass(frozen=True)
class WireFault:
    wire: int          # index into WIRE_NAMES
    kind: str          # "drop", "bounce", "stick_high", "stick_low"
    start: int         # tick
    ticks: int         # duration


class TwoStationZone:
    """Two sides sharing one zone over simulated wires; `run` steps it and checks every tick."""

    def __init__(self, *, delays: list[int], timing: ZoneTiming, seed: int, tick_s: float = 0.01,
                 faults: list[WireFault] | None = None, halt_probability: float = 0.0) -> None:
        self.clock = SimClock(step_s=tick_s)
        rng = np.random.default_rng(seed)
        self.wiring = Wiring(self.clock, rng)
        self.timing = timing
        self.io = {"A": self.wiring.side("A", UR_SIGNALS), "B": self.wiring.side("B", UR_SIGNALS)}
        for i, (src, dst) in enumerate([("A", "B"), ("B", "A")]):
            for j, (output, input_) in enumerate(WIRES):
                self.wiring.connect(self.io[src], output, self.io[dst], input_,
                                    delay_s=delays[3 * i + j] * tick_s)
        self.peers = {
            "A": ZonePeer("pick", self.io["A"], SIGNALS, self.clock, timing, wins_ties=True, peer="B"),
            "B": ZonePeer("pick", self.io["B"], SIGNALS, self.clock, timing, wins_ties=False, peer="A"),
        }
        self.robots = {name: ZoneRobot(name, peer, np.random.default_rng([seed, k]),
                                       halt_probability=halt_probability)
                       for k, (name, peer) in enumerate(self.peers.items())}
        self.faults = sorted(faults or [], key=lambda f: f.start)
        self.tick = 0
        self.violations: list[str] = []
        self.fault_reasons: list[str] = []
        self._leaving_since: dict[str, float | None] = {"A": None, "B": None}
        for peer in self.peers.values():
            peer.requester.subscribe(self._on_change)
        self.both_inside = 0

    def _on_change(self, change: ZoneTransition) -> None:
        if change.new == "FAULT" != change.old:
            self.fault_reasons.append(change.reason)

    def _fault_target(self, fault: WireFault) -> tuple[WiredIO, str]:
        dest = self.io["B"] if fault.wire < 3 else self.io["A"]
        return dest, WIRES[fault.wire % 3][1]

    def _apply_faults(self) -> None:
        while self.faults and self.faults[0].start <= self.tick:
            fault = self.faults.pop(0)
            io, signal = self._fault_target(fault)
            duration = fault.ticks * self.clock.step_s
            if fault.kind == "drop":
                io.sim_drop(signal, duration)
            elif fault.kind == "bounce":
                io.sim_bounce(signal, duration)
            else:
                io.sim_stick(signal, fault.kind == "stick_high", duration)

    def step(self, robots: bool = True) -> None:
        """One tick: wire faults, wires, both sides' zone machines, then (unless told not to) the robots."""
        now = self.clock.advance()
        self.tick += 1
        self._apply_faults()
        self.wiring.step(now)
        for peer in self.peers.values():
            peer.poll(now)
        if robots:
            for robot in self.robots.values():
                robot.tick(now)
        self._check(now)

    def _check(self, now: float) -> None:
        if self.robots["A"].inside and self.robots["B"].inside:
            self.both_inside += 1
            self.violations.append(f"tick {self.tick}: both robots inside")
        bound = self.timing.grant_timeout_s + 2 * self.clock.step_s
        for name, robot in self.robots.items():
            req = self.peers[name].requester
            if req.state is ZoneState.FAULT and not req.fault_reason:
                self.violations.append(f"tick {self.tick}: {name} in FAULT without a reason")
            if robot.requested_at is not None and req.state is ZoneState.REQUESTED and (
                    now - robot.requested_at > bound):
                self.violations.append(f"tick {self.tick}: {name} request neither granted nor timed out")
            if req.state is ZoneState.LEAVING and req.robot_clear:
                since = self._leaving_since[name]
                if since is None:
                    self._leaving_since[name] = now
                elif now - since > self.timing.release_timeout_s + 2 * self.clock.step_s:
                    self.violations.append(f"tick {self.tick}: {name} release neither done nor timed out")
            else:
                self._leaving_since[name] = None

    def run(self, ticks: int) -> None:
        for _ in range(ticks):
            self.step()

    def drain(self, max_ticks: int) -> int:
        """Stop new requests and run until both sides are back at rest; returns the ticks it took."""
        for robot in self.robots.values():
            robot.working = False
        for n in range(max_ticks):
            if self.at_rest():
                return n
            self.step()
        return max_ticks

    def at_rest(self) -> bool:
        for name, peer in self.peers.items():
            io = self.io[name]
            if peer.requester.state is not ZoneState.FREE or peer.arbiter.state is not ArbiterState.IDLE:
                return False
            if self.robots[name].inside or self.robots[name].phase != "idle":
                return False
            if io.read(SIGNALS.request_out) or not io.read(SIGNALS.clear_out) or io.read(SIGNALS.peer_grant_out):
                return False
        return True
