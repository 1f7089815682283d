"""Every transition and every timeout of the zone requester, against a peer the test drives by hand.

Our side is a UR5-like `WiredIO`; the peer (a SCARA controller's I/O) is a second `WiredIO` whose
outputs the test writes. Wires have no delay: a write reaches the other side at the next step.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from zone_harness import UR_SIGNALS

from cell.clock import SimClock
from devices.base import DeviceFault, OpStatus
from devices.interfaces import DigitalIO
from skills.zone.protocol import (
    ArbiterState,
    ZoneArbiter,
    ZoneCallRefused,
    ZoneConfigError,
    ZoneRequester,
    ZoneSignals,
    ZoneState,
    ZoneTiming,
    ZoneTransition,
)
from worlds.common.wiring import WiredIO, Wiring

S = ZoneState
SIG = ZoneSignals(request_out="digital_out0", grant_in="digital_in0", clear_out="digital_out2",
                  peer_clear_in="digital_in3", peer_request_in="digital_in4", peer_grant_out="digital_out4")
TIMING = ZoneTiming(grant_timeout_s=2.0, clear_timeout_s=1.0, release_timeout_s=0.5, settle_s=0.3)
# The peer's side: it sees our REQ on in4 and our CLR on in3; it drives our GNT (out4) and CLR (out2).
PEER_REQ, PEER_CLR_IN, PEER_GNT, PEER_CLR = "digital_in4", "digital_in3", "digital_out4", "digital_out2"


class Cell:
    """Our requester (and optionally arbiter) on the UR5 side, a hand-driven SCARA on the other."""

    def __init__(self, ur5_io_factory: type[WiredIO] = WiredIO) -> None:
        self.clock = SimClock(step_s=0.1)
        self.wiring = Wiring(self.clock, np.random.default_rng(7))
        self.ur5 = self.wiring.side("ur5", UR_SIGNALS)
        self.scara = self.wiring.side("scara", UR_SIGNALS)
        for src, output, dst, input_ in [
            (self.ur5, SIG.request_out, self.scara, PEER_REQ), (self.ur5, SIG.clear_out, self.scara, PEER_CLR_IN),
            (self.scara, PEER_GNT, self.ur5, SIG.grant_in), (self.scara, PEER_CLR, self.ur5, SIG.peer_clear_in),
            (self.scara, "digital_out0", self.ur5, SIG.peer_request_in),
            (self.ur5, SIG.peer_grant_out, self.scara, "digital_in0"),
        ]:
            self.wiring.connect(src, output, dst, input_)
        self.scara.write(PEER_CLR, True)
        self.req = ZoneRequester("pick", self.ur5, SIG, self.clock, TIMING, peer="scara")
        self.changes: list[ZoneTransition] = []
        self.req.subscribe(self.changes.append)
        self.tick(2)  # the first poll writes the outputs; the next step carries them over

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            now = self.clock.advance()
            self.wiring.step(now)
            self.req.poll(now)

    def peer_sees(self) -> tuple[bool, bool]:
        """(REQ, CLR) as the SCARA reads them."""
        return self.scara.read(PEER_REQ), self.scara.read(PEER_CLR_IN)

    def grant(self, on: bool = True) -> None:
        self.scara.write(PEER_GNT, on)

    def to_granted(self) -> None:
        self.req.request()
        self.tick()
        self.grant()
        self.tick(4)
        assert self.req.state is S.GRANTED

    def to_inside(self) -> None:
        self.to_granted()
        self.req.entered()
        self.tick()


@pytest.fixture
def cell() -> Iterator[Cell]:
    yield Cell()


def test_request_raises_req_and_waits_for_the_grant(cell: Cell) -> None:
    assert cell.req.state is S.FREE and cell.peer_sees() == (False, True)
    cell.req.request()
    cell.tick()
    assert cell.req.state is S.REQUESTED and cell.peer_sees() == (True, True)
    assert not cell.req.may_enter()
    cell.tick(5)
    assert cell.req.state is S.REQUESTED


def test_grant_counts_once_it_has_stood_for_settle_s(cell: Cell) -> None:
    cell.req.request()
    cell.tick()
    cell.grant()
    cell.tick(3)  # grant seen at 0.1 s past the write, steady 0.2 s: not yet 0.3 s
    assert cell.req.state is S.REQUESTED
    cell.tick()
    assert cell.req.state is S.GRANTED and cell.req.may_enter()
    assert [(c.old, c.new, c.trigger) for c in cell.changes] == [
        ("FREE", "REQUESTED", "request"), ("REQUESTED", "GRANTED", "poll")]


def test_a_bouncing_grant_restarts_the_settle_wait(cell: Cell) -> None:
    cell.req.request()
    cell.tick()
    for _ in range(4):
        cell.grant(True)
        cell.tick(2)
        cell.grant(False)
        cell.tick()
    assert cell.req.state is S.REQUESTED


def test_a_grant_already_high_at_the_request_is_not_taken(cell: Cell) -> None:
    cell.grant()
    cell.tick()
    cell.req.request()
    cell.tick(8)
    assert cell.req.state is S.REQUESTED  # stale: never seen low since REQ rose
    cell.grant(False)
    cell.tick()
    cell.grant(True)
    cell.tick(4)
    assert cell.req.state is S.GRANTED


def test_no_grant_without_the_peer_clear(cell: Cell) -> None:
    cell.scara.write(PEER_CLR, False)
    cell.req.request()
    cell.tick()
    cell.grant()
    cell.tick(6)
    assert cell.req.state is S.REQUESTED and not cell.req.may_enter()
    cell.scara.write(PEER_CLR, True)
    cell.tick(4)
    assert cell.req.state is S.GRANTED


def test_no_grant_while_our_own_arbiter_grants_the_peer() -> None:
    interlocked = [True]
    cell = Cell()
    cell.req = ZoneRequester("pick", cell.ur5, SIG, cell.clock, TIMING, peer="scara",
                             interlock=lambda: interlocked[0])
    cell.req.request()
    cell.tick()
    cell.grant()
    cell.tick(6)
    assert cell.req.state is S.REQUESTED
    interlocked[0] = False
    cell.tick(4)
    assert cell.req.state is S.GRANTED
    interlocked[0] = True
    assert not cell.req.may_enter()


def test_entered_drops_clear_and_is_refused_without_a_standing_grant(cell: Cell) -> None:
    cell.to_granted()
    cell.grant(False)
    cell.wiring.step(cell.clock.advance())  # the grant falls at this tick, before our poll
    assert not cell.req.may_enter()
    with pytest.raises(ZoneCallRefused, match="not standing at this tick"):
        cell.req.entered()
    assert cell.req.state is S.GRANTED and cell.req.robot_clear


def test_inside_leaving_left_free(cell: Cell) -> None:
    cell.to_inside()
    assert cell.req.state is S.INSIDE and cell.peer_sees() == (True, False) and not cell.req.robot_clear
    assert cell.req.may_enter()
    cell.req.leaving()
    cell.tick()
    assert cell.req.state is S.LEAVING and cell.peer_sees() == (True, False)
    cell.req.left()
    cell.tick()
    assert cell.req.state is S.LEAVING and cell.peer_sees() == (False, True)  # waits for GNT to fall
    cell.grant(False)
    cell.tick()
    assert cell.req.state is S.FREE
    assert [c.new for c in cell.changes] == ["REQUESTED", "GRANTED", "INSIDE", "LEAVING", "LEAVING", "FREE"]


def test_left_straight_from_inside(cell: Cell) -> None:
    cell.to_inside()
    cell.req.left()
    cell.grant(False)
    cell.tick()
    assert cell.req.state is S.FREE and cell.peer_sees() == (False, True)


@pytest.mark.parametrize("ticks", [19, 20])
def test_grant_timeout_with_its_reason(cell: Cell, ticks: int) -> None:
    cell.req.request()
    cell.tick(ticks)
    if ticks < 20:
        assert cell.req.state is S.REQUESTED
    else:
        assert cell.req.state is S.FAULT
        assert cell.req.fault_reason == "no grant from scara within 2 s"
        assert cell.changes[-1].reason == cell.req.fault_reason and cell.changes[-1].time == pytest.approx(2.2)
        cell.tick()
        assert cell.peer_sees() == (False, True)  # robot never entered: REQ falls, CLR stays


def test_clear_timeout_with_its_reason(cell: Cell) -> None:
    cell.scara.write(PEER_CLR, False)  # the SCARA is still in the zone: slow to clear
    cell.req.request()
    cell.tick()
    cell.grant()
    cell.tick(10)
    assert cell.req.state is S.REQUESTED
    cell.tick()
    assert cell.req.state is S.FAULT
    assert cell.req.fault_reason == "scara did not clear the zone within 1 s of granting"


def test_grant_timeout_reason_says_what_was_missing() -> None:
    stale = Cell()
    stale.grant()
    stale.tick()
    stale.req.request()
    stale.tick(21)
    assert stale.req.fault_reason == "grant from scara was already high at the request and did not fall within 2 s"
    busy = Cell()
    busy.req = ZoneRequester("pick", busy.ur5, SIG, busy.clock, TIMING, peer="scara", interlock=lambda: True)
    busy.req.request()
    busy.tick()
    busy.grant()
    busy.tick(21)
    assert busy.req.fault_reason == "zone still granted to scara after 2 s"


def test_release_timeout_with_its_reason(cell: Cell) -> None:
    cell.to_inside()
    cell.req.left()
    cell.tick(4)
    assert cell.req.state is S.LEAVING
    cell.tick()
    assert cell.req.state is S.FAULT and cell.req.fault_reason == "scara kept the grant 0.5 s after release"
    assert cell.peer_sees() == (False, True)


def test_grant_lost_while_inside_faults_and_keeps_the_zone(cell: Cell) -> None:
    cell.to_inside()
    cell.grant(False)
    cell.tick()
    assert cell.req.state is S.FAULT and cell.req.fault_reason == "grant from scara lost while inside the zone"
    assert not cell.req.may_enter()
    assert cell.peer_sees() == (True, False)  # the robot may be in the zone: hold it
    with pytest.raises(ZoneCallRefused, match="may still be in the zone"):
        cell.req.reset()
    with pytest.raises(ZoneCallRefused, match=r"request\(\) is not allowed in FAULT \(grant from scara lost"):
        cell.req.request()
    cell.req.left()  # the Stopping tree took the robot out
    cell.tick()
    assert cell.req.state is S.FAULT and cell.peer_sees() == (False, True)
    cell.req.reset()
    cell.tick()
    assert cell.req.state is S.FREE


def test_grant_lost_before_entering(cell: Cell) -> None:
    cell.to_granted()
    cell.grant(False)
    cell.tick()
    assert cell.req.state is S.FAULT and cell.req.fault_reason == "grant from scara lost before entering"
    cell.tick()
    assert cell.peer_sees() == (False, True)


def test_peer_entering_while_we_hold_it_faults(cell: Cell) -> None:
    cell.to_inside()
    cell.scara.write(PEER_CLR, False)
    cell.tick()
    assert cell.req.state is S.FAULT and cell.req.fault_reason == "scara robot entered the zone while we hold it"


def test_io_fault_faults_a_claiming_requester(cell: Cell) -> None:
    cell.tick()
    cell.ur5.sim_link_lost()
    cell.tick(3)
    assert cell.req.state is S.FREE  # nothing claimed: nothing to fault yet
    cell.req.request()
    cell.tick()
    assert cell.req.state is S.FAULT and cell.req.fault_reason == "I/O ur5: link lost (simulated)"


class _FailingIO(WiredIO):
    """The wiring simulator with one output whose writes the relay refuses."""

    failing = "digital_out0"

    def write(self, signal: str, value: bool) -> OpStatus[None]:
        if signal == self.failing and value:
            return OpStatus.failed(DeviceFault(self.name, "output relay fault", code="io"))
        return super().write(signal, value)


def test_failed_write_faults_with_its_reason() -> None:
    clock = SimClock(step_s=0.1)
    wiring = Wiring(clock, np.random.default_rng(0))
    io = _FailingIO(wiring, "ur5", UR_SIGNALS)
    req = ZoneRequester("pick", io, SIG, clock, TIMING, peer="scara")
    req.poll(clock.advance())
    req.request()
    req.poll(clock.advance())
    assert req.state is S.FAULT
    assert req.fault_reason == "cannot write digital_out0 on ur5: output relay fault"


@pytest.mark.parametrize("where", ["FREE", "REQUESTED", "GRANTED", "INSIDE", "LEAVING", "FAULT"])
def test_release_from_every_state_ends_at_rest(cell: Cell, where: str) -> None:
    if where == "REQUESTED":
        cell.req.request()
    elif where == "GRANTED":
        cell.to_granted()
    elif where in ("INSIDE", "LEAVING"):
        cell.to_inside()
        if where == "LEAVING":
            cell.req.leaving()
    elif where == "FAULT":
        cell.req.request()
        cell.tick(21)
    cell.tick()
    assert cell.req.state.name == where
    cell.req.release()
    cell.req.release()  # twice is harmless
    cell.tick()
    if where in ("INSIDE", "LEAVING"):
        # The robot is still in the zone: holding it is the safe value until it is out.
        assert cell.req.state is S.LEAVING and cell.peer_sees() == (True, False)
        cell.tick(10)
        assert cell.req.state is S.LEAVING
        cell.req.left()
        cell.tick()
    assert cell.peer_sees() == (False, True)
    cell.grant(False)
    cell.tick()
    assert cell.req.state is (S.FAULT if where == "FAULT" else S.FREE)


@pytest.mark.parametrize(("call", "state"), [
    ("entered", "FREE"), ("leaving", "FREE"), ("left", "FREE"), ("reset", "FREE"),
    ("request", "REQUESTED"), ("leaving", "REQUESTED"), ("request", "INSIDE"), ("reset", "INSIDE"),
])
def test_calls_out_of_place_are_refused_with_the_state(cell: Cell, call: str, state: str) -> None:
    if state == "REQUESTED":
        cell.req.request()
    elif state == "INSIDE":
        cell.to_inside()
    with pytest.raises(ZoneCallRefused, match=rf"zone 'pick': {call}\(\) is not allowed in {state}"):
        getattr(cell.req, call)()
    assert cell.req.state.name == state


def test_status_shows_state_and_signals(cell: Cell) -> None:
    cell.to_inside()
    status = cell.req.status()
    assert status["state"] == "INSIDE" and status["reason"] == "" and status["robot_clear"] is False
    assert status["signals"] == {"request_out": True, "grant_in": True, "clear_out": False, "peer_clear_in": True}
    assert [c.as_dict()["new"] for c in cell.req.history()] == ["REQUESTED", "GRANTED", "INSIDE"]


def test_signals_are_checked_against_the_io() -> None:
    clock = SimClock()
    io = Wiring(clock, np.random.default_rng(0)).side("ur5", UR_SIGNALS)
    assert isinstance(io, DigitalIO)
    with pytest.raises(ZoneConfigError, match="grant_in 'digital_in9' is not a signal of 'ur5'"):
        ZoneRequester("pick", io, ZoneSignals("digital_out0", "digital_in9"), clock)
    with pytest.raises(ZoneConfigError, match="request_out 'digital_in1' is an input of 'ur5'; request_out needs"):
        ZoneRequester("pick", io, ZoneSignals("digital_in1", "digital_in0"), clock)
    with pytest.raises(ZoneConfigError, match="an arbiter needs peer_request_in and peer_grant_out"):
        ZoneArbiter("pick", io, ZoneSignals("digital_out0", "digital_in0"), clock)
    with pytest.raises(ValueError, match="grant_timeout_s must be positive"):
        ZoneTiming(grant_timeout_s=0)
    with pytest.raises(ValueError, match="settle_s must not be negative"):
        ZoneTiming(settle_s=-1)


def test_a_requester_without_clear_wires_uses_the_grant_alone() -> None:
    cell = Cell()
    cell.req = ZoneRequester("pick", cell.ur5, ZoneSignals("digital_out0", "digital_in0"), cell.clock,
                             TIMING, peer="scara")
    cell.scara.write(PEER_CLR, False)  # not wired into this requester: ignored
    cell.to_granted()
    assert cell.req.may_enter()
    assert cell.req.status()["signals"] == {"request_out": True, "grant_in": True}


# --- the arbiter ----------------------------------------------------------------------------------


class ArbiterCell(Cell):
    """Our arbiter (with our requester as its local side) granting the SCARA's requests."""

    def __init__(self, wins_ties: bool) -> None:
        super().__init__()
        self.arb = ZoneArbiter("pick", self.ur5, SIG, self.clock, TIMING, peer="scara", local=self.req,
                               wins_ties=wins_ties)
        self.req = ZoneRequester("pick", self.ur5, SIG, self.clock, TIMING, peer="scara", wins_ties=wins_ties,
                                 interlock=lambda: self.arb.granting)
        self.arb.local = self.req

    def tick(self, n: int = 1) -> None:
        for _ in range(n):
            now = self.clock.advance()
            self.wiring.step(now)
            if hasattr(self, "arb"):
                self.arb.poll(now)
            self.req.poll(now)

    def peer_requests(self, on: bool = True) -> None:
        self.scara.write("digital_out0", on)

    def peer_granted(self) -> bool:
        return self.scara.read("digital_in0")


