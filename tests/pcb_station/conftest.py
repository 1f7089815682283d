"""Fixtures of the PCB station tests: stations built from the shipped one in a test folder, closed
after the test."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pcb_station_kit import PcbStation, open_station, write_station


@pytest.fixture
def make_station(tmp_path: Path) -> Iterator[Callable[..., PcbStation]]:
    """``make_station(xml=..., board=..., replace=..., seed=..., blackboard=...)``: built and connected."""
    opened: list[PcbStation] = []

    def make(*, seed: int = 1, blackboard: dict[str, Any] | None = None, **files: Any) -> PcbStation:
        folder = tmp_path / f"station{len(opened)}"
        folder.mkdir()
        station = open_station(write_station(folder, **files), seed=seed, blackboard=blackboard)
        opened.append(station)
        return station

    yield make
    for station in opened:
        station.close()
