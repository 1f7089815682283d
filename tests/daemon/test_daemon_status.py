"""`/api/status` as one snapshot of one tick boundary, encoded once per version, and the control API's
process supervised: killed with -9, it comes back on the same port while the station runs on."""

from __future__ import annotations

import gzip
import json
import os
import signal
import threading
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from daemon_kit import STATIONS, DaemonProcess

from cell.alarms import Alarm
from cell.clock import SimClock
from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import read_alarm_policy
from cell.daemon.controller import StationController
from cell.daemon.http_api import ControlAPI, accepts_gzip
from cell.daemon.runner import Daemon, DaemonOptions
from cell.daemon.status_body import StatusBody
from cell.lifecycle import PackMLState
from cell.station.config import load_station_config
from cell.station.runtime import Station, StationOptions
from cell.tree.document import load_document
from cell.tree.registry import NodeRegistry

S = PackMLState

TOML = """
[station]
tick_hz = 50

[devices]
robot = { kind = "ur_rtde", host = "192.168.1.10" }
io = "robot"
gripper = { kind = "io_vacuum", io = "robot", output = "tool_out0", sensor = "tool_in0" }

[sim]
world = "basic_cell"
part_every_s = 1000.0
"""


def _daemon(tmp_path: Path, main: str) -> tuple[Station, StationController, Daemon]:
    """A station, its controller and the daemon's status side, in this process on the simulated clock."""
    (tmp_path / "unit.xml").write_text(f'<root BTCPP_format="4" main_tree_to_execute="Main">'
                                       f'<BehaviorTree ID="Main">{main}</BehaviorTree></root>')
    (tmp_path / "unit.toml").write_text(TOML)
    config = load_station_config(tmp_path / "unit.toml")
    station = Station(config, NodeRegistry.default(), StationOptions(sim=True, clock=SimClock(0.02)))
    station.build()
    acting = read_acting_trees(config, load_document(config.tree_path))
    controller = StationController(station, acting_ids=acting, policy=read_alarm_policy(config), sim_hooks=True)
    station.connect()
    daemon = Daemon(DaemonOptions(station=str(tmp_path / "unit.toml"), sim=True))
    daemon._watch_status(controller)
    return station, controller, daemon


def _tick_until(station: Station, controller: StationController, state: PackMLState, limit: int = 500) -> None:
    for _ in range(limit):
        if controller.lifecycle.state is state:
            return
        controller.tick()
        station.advance()
    raise AssertionError(f"not {state.name} after {limit} ticks: {controller.lifecycle.state.name}")


# Fails after five ticks in Execute, so snapshots of Execute are published before the failure.
FAILS_SOON = '<WaitForDigitalInput signal="digital_in5" timeout_ms="100"/>'


def _codes(entries: list[dict[str, Any]]) -> list[str]:
    return [entry["code"] for entry in entries]


def test_a_status_read_between_an_alarm_and_its_state_change_sees_neither(tmp_path: Path) -> None:
    station, controller, daemon = _daemon(tmp_path, FAILS_SOON)
    read_mid_tick: list[dict[str, Any]] = []

    def read_now(alarm: Alarm) -> None:
        # Runs inside the tick that raised the alarm, before the reaction stops the station: a reader
        # on another thread could be exactly here.
        if alarm.code == "tree_failure":
            read_mid_tick.append(daemon.status())
            read_mid_tick.append(json.loads(daemon.status_body().body))

    station.alarms.subscribe(read_now)
    controller.command("reset", "test")
    _tick_until(station, controller, S.Idle)
    controller.command("start", "test")
    _tick_until(station, controller, S.Stopped)
    assert len(read_mid_tick) == 2
    for status in read_mid_tick:
        # The instant before that tick, whole: still Execute, and no trace of the alarm anywhere.
        assert status["state"] == "Execute"
        assert "tree_failure" not in _codes(status["alarm_history"]) + _codes(status["alarms"])
        assert status["first_out"] is None and status["causes"] == []
    after = daemon.status()
    assert after["state"] == "Stopped" and after["version"] > read_mid_tick[0]["version"]
    assert _codes(after["alarms"]) == ["tree_failure"] and after["first_out"]["code"] == "tree_failure"
    assert [c["new"] for c in after["history"]][-2:] == ["Stopping", "Stopped"]


