"""The SCARA station's event log is the same on every run of the same seed: the vision skills report
what they found in station terms, and how long the image took to process (wall time, different on
every run and machine) only on the telemetry bus, where the recording plots it."""

from __future__ import annotations

import re
from typing import Any

from scara_station_kit import run, station

# A wall-clock figure of any kind in a message: "(83.6 ms)", "12 ms", "0.084 s of CPU".
WALL_TIME = re.compile(r"\d+(\.\d+)?\s*ms\b")


def events_and_timings(seed: int) -> tuple[list[str], list[dict[str, Any]]]:
    timings: list[dict[str, Any]] = []
    with station(parts=2, seed=seed) as st:
        st.telemetry.subscribe(lambda topic, payload: timings.append(payload), topics=["vision_compute"])
        run(st)
        events = [f"{e.time:.3f} {e.kind} {e.source}: {e.message}" for e in st.events.events]
    return events, timings


def test_the_event_log_is_the_same_twice_and_quotes_no_compute_time() -> None:
    first, timings = events_and_timings(seed=5)
    again, _ = events_and_timings(seed=5)
    located = [line for line in first if " hole at " in line or " cylinder at " in line]
    assert len(located) == 4, first                  # a cylinder and a hole per part
    assert not [line for line in first if WALL_TIME.search(line)]
    assert first == again
    # The compute time is still measured, for the recording: one figure per image searched.
    assert len(timings) == len(located)
    assert {t["what"] for t in timings} == {"hole", "cylinder"}
    assert all(t["compute_ms"] > 0.0 and t["node"] for t in timings)
