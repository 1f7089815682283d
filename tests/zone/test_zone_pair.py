"""Two of our stations sharing a zone: ties, crossing grants, halts, misconfiguration, liveness."""

from __future__ import annotations

import dataclasses

import pytest
from zone_harness import TwoStationZone

from skills.zone.protocol import ZoneRequester, ZoneState, ZoneTiming

S = ZoneState
# settle_s longer than the slowest round trip in these tests (3 + 3 ticks of 10 ms), as it must be.
TIMING = ZoneTiming(grant_timeout_s=1.0, clear_timeout_s=0.5, release_timeout_s=0.3, settle_s=0.07)
# Set too short for an 8-tick grant wire: only then can both arbiters grant at once.
SHORT_SETTLE = dataclasses.replace(TIMING, settle_s=0.04)


class Manual:
    """The two-station wiring with the robots driven by the test: a robot enters as soon as it may."""

    def __init__(self, delays: list[int], timing: ZoneTiming = TIMING) -> None:
        self.zone = TwoStationZone(delays=delays, timing=timing, seed=0)
        self.req = {name: peer.requester for name, peer in self.zone.peers.items()}
        self.inside = {"A": False, "B": False}
        self.both = 0
        self.entered: list[str] = []

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.zone.step(robots=False)
            for name, req in self.req.items():
                if req.state is S.GRANTED and req.may_enter() and not self.inside[name]:
                    req.entered()
                    self.inside[name] = True
                    self.entered.append(name)
            self.both += self.inside["A"] and self.inside["B"]

    def leave(self, name: str) -> None:
        self.req[name].left()
        self.inside[name] = False

    def until(self, name: str, state: ZoneState, limit: int = 200) -> None:
        for _ in range(limit):
            if self.req[name].state is state:
                return
            self.step()
        raise AssertionError(f"{name} never reached {state.name}: {self.req[name].state.name}")


def test_simultaneous_requests_go_to_the_side_that_wins_ties() -> None:
    m = Manual(delays=[1, 1, 1, 1, 1, 1])
    m.req["A"].request()
    m.req["B"].request()
    m.until("A", S.INSIDE)
    assert m.req["B"].state is S.REQUESTED
    m.step(20)
    assert m.req["B"].state is S.REQUESTED  # B waits while A is inside
    m.leave("A")
    m.until("B", S.INSIDE)
    m.leave("B")
    m.until("A", S.FREE)
    m.until("B", S.FREE)
    assert m.entered == ["A", "B"] and m.both == 0


def _crossing_grants(m: Manual) -> None:
    """B asks first and A's arbiter grants it; A asks while that grant is still on the slow wire."""
    m.req["B"].request()
    for _ in range(20):
        m.step()
        if m.zone.peers["A"].arbiter.granting:
            break
    m.req["A"].request()
    m.step(60)


def test_crossing_grants_are_untangled_by_the_yielding_side() -> None:
    # GNT A>B is slower than settle_s allows: B's arbiter yields to A before A's grant reaches B, so
    # both arbiters grant at once; the interlock keeps both requesters out, B backs off, A goes first.
    m = Manual(delays=[0, 8, 0, 0, 0, 0], timing=SHORT_SETTLE)
    _crossing_grants(m)
    assert m.entered == ["A"] and m.both == 0
    assert any(c.reason == "back off: A has priority" for c in m.req["B"].history())
    m.leave("A")
    m.until("B", S.INSIDE)
    assert m.entered == ["A", "B"] and m.both == 0


def test_without_interlock_and_clear_wires_crossing_grants_put_both_robots_inside() -> None:
    # The same schedule with each requester blind to its own arbiter and to the peer's CLR (the two
    # guards that overlap here): both robots go in, so the check above has teeth.
    m = Manual(delays=[0, 8, 0, 0, 0, 0], timing=SHORT_SETTLE)
    for req in m.req.values():
        req._interlock = lambda: False
        req.signals = dataclasses.replace(req.signals, peer_clear_in=None)
    _crossing_grants(m)
    assert m.both > 0