def test_many_reads_during_faults_are_each_one_instant(tmp_path: Path) -> None:
    """Reads on another thread while the tick thread raises faults: every status that shows a
    stop-class alarm shows the state it moved the station to, and no status shows the reverse."""
    station, controller, daemon = _daemon(tmp_path, FAILS_SOON)
    done = threading.Event()
    bad: list[str] = []
    reads = 0

    def reader() -> None:
        nonlocal reads
        while not done.is_set():
            status = json.loads(daemon.status_body().body)
            reads += 1
            failed = "tree_failure" in _codes([a for a in status["alarm_history"] if a["cleared_time"] is None])
            if failed and status["state"] in ("Execute", "Starting", "Idle", "Resetting"):
                bad.append(f"{status['state']} with an active tree_failure (version {status['version']})")
            if not failed and status["state"] in ("Stopping", "Stopped") and status["first_out"] is not None:
                bad.append(f"{status['state']} with a first-out but no active alarm")

    thread = threading.Thread(target=reader)
    thread.start()
    try:
        for _ in range(5):
            controller.command("reset", "test")
            _tick_until(station, controller, S.Idle)
            controller.command("start", "test")
            _tick_until(station, controller, S.Stopped)
    finally:
        done.set()
        thread.join(timeout=30)
    assert reads > 0 and bad == []


def test_the_body_is_built_once_per_snapshot_version(tmp_path: Path) -> None:
    _station, controller, daemon = _daemon(tmp_path, "<AlwaysSuccess/>")
    assert daemon.bodies is not None
    first = daemon.status_body()
    assert all(daemon.status_body() is first for _ in range(50))
    builds = daemon.bodies.builds
    controller.command("reset", "test")   # a command changes the snapshot: a new version, a new body
    controller.tick()
    second = daemon.status_body()
    assert second.key != first.key and daemon.bodies.builds == builds + 1
    assert json.loads(second.body)["state"] in ("Resetting", "Idle")
    assert json.loads(second.body)["version"] == controller.snapshot()["version"]


def test_a_command_is_answered_once_its_tick_is_published(tmp_path: Path) -> None:
    """Read your own writes: the answer to a command arrives only after the snapshot that shows it."""
    station, controller, daemon = _daemon(tmp_path, "<AlwaysSuccess/>")
    seen: dict[str, Any] = {}
    ticking = threading.Thread(target=lambda: seen.update(answer=controller.requests.ask("command", "test", 30.0,
                                                                                         command="reset")))
    ticking.start()
    for _ in range(3000):
        if "answer" in seen:
            break
        controller.tick()
        station.advance()
    ticking.join(timeout=30)
    assert seen["answer"]["entered"] == "Resetting"
    assert daemon.status()["state"] in ("Resetting", "Idle")


# -- over HTTP ----------------------------------------------------------------------------------------------
class Versioned:
    """A stand-in backend that encodes its own status (as the daemon does), counting how often."""

    token_hint = "the token is in /nowhere"
    sim = False

    def __init__(self) -> None:
        self.body = StatusBody.of("1", {"state": "Idle", "events": ["x" * 30_000]})
        self.asked = 0

    def status(self) -> dict[str, Any]:
        raise AssertionError("a backend with status_body is never asked for a dict")

    def status_body(self) -> StatusBody:
        self.asked += 1
        return self.body

    def alarms(self) -> dict[str, Any]:
        return {}

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        return {}

    def reload_check(self) -> dict[str, Any]:
        return {}

    def camera_jpeg(self, camera: str) -> bytes | None:
        return None


@pytest.fixture
def versioned() -> Iterator[tuple[ControlAPI, Versioned]]:
    backend = Versioned()
    server = ControlAPI(backend, "t" * 43, "127.0.0.1", 0).start()
    yield server, backend
    server.close()


def _get(url: str, **headers: str) -> tuple[dict[str, str], bytes]:
    request = urllib.request.Request(url, headers={"Accept-Encoding": "identity", **headers})
    with urllib.request.urlopen(request, timeout=10) as response:
        return dict(response.headers), response.read()


def test_the_status_is_served_as_encoded_and_gzip_to_who_asks(versioned: tuple[ControlAPI, Versioned]) -> None:
    server, backend = versioned
    headers, plain = _get(server.url + "api/status")
    assert plain == backend.body.body and "Content-Encoding" not in headers
    assert headers["Vary"] == "Accept-Encoding"
    headers, packed = _get(server.url + "api/status", **{"Accept-Encoding": "br;q=1, gzip;q=0.5"})
    assert headers["Content-Encoding"] == "gzip" and gzip.decompress(packed) == backend.body.body
    assert len(packed) < len(plain) // 10
    headers, plain_again = _get(server.url + "api/status", **{"Accept-Encoding": "gzip;q=0"})
    assert "Content-Encoding" not in headers and plain_again == plain


def test_accept_encoding_is_read_as_rfc_9110_says() -> None:
    for yes in ("gzip", "deflate, gzip", "GZIP;q=0.1", "*", "x-gzip", "br, *;q=0.5"):
        assert accepts_gzip(yes), yes
    for no in (None, "", "identity", "br", "gzip;q=0", "*;q=0", "gzip;q=0, *", "gzip;q=zero"):
        assert not accepts_gzip(no), no


