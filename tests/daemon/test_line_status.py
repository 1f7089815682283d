"""The line daemon's own figures (`cell.daemon.line_status`) from its stations' entries, and the
``[line] output`` key that names the station whose parts are the line's."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from cell.daemon.line_status import LineSnapshot, line_events, line_figures
from cell.errors import ConfigError
from cell.station.line import load_line_config


def _entry(execute_s: float, planned_s: float, good: int, bad: int, ideal: float | None) -> dict[str, Any]:
    return {"production": {"execute_s": execute_s, "planned_s": planned_s, "good": good, "bad": bad,
                           "ideal_cycle_s": ideal},
            "counters": {"parts_in": good + bad, "accepted": good, "rejected": bad}, "last_finished": None}


def test_the_line_oee_takes_the_least_running_station_and_the_outputs_parts() -> None:
    stations = {"feed": _entry(80.0, 100.0, 40, 0, 1.0), "qc": _entry(90.0, 100.0, 36, 4, 1.5)}
    figures = line_figures(stations, "qc")
    oee = figures["oee"]
    assert oee["availability"] == pytest.approx(0.8)                 # least Execute over most planned
    assert oee["performance"] == pytest.approx(1.5 * 40 / 80.0)      # the output's parts at the slowest cycle
    assert oee["quality"] == pytest.approx(1.0 * 0.9)                # rolled yield
    assert oee["oee"] == pytest.approx(0.8 * 0.75 * 0.9)
    assert figures["counters"] == stations["qc"]["counters"] and figures["output"] == "qc"


def test_without_an_ideal_cycle_the_line_has_no_performance_and_no_oee() -> None:
    oee = line_figures({"a": _entry(50.0, 100.0, 3, 1, None)}, "a")["oee"]
    assert oee["availability"] == pytest.approx(0.5) and oee["quality"] == pytest.approx(0.75)
    assert oee["performance"] is None and oee["oee"] is None


def test_events_of_every_station_in_time_order_naming_the_station() -> None:
    events = line_events({"a": {"events": [{"time": 2.0, "source": "robot", "message": "x"}]},
                          "b": {"events": [{"time": 1.0, "source": "io", "message": "y"}]}})
    assert [e["source"] for e in events] == ["b.io", "a.robot"]


def test_line_output_names_a_station_of_the_line(tmp_path: Path) -> None:
    line = tmp_path / "line.toml"
    unit = Path(__file__).resolve().parents[1] / "plant" / "stations" / "unit.toml"
    line.write_text(f'[line]\ntick_hz = 50\noutput = "press"\n\n[line.stations]\nfeed = "{unit}"\n')
    with pytest.raises(ConfigError) as caught:
        load_line_config(line)
    assert str(caught.value).startswith(f"{line}:3: error: line.output: no station 'press' in [line.stations]")
    line.write_text(line.read_text().replace('"press"', '"feed"'))
    assert load_line_config(line).output == "feed"


class _Controller:
    """A station controller's snapshot side: what `LineSnapshot` reads of it."""

    def __init__(self, state: str) -> None:
        self.view: dict[str, Any] = {"version": 1, "state": state, "allowed": ["Reset", "Abort"], "tree": {},
                                     "alarms": [], "events": [], "causes": []}

    def snapshot(self) -> dict[str, Any]:
        return dict(self.view)


def test_the_line_snapshot_is_versioned_by_its_stations_snapshots_and_reads_only_them() -> None:
    a, b = _Controller("Stopped"), _Controller("Stopped")
    stations: Any = [SimpleNamespace(key="a", controller=a), SimpleNamespace(key="b", controller=b)]
    snapshot = LineSnapshot(stations, "b")
    first = snapshot.get()
    assert first["state"] == "Stopped" and first["allowed"] == ["Reset", "Abort"] and first["version"] == 1
    # A station's state moved on its thread but its snapshot has no new version yet: the line's has none.
    a.view["state"] = "Resetting"
    snapshot.publish()
    assert snapshot.get() == first
    a.view.update(version=2, alarms=[{"code": "x", "station": "a"}])
    snapshot.publish()
    second = snapshot.get()
    assert second["version"] == 2 and second["state"] == "a Resetting, b Stopped" and second["state_number"] is None
    assert second["alarms"] == [{"code": "x", "station": "a"}] and "version" not in second["stations"]["a"]
    snapshot.publish()
    assert snapshot.get()["version"] == 2   # nothing new: the same version (the body is encoded once)
