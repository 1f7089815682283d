"""The zone handshake under random timing, bad bits and halts: safe, live, always released.

Each generated schedule is two stations (A wins ties, B yields) sharing one zone over six simulated
wires with random delays, robots with random dwell and idle times, random halts (the station is
stopped: the zone is released at that moment, inside or not) and random wire faults:

- any number of dropped bits (a wire reads false for a while), on any wire;
- at most one wire that bounces or sticks high or low for a while (a single fault at a time, the
  usual assumption for safety wiring; two grant wires stuck high together defeat any handshake).

Checked on every tick and at the end (see `zone_harness.TwoStationZone`): never both robots in the
zone, every request granted or faulted within ``grant_timeout_s``, every release done or faulted
within ``release_timeout_s``, every FAULT with a reason, and once requests stop, both sides back at
rest (FREE, REQ low, CLR high, no grant).
"""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from zone_harness import TwoStationZone, WireFault

from skills.zone.protocol import ZoneTiming

TICK_S = 0.01
MAX_DELAY_TICKS = 3
# settle_s longer than the slowest round trip (REQ over, GNT back), as the protocol asks.
TIMING = ZoneTiming(grant_timeout_s=0.5, clear_timeout_s=0.25, release_timeout_s=0.15,
                    settle_s=(2 * MAX_DELAY_TICKS + 1) * TICK_S)
RUN_TICKS = 120
DRAIN_TICKS = 250

wire = st.integers(0, 5)
start = st.integers(0, RUN_TICKS)
length = st.integers(1, 40)
drops = st.lists(st.builds(WireFault, wire=wire, kind=st.just("drop"), start=start, ticks=length), max_size=3)
bad_bit = st.builds(WireFault, wire=wire, kind=st.sampled_from(["bounce", "stick_high", "stick_low"]),
                    start=start, ticks=length)
schedules = st.fixed_dictionaries({
    "delays": st.lists(st.integers(0, MAX_DELAY_TICKS), min_size=6, max_size=6),
    "faults": st.tuples(drops, st.lists(bad_bit, max_size=1)).map(lambda t: [*t[0], *t[1]]),
    "halt_probability": st.sampled_from([0.0, 0.0, 0.01, 0.05]),
    "seed": st.integers(0, 2**32 - 1),
})


@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(schedules)
def test_two_stations_never_share_the_zone(schedule: dict) -> None:
    zone = TwoStationZone(timing=TIMING, tick_s=TICK_S, **schedule)
    zone.run(RUN_TICKS)
    drained = zone.drain(DRAIN_TICKS)
    assert zone.both_inside == 0, zone.violations
    assert zone.violations == []
    assert all(zone.fault_reasons), zone.fault_reasons
    assert drained < DRAIN_TICKS and zone.at_rest(), {
        name: (peer.requester.state, peer.arbiter.state, zone.robots[name].phase)
        for name, peer in zone.peers.items()}