def test_the_live_stream_sends_the_same_bytes(versioned: tuple[ControlAPI, Versioned]) -> None:
    server, backend = versioned
    request = urllib.request.Request(server.url + "api/events")
    with urllib.request.urlopen(request, timeout=10) as stream:
        lines = [stream.readline() for _ in range(5)]
    data = next(line for line in lines if line.startswith(b"data: "))
    assert data == b"data: " + backend.body.body + b"\n"


# -- the control API's process, supervised ---------------------------------------------------------------------
@pytest.fixture
def lone(tmp_path: Path) -> Iterator[DaemonProcess]:
    daemon = DaemonProcess(STATIONS / "gated.toml", tmp_path / "lone").start()
    yield daemon
    daemon.stop()


def test_a_killed_api_process_comes_back_on_the_same_port_with_an_alarm(lone: DaemonProcess) -> None:
    before = lone.wait_for("the API's process", lambda s: s["control_api"]["up"])
    api = before["control_api"]
    assert api["restarts"] == 0 and api["pid"] != before["pid"]
    os.kill(api["pid"], signal.SIGKILL)
    after = lone.wait_for("a new API process", lambda s: s["control_api"]["restarts"] == 1 and
                          s["control_api"]["up"] and "api_down" in _codes(s["alarm_history"]), timeout_s=60)
    assert after["control_api"]["pid"] != api["pid"] and after["control_api"]["last_exit"] == -signal.SIGKILL
    assert after["pid"] == before["pid"] and after["tick"] > before["tick"]   # the station ran on
    (alarm,) = [a for a in after["alarm_history"] if a["code"] == "api_down"]
    assert alarm["alarm_class"] == "info" and alarm["source"] == "control_api"
    # Cleared once the API is back (maybe a tick after the status that first showed it up).
    lone.wait_for("the alarm cleared", lambda s: [a["cleared_time"] is not None for a in s["alarm_history"]
                                                  if a["code"] == "api_down"] == [True])
    assert "the control API's process exited (code -9)" in lone.log()
    assert lone.ok("reset")["entered"] == "Resetting"   # commands work again: the token reached the new one


def test_the_counters_follow_every_commit_and_only_then_query(tmp_path: Path) -> None:
    """Counters read on the tick thread: right after a commit (no half-second cache), and two parts that
    finish at the same station time are both in the OEE's list."""
    from cell.daemon.counters import PartCounters
    from cell.records import PartRecords

    clock = SimClock(0.02)
    records = PartRecords(tmp_path / "parts.sqlite", "unit", clock=clock, sim=True)
    counters = PartCounters(tmp_path / "parts.sqlite", records.run_id, "unit")
    assert counters.read()["counters"]["parts_in"] == 0 and counters.finished() == []
    first, second = records.begin(), records.begin()
    assert counters.read()["counters"]["in_progress"] == 2
    unchanged = counters.read()
    assert counters.read() is unchanged   # nothing committed since: the cached answer, no query
    records.finish(first, verdict="accept", reasons=[], destination="good")
    records.finish(second, verdict="reject", reasons=["too small"], destination="bad")   # the same station time
    assert counters.read()["counters"] == {"parts_in": 2, "accepted": 1, "rejected": 1, "in_progress": 0,
                                                "interrupted": 0, "recovered": 0}
    assert counters.finished() == [(0.0, True), (0.0, False)]
    clock.advance(5)
    third = records.begin()
    records.finish(third, verdict="ok", reasons=[], destination="good")
    assert counters.finished() == [(0.0, True), (0.0, False), (0.1, True)]
    assert counters.read()["last_finished"]["id"] == third
    counters.close()
    records.close()


def test_the_pair_carries_a_status_body_as_raw_bytes_after_its_line() -> None:
    import socket

    from cell.daemon.http_process import _lines, _send

    ours, theirs = socket.socketpair()
    lock = threading.Lock()
    body = StatusBody.of("7.1", {"state": "Execute", "text": "two\nlines and a ï"})
    _send(ours, lock, {"id": 1, "key": body.key, "watched": body.watched}, body.body)
    _send(ours, lock, {"id": 2, "same": True})
    _send(ours, lock, {"id": 3, "key": "8.2", "watched": ""}, b'{"state": "Held"}\n{"not": "a line"}')
    ours.close()
    messages = list(_lines(theirs.makefile("rb")))
    theirs.close()
    assert messages == [{"id": 1, "key": "7.1", "watched": body.watched, "bytes": body.body},
                        {"id": 2, "same": True},
                        {"id": 3, "key": "8.2", "watched": "", "bytes": b'{"state": "Held"}\n{"not": "a line"}'}]
    assert json.loads(body.body)["text"] == "two\nlines and a ï" and b"\n" not in body.body