def test_arbiter_grants_after_settle_and_withdraws_on_release() -> None:
    cell = ArbiterCell(wins_ties=True)
    cell.peer_requests()
    cell.tick(3)
    assert cell.arb.state is ArbiterState.IDLE and not cell.peer_granted()
    cell.tick()
    assert cell.arb.state is ArbiterState.GRANTING
    cell.tick()
    assert cell.peer_granted()
    cell.peer_requests(False)
    cell.tick()
    assert cell.arb.state is ArbiterState.IDLE
    cell.tick()
    assert not cell.peer_granted()
    assert [(c.side, c.new, c.reason) for c in cell.arb.history()] == [
        ("arbiter", "GRANTING", "scara requested"), ("arbiter", "IDLE", "scara released")]
    assert cell.arb.status()["signals"] == {"peer_request_in": False, "peer_grant_out": False}


def test_arbiter_never_grants_while_our_robot_holds_the_zone() -> None:
    cell = ArbiterCell(wins_ties=False)
    cell.to_inside()
    cell.peer_requests()
    cell.tick(10)
    assert cell.arb.state is ArbiterState.IDLE
    cell.req.left()
    cell.tick(5)
    assert cell.arb.state is ArbiterState.GRANTING


@pytest.mark.parametrize("wins_ties", [True, False])
def test_tie_rule_when_both_request(wins_ties: bool) -> None:
    cell = ArbiterCell(wins_ties=wins_ties)
    cell.req.request()
    cell.peer_requests()
    cell.tick(6)
    # The side with priority keeps its request and grants nothing; the other yields.
    assert cell.arb.granting is (not wins_ties)