@pytest.mark.parametrize("settle_ticks", [0, 11])
def test_a_grant_for_a_withdrawn_request_is_not_taken_for_the_next(settle_ticks: int) -> None:
    # Both ask, both give up before their grants arrive, both ask again as the old grants come in.
    # The old grants stand less than one round trip (6 + 4 ticks here): a settle_s longer than that
    # lets neither count; with none, both robots go in.
    timing = dataclasses.replace(TIMING, settle_s=settle_ticks * 0.01)
    m = Manual(delays=[6, 6, 8, 1, 4, 1], timing=timing)
    m.req["A"].request()
    m.req["B"].request()
    m.step(5)
    m.req["A"].release()
    m.step(1)
    m.req["B"].release()
    m.step(3)
    m.req["A"].request()
    m.step(1)
    m.req["B"].request()
    m.step(60)
    if settle_ticks:
        assert m.both == 0 and m.entered == ["A"]
    else:
        assert m.both > 0


def test_a_halt_inside_keeps_the_peer_out_until_the_robot_has_left() -> None:
    m = Manual(delays=[2, 2, 2, 2, 2, 2])
    m.req["A"].request()
    m.until("A", S.INSIDE)
    m.req["B"].request()
    m.req["A"].release()  # station A stopped with its robot in the zone
    m.step(40)
    assert m.req["A"].state is S.LEAVING and m.req["B"].state is S.REQUESTED and not m.inside["B"]
    m.leave("A")  # the Stopping tree moved it out
    m.until("B", S.INSIDE)
    m.until("A", S.FREE)
    assert m.both == 0


def test_peer_station_aborting_withdraws_its_grant_and_our_robot_faults() -> None:
    m = Manual(delays=[1, 1, 1, 1, 1, 1])
    m.req["A"].request()
    m.until("A", S.INSIDE)
    # B's output card loses power: its grant to A and its CLR read 0 at A.
    m.zone.io["A"].sim_drop("digital_in0")
    m.zone.io["A"].sim_drop("digital_in3")
    m.step(3)
    assert m.req["A"].state is S.FAULT
    assert m.req["A"].fault_reason == "grant from B lost while inside the zone"


@pytest.mark.parametrize("wins", [(True, True), (False, False)])
def test_misconfigured_priorities_stay_safe(wins: tuple[bool, bool]) -> None:
    zone = TwoStationZone(delays=[1, 2, 0, 2, 1, 0], timing=TIMING, seed=4)
    for peer, win in zip(zone.peers.values(), wins):
        peer.requester.wins_ties = peer.arbiter.wins_ties = win
    zone.run(1500)
    zone.drain(300)
    assert zone.both_inside == 0 and zone.violations == [] and zone.at_rest()
    assert all(zone.fault_reasons)


def test_without_faults_both_stations_keep_working() -> None:
    zone = TwoStationZone(delays=[3, 1, 2, 0, 3, 1], timing=TIMING, seed=12)
    zone.run(3000)
    visits = {name: robot.visits for name, robot in zone.robots.items()}
    assert zone.both_inside == 0 and zone.violations == []
    assert zone.fault_reasons == [] and min(visits.values()) >= 40, visits
    assert zone.drain(200) < 200 and zone.at_rest()


def test_same_seed_same_run() -> None:
    def run() -> list[tuple[str, str, str, float]]:
        zone = TwoStationZone(delays=[1, 2, 3, 0, 1, 2], timing=TIMING, seed=99, halt_probability=0.02)
        log: list[tuple[str, str, str, float]] = []
        for name, peer in zone.peers.items():
            peer.subscribe(lambda c, n=name: log.append((n, c.side, c.new, c.time)))
        zone.run(800)
        return log

    first = run()
    assert len(first) > 50 and first == run()


def test_a_requester_alone_obeys_a_foreign_arbiter() -> None:
    # Station B is a foreign controller: only its arbiter answers; A is a bare requester.
    zone = TwoStationZone(delays=[1, 1, 1, 1, 1, 1], timing=TIMING, seed=5)
    bare = ZoneRequester("pick", zone.io["A"], zone.peers["A"].requester.signals, zone.clock, TIMING, peer="B")
    zone.peers["A"].requester = bare
    zone.robots["A"].peer = zone.peers["A"]
    zone.robots["B"].working = False
    zone.run(400)
    assert zone.robots["A"].visits >= 5 and zone.both_inside == 0 and zone.fault_reasons == []
