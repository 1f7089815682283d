"""A hot reload under recording: the new version of a tree starts a new segment, so the tree at any tick,
before or after the reload, is rebuilt from the recording with the nodes of the version that ran then."""

from __future__ import annotations

from pathlib import Path

from recording_kit import make_station, open_station, options, statuses, verify

from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.daemon.reload import ReloadWatcher, build_version
from cell.lifecycle import PackMLState
from cell.recording import Recorder
from cell.recording.readback import node_statuses, read_segment
from cell.station.runtime import Station

S = PackMLState


def _run_to(station: Station, controller: StationController, state: PackMLState) -> None:
    for _ in range(2000):
        if controller.lifecycle.state is state:
            return
        controller.tick()
        station.advance()
    raise AssertionError(f"not {state.name}: {controller.lifecycle.state.name}")


def _produce(station: Station, controller: StationController) -> None:
    for _ in range(500):   # a halted arm brakes to rest before Reset is accepted
        if not controller.causes():
            break
        controller.tick()
        station.advance()
    controller.command("reset", "test")
    _run_to(station, controller, S.Idle)
    controller.command("start", "test")
    _run_to(station, controller, S.Execute)


def test_a_reloaded_tree_is_recorded_with_its_new_nodes(tmp_path: Path) -> None:
    toml = make_station(tmp_path / "trees")
    xml = toml.with_suffix(".xml")
    station = open_station(toml)
    recorder = Recorder.attach(station, options(tmp_path / "reload.rrd", flush_s=0.5, snapshot_s=1.0))
    controller = StationController(station, acting_ids={}, policy=read_alarm_policy(station.config))
    controller.reload = ReloadWatcher(station)
    live: dict[int, dict[str, str]] = {}
    try:
        _produce(station, controller)
        for _ in range(30):
            controller.tick()
            station.advance()
        before = station.tick_count
        live[before] = statuses(station)
        controller.command("stop", "test")
        _run_to(station, controller, S.Stopped)

        xml.write_text(xml.read_text(encoding="utf-8").replace('name="go to ready"', 'name="go home first"'),
                       encoding="utf-8")
        controller.install(build_version(station, 2))
        _produce(station, controller)
        for _ in range(200):
            controller.tick()
            station.advance()
            if station.tick_count % 17 == 0:
                live[station.tick_count] = statuses(station)
        assert any(s.get("go home first") == "RUNNING" for s in live.values()), "the renamed node never ran"
    finally:
        recorder.close()
        station.close()
    # The new version started a new segment: each segment has one layout of the tree.
    paths = [Path(p) for p in recorder.stats.segments]
    assert len(paths) == 2
    assert all(verify(p).returncode == 0 for p in paths)
    old, new = (read_segment(p) for p in paths)
    first_new = min(t for t, _ in new.times("/tree/Main/snapshot"))
    for tick, expected in live.items():
        holder = new if tick >= first_new else old
        assert node_statuses(holder, "Main", tick) == expected, f"tick {tick}"
    assert "go to ready" in node_statuses(old, "Main", before)
    assert "go home first" in node_statuses(new, "Main", first_new)
