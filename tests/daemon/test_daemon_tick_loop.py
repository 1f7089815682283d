"""The fixed-rate tick loop on a fake clock: the schedule never drifts, late ticks are counted, missed slots
are skipped instead of run in a burst. Exact, because the clock is ours; the real loop's jitter is measured
in bench/tick_loop.py, not here."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cell.daemon.tick_loop import FixedRateLoop


class FakeTime:
    """A clock that only the loop's wait and the body's work move."""

    def __init__(self) -> None:
        self.now = 1000.0
        self.starts: list[float] = []

    def clock(self) -> float:
        return self.now

    def wait(self, seconds: float) -> bool:
        assert seconds > 0
        self.now += seconds
        return False


def _run(rate_hz: float, work_s: list[float], late_after_s: float | None = None) -> tuple[FakeTime, FixedRateLoop]:
    fake = FakeTime()
    loop = FixedRateLoop(rate_hz, late_after_s=late_after_s, clock=fake.clock, wait=fake.wait)
    work = iter(work_s)

    def body() -> None:
        fake.starts.append(fake.now)
        try:
            fake.now += next(work)
        except StopIteration:
            loop.stop()

    loop.run(body)
    return fake, loop


def test_ticks_start_on_their_slots_and_do_not_drift() -> None:
    fake, loop = _run(50.0, [0.001] * 10_000)
    period = 0.02
    assert len(fake.starts) == 10_001
    assert all(t == pytest.approx(1000.0 + k * period, abs=1e-9) for k, t in enumerate(fake.starts))
    assert loop.stats.late == 0 and loop.stats.skipped == 0


def test_a_stall_skips_the_missed_slots_instead_of_bursting() -> None:
    # Tick 3 takes 3.5 periods and ends in slot 6.5: slots 4 and 5 are skipped, one tick runs at once
    # (in slot 6, half a period late), and the next ones are back on their slots 7, 8, 9: no burst.
    fake, loop = _run(100.0, [0.001, 0.001, 0.001, 0.035, 0.001, 0.001, 0.001])
    slots = [round((t - 1000.0) / 0.01, 6) for t in fake.starts]
    assert slots == [0, 1, 2, 3, 6.5, 7, 8, 9]
    summary = loop.stats.summary()
    assert summary["skipped"] == 2 and summary["late"] == 1
    assert summary["lateness_ms"]["max"] == pytest.approx(25.0, abs=1e-6)   # slot 4 was due 25 ms earlier
    assert summary["duration_ms"]["max"] == pytest.approx(35.0, abs=1e-6)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(min_value=0.0, max_value=0.2), min_size=1, max_size=60),
       st.sampled_from([20.0, 50.0, 200.0]))
def test_whatever_the_work_no_tick_runs_early_and_none_is_more_than_a_period_behind_its_slot(
        work: list[float], rate_hz: float) -> None:
    fake, loop = _run(rate_hz, work)
    period = 1.0 / rate_hz
    # After a late tick the loop skips to the slot it is in: the next start is at most one period away
    # from a slot boundary and never before the end of the previous tick.
    for previous, start, spent in zip(fake.starts, fake.starts[1:], work):
        assert start >= previous + spent - 1e-9
        slot = (start - 1000.0) / period
        assert slot - int(slot + 1e-9) < 1.0
    stats = loop.stats
    assert stats.ticks == len(fake.starts)
    assert stats.skipped == sum(int(max(0.0, lag) // period) for lag in _lateness(fake.starts, period))


def _lateness(starts: list[float], period: float) -> list[float]:
    """Each start's lateness against the slot the schedule had it due in (recomputed independently)."""
    lateness = []
    k = 0
    for start in starts:
        due = 1000.0 + k * period
        lag = start - due
        lateness.append(lag)
        k += (int(lag // period) if lag >= period else 0) + 1
    return lateness


def test_late_threshold_and_window() -> None:
    _, loop = _run(100.0, [0.0005, 0.0125, 0.0005], late_after_s=0.002)
    summary = loop.stats.summary()
    assert summary["late"] == 1 and summary["late_after_ms"] == 2.0 and summary["window"] == 4
    with pytest.raises(ValueError):
        FixedRateLoop(0.0)


def test_stop_ends_a_real_wait_at_once() -> None:
    loop = FixedRateLoop(0.5)   # a tick every 2 s: the test would hang if stop() did not end the wait
    ticks = []

    def body() -> None:
        ticks.append(1)
        loop.stop()

    loop.run(body)
    assert ticks == [1] and loop.stopping
