"""The simulated wiring: delays, order, fan-out, the fault hooks, refusals and determinism."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from zone_harness import UR_SIGNALS

from cell.clock import SimClock
from devices.interfaces import DigitalIO
from worlds.common.wiring import WiredIO, Wiring


def _pair(delay_s: float = 0.0, jitter_s: float = 0.0, seed: int = 1) -> tuple[SimClock, Wiring, WiredIO, WiredIO]:
    clock = SimClock(step_s=0.01)
    wiring = Wiring(clock, np.random.default_rng(seed))
    a = wiring.side("ur5", UR_SIGNALS)
    b = wiring.side("scara", UR_SIGNALS)
    wiring.connect(a, "digital_out0", b, "digital_in0", delay_s=delay_s, jitter_s=jitter_s)
    return clock, wiring, a, b


def _trace(clock: SimClock, wiring: Wiring, io: WiredIO, signal: str, ticks: int) -> list[bool]:
    values = []
    for _ in range(ticks):
        wiring.step(clock.advance())
        values.append(io.read(signal))
    return values


def test_wired_io_is_a_digital_io() -> None:
    _, _, a, _ = _pair()
    assert isinstance(a, DigitalIO)
    assert a.signals()["digital_out0"] == "out" and a.signals()["digital_in0"] == "in"
    assert a.fault() is None


def test_a_change_arrives_at_the_first_step_after_its_delay() -> None:
    clock, wiring, a, b = _pair(delay_s=0.03)
    status = a.write("digital_out0", True)
    assert status.done and status.success and a.read("digital_out0")
    assert _trace(clock, wiring, b, "digital_in0", 5) == [False, False, True, True, True]
    a.write("digital_out0", False)
    assert _trace(clock, wiring, b, "digital_in0", 4) == [True, True, False, False]


def test_nothing_moves_between_steps() -> None:
    clock, wiring, a, b = _pair()
    a.write("digital_out0", True)
    clock.advance(5)
    assert not b.read("digital_in0")
    wiring.step(clock.now())
    assert b.read("digital_in0")


def test_jitter_never_reorders_a_wire() -> None:
    clock, wiring, a, b = _pair(delay_s=0.01, jitter_s=0.05, seed=3)
    wire = wiring.wires()[0]
    for k in range(40):
        a.write("digital_out0", k % 3 != 0)
        dues = [due for due, _ in wire.in_flight]
        assert dues == sorted(dues)
        wiring.step(clock.advance())
    assert len(wire.in_flight) > 1  # the jitter did hold changes back
    assert _trace(clock, wiring, b, "digital_in0", 20)[-1] == a.read("digital_out0")


def test_same_seed_same_run_and_the_seed_matters() -> None:
    def run(seed: int) -> list[bool]:
        clock, wiring, _, b = _pair(delay_s=0.01, jitter_s=0.02, seed=seed)
        b.sim_bounce("digital_in0", 0.5)
        return _trace(clock, wiring, b, "digital_in0", 50)

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_an_output_feeds_several_inputs_each_with_its_delay() -> None:
    clock = SimClock(step_s=0.01)
    wiring = Wiring(clock, np.random.default_rng(0))
    a = wiring.side("ur5", UR_SIGNALS)
    b = wiring.side("scara", UR_SIGNALS)
    c = wiring.side("amr", UR_SIGNALS)
    wiring.connect(a, "digital_out1", b, "digital_in1", delay_s=0.01)
    wiring.connect(a, "digital_out1", c, "digital_in2", delay_s=0.04)
    a.write("digital_out1", True)
    seen = []
    for _ in range(4):
        wiring.step(clock.advance())
        seen.append((b.read("digital_in1"), c.read("digital_in2")))
    assert seen == [(True, False), (True, False), (True, False), (True, True)]


def test_a_new_wire_carries_the_present_level() -> None:
    clock = SimClock(step_s=0.01)
    wiring = Wiring(clock, np.random.default_rng(0))
    a = wiring.side("ur5", UR_SIGNALS)
    b = wiring.side("scara", UR_SIGNALS)
    a.write("digital_out3", True)
    wiring.connect(a, "digital_out3", b, "digital_in3")
    wiring.step(clock.advance())
    assert b.read("digital_in3")


def test_drop_reads_false_for_its_time_then_the_wire_again() -> None:
    clock, wiring, a, b = _pair()
    a.write("digital_out0", True)
    wiring.step(clock.advance())
    b.sim_drop("digital_in0", 0.03)
    assert b.sim_faults() == {"digital_in0": "drop"}
    assert _trace(clock, wiring, b, "digital_in0", 5) == [False, False, True, True, True]
    assert b.sim_faults() == {}


def test_a_change_during_a_drop_shows_once_it_ends() -> None:
    clock, wiring, a, b = _pair()
    b.sim_drop("digital_in0", 0.05)
    wiring.step(clock.advance())
    a.write("digital_out0", True)
    assert _trace(clock, wiring, b, "digital_in0", 6) == [False, False, False, True, True, True]


def test_stick_holds_a_value_or_the_present_one() -> None:
    clock, wiring, a, b = _pair()
    b.sim_stick("digital_in0", True, 0.04)
    assert _trace(clock, wiring, b, "digital_in0", 6) == [True, True, True, False, False, False]
    a.write("digital_out0", True)
    wiring.step(clock.advance())
    b.sim_stick("digital_in0")  # frozen at what it reads now, until restored
    a.write("digital_out0", False)
    assert _trace(clock, wiring, b, "digital_in0", 10) == [True] * 10
    b.sim_restore("digital_in0")
    assert _trace(clock, wiring, b, "digital_in0", 1) == [False]


def test_bounce_chatters_for_its_time() -> None:
    clock, wiring, a, b = _pair(seed=11)
    a.write("digital_out0", True)
    b.sim_bounce("digital_in0", 0.5)
    chatter = _trace(clock, wiring, b, "digital_in0", 50)
    assert True in chatter and False in chatter
    flips = sum(x != y for x, y in itertools.pairwise(chatter))
    assert 10 < flips < 40  # a fair coin per step flips about half the time
    assert _trace(clock, wiring, b, "digital_in0", 5) == [True] * 5


def test_restore_all_faults() -> None:
    clock, wiring, _, b = _pair()
    b.sim_stick("digital_in0", True)
    b.sim_drop("digital_in1")
    b.sim_restore()
    assert _trace(clock, wiring, b, "digital_in0", 1) == [False] and b.sim_faults() == {}


def test_link_lost_reports_a_fault_and_refuses_writes() -> None:
    _, _, a, _ = _pair()
    a.sim_link_lost()
    fault = a.fault()
    assert fault is not None and fault.code == "link_lost" and fault.device == "ur5"
    status = a.write("digital_out0", True)
    assert status.done and not status.success and status.error is not None
    assert status.error.code == "link_lost"
    with pytest.raises(Exception, match="link lost"):
        a.connect(timeout_s=1.0)
    a.sim_link_lost(False)
    a.connect(timeout_s=1.0)
    assert a.fault() is None and a.write("digital_out0", True).success
    a.close()


def test_refusals() -> None:
    _, wiring, a, b = _pair()
    bad = a.write("digital_in0", True)
    assert bad.error is not None and bad.error.code == "not_output"
    unknown = a.write("digital_out9", True)
    assert unknown.error is not None and unknown.error.code == "unknown_signal"
    with pytest.raises(KeyError, match="no signal 'nope'"):
        a.read("nope")
    with pytest.raises(ValueError, match="is an output; faults are set on the input"):
        a.sim_drop("digital_out0")
    with pytest.raises(ValueError, match="must not be negative"):
        b.sim_bounce("digital_in0", -1.0)
    with pytest.raises(ValueError, match="already wired"):
        wiring.connect(a, "digital_out1", b, "digital_in0")
    with pytest.raises(ValueError, match="is not an output"):
        wiring.connect(a, "digital_in1", b, "digital_in1")
    with pytest.raises(ValueError, match="is not an input"):
        wiring.connect(a, "digital_out1", b, "digital_out1")
    with pytest.raises(ValueError, match="already has a side"):
        wiring.side("ur5", UR_SIGNALS)
    with pytest.raises(ValueError, match="direction"):
        wiring.side("x", {"a": "both"})  # type: ignore[dict-item]
    with pytest.raises(ValueError, match="must not be negative"):
        wiring.connect(a, "digital_out1", b, "digital_in1", delay_s=-0.1)


def test_values_for_the_recorder() -> None:
    clock, wiring, a, b = _pair()
    a.write("digital_out0", True)
    wiring.step(clock.advance())
    assert b.values()["digital_in0"] is True and a.values()["digital_out0"] is True
    assert len(b.values()) == len(UR_SIGNALS)