def test_yielding_side_keeps_a_grant_it_already_has() -> None:
    cell = ArbiterCell(wins_ties=False)
    cell.scara.write(PEER_CLR, False)  # keeps our requester waiting in REQUESTED, grant in hand
    cell.req.request()
    cell.tick()
    cell.grant()
    cell.tick()
    cell.peer_requests()  # the peer asks while our grant already stands: we do not yield
    cell.tick(6)
    assert not cell.arb.granting and cell.req.state is S.REQUESTED and cell.req.has_grant


def test_yielding_side_backs_off_when_its_grant_comes_late() -> None:
    cell = ArbiterCell(wins_ties=False)
    cell.req.request()
    cell.peer_requests()
    cell.tick(5)
    assert cell.arb.granting  # we yielded to the SCARA
    cell.grant()  # ... and its grant to us arrives after: both sides grant, both wait
    cell.tick(4)
    assert cell.req.status()["backing_off"] and not cell.ur5.read(SIG.request_out)
    assert cell.req.history()[-1].reason == "back off: scara has priority"
    cell.grant(False)  # the SCARA saw our REQ fall and withdrew
    cell.tick()
    assert cell.ur5.read(SIG.request_out) and not cell.req.status()["backing_off"]
    assert cell.req.state is S.REQUESTED


def test_arbiter_withdraws_on_an_io_fault() -> None:
    cell = ArbiterCell(wins_ties=True)
    cell.peer_requests()
    cell.tick(5)
    assert cell.arb.granting
    cell.ur5.sim_link_lost()
    cell.tick()
    assert not cell.arb.granting and cell.arb.history()[-1].reason == "I/O fault"
