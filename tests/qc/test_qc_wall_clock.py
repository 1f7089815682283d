"""The simulated QC cell on a wall clock (the daemon running it in real time): frames are rendered and
images processed off the tick thread, and nothing is left running when the station closes."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from cell.clock import WallClock
from cell.records import PartRecords
from cell.station.runtime import Station, StationOptions


def test_a_locate_on_a_wall_clock_runs_off_the_tick_and_leaves_no_thread(tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    import skills.quality.photo as photo

    jobs: list[bool] = []

    class Recorded(photo.VisionJob):  # type: ignore[type-arg]
        def __init__(self, work: Any, *, inline: bool, name: str = "vision") -> None:
            jobs.append(inline)
            super().__init__(work, inline=inline, name=name)

    monkeypatch.setattr(photo, "VisionJob", Recorded)
    clock = WallClock(0.02)
    records = PartRecords(tmp_path / "wall.sqlite", "qc_station", clock=clock, sim=True)
    station = Station.open("qc_station", options=StationOptions(sim=True, seed=2, clock=clock, records=records,
                                                                sim_overrides={"parts": 1}))
    station.connect()
    names: set[str] = set()
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not any(p.last_step == "picked" for p in records.parts()):
            station.tick()
            names.update(t.name for t in threading.enumerate())
            time.sleep(0.02)
        assert station.alarms.active() == []
        (record,) = records.parts()
        assert record.last_step == "picked" and record.located["part"] in ("bracket", "plate", "disc", "l_part")
        # The flange camera rendered on its own thread, and the locate ran on a job thread of its own.
        assert "sim camera flange_camera" in names
        assert jobs and not any(jobs)
    finally:
        station.close()
        records.close()
    assert not [t for t in threading.enumerate() if t.name.startswith("sim camera")]
