"""The daemon's small pieces on their own: the token file, the request queue, the shutdown sequence,
systemd notifications, device health, and the HTTP layer in front of a stand-in backend."""

from __future__ import annotations

import json
import os
import socket
import stat
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from unittest.mock import create_autospec

import pytest

from cell.clock import SimClock
from cell.daemon import http_api
from cell.daemon.coming_to_rest import REST_TIMEOUT_S, RestGate
from cell.daemon.health import DeviceHealth
from cell.daemon.http_api import ControlAPI, host_allowed, host_names, is_loopback
from cell.daemon.requests import RequestQueue, TickThreadBusy
from cell.daemon.shutdown import ShutdownSequence
from cell.daemon.systemd import SystemdNotifier
from cell.daemon.token import load_or_create_token, read_token, token_matches
from cell.errors import CellError
from cell.lifecycle import CommandRefused, PackMLState
from devices.base import DeviceFault
from devices.ur.sim import SimUR5

S = PackMLState


# -- the token ------------------------------------------------------------------------------------------
def test_the_token_is_made_once_private_and_compared_properly(tmp_path: Path) -> None:
    path = tmp_path / "data" / "daemon.token"
    token, created = load_or_create_token(path)
    assert created and len(token) >= 40 and stat.S_IMODE(path.stat().st_mode) == 0o600
    assert load_or_create_token(path) == (token, False) and read_token(path) == token
    assert token_matches(token, f"Bearer {token}") and token_matches(token, f"bearer {token}")
    for header in (None, "", token, f"Basic {token}", f"Bearer {token[:-1]}", f"Bearer {token}x",
                   f"Bearer  {token}", f"Bearer {token} ", f"Bearer\t{token}", f" Bearer {token}", "Bearer "):
        assert not token_matches(token, header)
    path.chmod(0o644)
    with pytest.raises(CellError, match=r"can be read by others \(mode 0644\): run chmod 600"):
        read_token(path)
    path.chmod(0o600)
    path.write_text("short\n")
    with pytest.raises(CellError, match="holds no usable token"):
        read_token(path)
    with pytest.raises(CellError, match=r"no token file at .*start the daemon once"):
        read_token(tmp_path / "missing.token")


# -- requests into the tick thread ----------------------------------------------------------------------
def test_an_answered_request_returns_what_the_tick_thread_said() -> None:
    queue = RequestQueue()
    stop = threading.Event()

    def tick_thread() -> None:
        while not stop.is_set():
            for request in queue.drain():
                assert request.reply is not None
                if request.args["command"] == "bad":
                    request.reply.set_exception(CommandRefused("bad", S.Idle, ["Start"], "no"))
                else:
                    request.reply.set_result({"state": "Starting", "origin": request.origin})
            stop.wait(0.005)

    thread = threading.Thread(target=tick_thread)
    thread.start()
    try:
        assert queue.ask("command", "http 1.2.3.4", 5.0, command="start") == {"state": "Starting",
                                                                          "origin": "http 1.2.3.4"}
        with pytest.raises(CommandRefused):
            queue.ask("command", "http", 5.0, command="bad")
    finally:
        stop.set()
        thread.join()


def test_a_request_nobody_took_in_time_is_never_applied_later() -> None:
    queue = RequestQueue()
    with pytest.raises(TickThreadBusy, match="it was not applied"):
        queue.ask("command", "http", 0.05, command="start")
    queue.post("command", "signal SIGTERM", command="stop")
    taken = queue.drain()
    assert [(r.kind, r.args) for r in taken] == [("command", {"command": "stop"})]   # the cancelled one is gone


# -- the shutdown sequence --------------------------------------------------------------------------------
def _commands(queue: RequestQueue) -> list[str]:
    return [r.args["command"] for r in queue.drain()]


def test_first_signal_stops_and_exits_0_once_stopped() -> None:
    queue = RequestQueue()
    shutdown = ShutdownSequence(queue, stop_timeout_s=30.0, abort_timeout_s=10.0)
    assert shutdown.check(S.Execute, now=0.0) is None
    shutdown._on_signal(15, None)
    assert shutdown.check(S.Execute, now=1.0) is None and _commands(queue) == ["stop"]
    assert shutdown.check(S.Stopping, now=2.0) is None
    assert shutdown.check(S.Stopped, now=3.0) == 0


def test_at_rest_already_exits_0_at_once() -> None:
    for state in (S.Stopped, S.Aborted):
        queue = RequestQueue()
        shutdown = ShutdownSequence(queue, stop_timeout_s=30.0, abort_timeout_s=10.0)
        shutdown._on_signal(2, None)
        assert shutdown.check(state, now=0.0) == 0 and _commands(queue) == []


def test_stop_timeout_then_abort_then_exit_1() -> None:
    queue = RequestQueue()
    shutdown = ShutdownSequence(queue, stop_timeout_s=30.0, abort_timeout_s=10.0)
    shutdown._on_signal(15, None)
    shutdown.check(S.Execute, now=0.0)
    assert shutdown.check(S.Stopping, now=29.9) is None
    assert shutdown.check(S.Stopping, now=30.0) is None and _commands(queue) == ["stop", "abort"]
    assert shutdown.check(S.Aborting, now=31.0) is None
    assert shutdown.check(S.Aborted, now=32.0) == 1


def test_an_abort_that_does_not_finish_still_exits() -> None:
    queue = RequestQueue()
    shutdown = ShutdownSequence(queue, stop_timeout_s=1.0, abort_timeout_s=2.0)
    shutdown._on_signal(15, None)
    shutdown.check(S.Execute, now=0.0)
    shutdown.check(S.Stopping, now=1.0)
    assert shutdown.check(S.Aborting, now=2.9) is None
    assert shutdown.check(S.Aborting, now=3.0) == 1


def test_second_signal_aborts_unless_already_at_rest_third_exits_now() -> None:
    queue = RequestQueue()
    shutdown = ShutdownSequence(queue, stop_timeout_s=30.0, abort_timeout_s=10.0)
    shutdown._on_signal(15, None)
    shutdown._on_signal(15, None)   # both before the tick saw either: the Stop goes first
    assert shutdown.check(S.Execute, now=0.0) is None and _commands(queue) == ["stop", "abort"]
    shutdown._on_signal(2, None)
    assert shutdown.check(S.Aborting, now=0.1) == 1

    queue = RequestQueue()
    shutdown = ShutdownSequence(queue, stop_timeout_s=30.0, abort_timeout_s=10.0)
    shutdown._on_signal(15, None)
    shutdown.check(S.Execute, now=0.0)
    shutdown._on_signal(15, None)
    assert shutdown.check(S.Stopped, now=0.1) == 0 and _commands(queue) == ["stop"]


# -- systemd --------------------------------------------------------------------------------------------
def test_notifications_reach_the_socket_and_nothing_happens_without_one(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        sock.bind(str(path))
        sock.settimeout(5.0)
        notifier = SystemdNotifier({"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "2000000"})
        assert notifier.enabled and notifier.watchdog_s == 1.0
        notifier.ready("st: Stopped")
        assert sock.recv(4096).decode().split("\n") == ["READY=1", "STATUS=st: Stopped", f"MAINPID={os.getpid()}"]
        notifier.watchdog(10.0)
        notifier.watchdog(10.5)   # not due yet
        notifier.watchdog(11.0)
        assert [sock.recv(64), sock.recv(64)] == [b"WATCHDOG=1", b"WATCHDOG=1"]
        notifier.close()
    quiet = SystemdNotifier({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"})
    assert not quiet.enabled and quiet.watchdog_s is None
    quiet.ready("x")   # no socket: nothing, no error


# -- device health ----------------------------------------------------------------------------------------
def test_a_standing_fault_is_reported_once_and_its_end_too() -> None:
    robot = SimUR5(SimClock(), name="robot")
    robot.connect(1.0)
    health = DeviceHealth({"robot": robot, "io": robot})
    assert health.poll() == [] and health.roles == ["robot"]
    robot.sim_protective_stop()
    (change,) = health.poll()
    assert change.role == "robot" and change.fault is not None and change.fault.code == "protective_stop"
    assert health.poll() == [] and health.causes()[0].startswith("robot: protective stop")
    # the alias is polled once but reported under both roles, with the same fault
    assert health.to_json()["io"] == health.to_json()["robot"] == {"code": "protective_stop",
                                                                   "reason": change.fault.reason}
    robot.sim_unlock_protective_stop()
    (gone,) = health.poll()
    assert gone.fault is None and gone.previous is not None and health.causes() == []
    assert health.to_json() == {"robot": None, "io": None}


def test_a_health_check_that_raises_is_a_fault_of_that_device() -> None:
    camera = create_autospec(SimUR5, instance=True)
    camera.fault.side_effect = RuntimeError("driver crashed")
    health = DeviceHealth({"camera": camera})
    (change,) = health.poll()
    assert isinstance(change.fault, DeviceFault) and change.fault.code == "health_check"
    assert "RuntimeError: driver crashed" in change.fault.reason


# -- HTTP in front of a stand-in backend ------------------------------------------------------------------
class StandIn:
    """Our own Backend protocol, answered by the test (the HTTP layer is what is under test here)."""

    token_hint = "the token is in /nowhere"
    sim = False

    def __init__(self) -> None:
        self.fail: Exception | None = None
        self.state = "Idle"
        self.churn = 0        # > 0: every status read is new and carries this many bytes of events
        self.reads = 0
        self.gate = threading.Event()
        self.gate.set()

    def status(self) -> dict[str, Any]:
        self.reads += 1
        assert self.gate.wait(timeout=30)
        if self.fail is not None:
            raise self.fail
        if self.churn:
            self.events = getattr(self, "events", 0) + 1
            return {"state": self.state, "events": [self.events, "x" * self.churn]}
        return {"state": self.state}

    def alarms(self) -> dict[str, Any]:
        return {"active": [], "history": []}

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        if self.fail is not None:
            raise self.fail
        return {"kind": kind, "origin": origin, **args}

    def reload_check(self, station: str | None = None) -> dict[str, Any]:
        return {"version": 1}

    def camera_jpeg(self, camera: str) -> bytes | None:
        return None


@pytest.fixture
def api() -> Iterator[tuple[ControlAPI, StandIn]]:
    backend = StandIn()
    server = ControlAPI(backend, "t" * 43, "127.0.0.1", 0).start()
    yield server, backend
    server.close()


def _call(api: ControlAPI, method: str, path: str, body: bytes | None = None,
          token: str | None = "t" * 43, host: str | None = None) -> tuple[int, Any]:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    if host is not None:
        headers["Host"] = host
    if body is not None:
        headers["Content-Type"] = "application/json"
    request = urllib.request.Request(api.url.rstrip("/") + path, data=body, headers=headers, method=method)
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"{}")


def test_the_http_layer_maps_errors_to_status_codes(api: tuple[ControlAPI, StandIn]) -> None:
    server, backend = api
    assert _call(server, "POST", "/api/command", b'{"command": "start"}') == (
        200, {"kind": "command", "origin": "http 127.0.0.1", "command": "start"})
    assert _call(server, "POST", "/api/command", b"x" * (64 * 1024 + 1))[0] == 400
    assert _call(server, "PUT", "/api/command", b"{}")[0] == 405
    assert _call(server, "POST", "/api/sim/hook", b'{"device": "robot", "hook": "protective_stop"}') == (
        404, {"error": "/api/sim/hook is a test hook of simulated runs: start the daemon with --sim"})
    backend.fail = TickThreadBusy("the tick thread did not take the request within 2 s")
    assert _call(server, "POST", "/api/command", b'{"command": "start"}')[0] == 503
    backend.fail = KeyError("surprise")
    code, payload = _call(server, "GET", "/api/status", token=None)
    assert code == 500 and "KeyError" in payload["error"]
    backend.fail = None
    assert _call(server, "GET", "/api/status", token=None) == (200, {"state": "Idle"})   # still serving


def test_loopback_addresses() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.10") and not is_loopback("cell-pc")


def test_host_names_are_checked_by_name_not_by_port() -> None:
    names = host_names("192.168.1.5")
    for good in ("127.0.0.1", "127.0.0.1:8470", "localhost", "LocalHost:1", "[::1]", "[::1]:8470", "192.168.1.5:80"):
        assert host_allowed(good, names), good
    for bad in (None, "", "evil.example", "127.0.0.1.nip.io", "127.0.0.1:x", "[::1", "[::1]x", "::1", "localhost.",
                "127.0.0.2", "[::2]:80", "127.0.0.1:123456"):
        assert not host_allowed(bad, names), bad


class EventReader:
    """A client of /api/events on a thread: collects the (event, data) pairs it reads."""

    def __init__(self, api: ControlAPI) -> None:
        self.sock = socket.create_connection(("127.0.0.1", api.port), timeout=30)
        self.sock.sendall(b"GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: text/event-stream\r\n\r\n")
        self.events: list[tuple[str, Any]] = []
        self.head = b""
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        buffer = b""
        try:
            while chunk := self.sock.recv(1 << 16):
                buffer += chunk
                if not self.head and b"\r\n\r\n" in buffer:
                    self.head, buffer = buffer.split(b"\r\n\r\n", 1)
                for line in buffer.split(b"\n"):
                    if line.startswith(b"event: "):
                        name = line[7:].decode()
                    elif line.startswith(b"data: ") and line.endswith(b"}"):
                        self.events.append((name, json.loads(line[6:])))
                buffer = buffer[buffer.rfind(b"\n") + 1:]
        except OSError:
            pass

    def wait(self, what: str, predicate: Any, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self.events):
                return
            time.sleep(0.02)
        raise AssertionError(f"{what}: not within {timeout_s} s; read {[e for e, _ in self.events]}")

    def close(self) -> None:
        self.sock.close()
        self._thread.join(timeout=10)


def test_the_stream_sends_the_status_then_each_change(api: tuple[ControlAPI, StandIn]) -> None:
    server, backend = api
    reader = EventReader(server)
    try:
        reader.wait("the first status", lambda events: events)
        assert b"text/event-stream" in reader.head and reader.events[0] == ("status", {"state": "Idle"})
        backend.state = "Execute"
        reader.wait("the change", lambda events: ("status", {"state": "Execute"}) in events)
        assert _call(server, "GET", "/api/events", host="evil.example")[0] == 403
    finally:
        reader.close()
    server.close()
    assert server.stream.clients == 0


def test_a_slow_stream_client_is_dropped_and_the_others_keep_up(api: tuple[ControlAPI, StandIn]) -> None:
    server, backend = api
    backend.churn = 256 * 1024   # a new, large status at every sample: a client that never reads falls behind
    slow = socket.socket()
    slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    slow.connect(("127.0.0.1", server.port))
    slow.sendall(b"GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    reader = EventReader(server)
    try:
        deadline = time.monotonic() + 60
        while server.stream.dropped == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert server.stream.dropped == 1 and server.stream.clients == 1
        seen = len(reader.events)
        reader.wait("events after the drop", lambda events: len(events) >= seen + 3)
        assert _call(server, "GET", "/api/status", token=None)[0] == 200
    finally:
        reader.close()
        slow.close()


def test_concurrent_status_requests_share_one_read_and_a_command_makes_it_stale(
        api: tuple[ControlAPI, StandIn], monkeypatch: pytest.MonkeyPatch) -> None:
    server, backend = api
    monkeypatch.setattr(http_api, "STATUS_FRESH_S", 3600.0)   # fresh for the whole test: no timing in it
    backend.gate.clear()   # the first read blocks, as a slow database would
    answers: list[tuple[int, Any]] = []
    threads = [threading.Thread(target=lambda: answers.append(_call(server, "GET", "/api/status", token=None)))
               for _ in range(20)]
    for thread in threads:
        thread.start()
    runner = server._runner
    assert runner is not None and runner.server is not None
    deadline = time.monotonic() + 30
    while len(runner.server.connections) < 20 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert backend.reads == 1 and len(runner.server.connections) == 20
    backend.gate.set()
    for thread in threads:
        thread.join(timeout=30)
    assert answers == [(200, {"state": "Idle"})] * 20 and backend.reads == 1
    backend.state = "Execute"   # what a command does on the tick thread
    assert _call(server, "POST", "/api/command", b'{"command": "start"}')[0] == 200
    assert _call(server, "GET", "/api/status", token=None) == (200, {"state": "Execute"}) and backend.reads == 2


# -- coming to rest ---------------------------------------------------------------------------------------
def test_the_rest_gate_waits_for_motion_to_end_and_is_bounded() -> None:
    clock = SimClock(0.1)
    moving = ["robot: still moving"]
    gate = RestGate(lambda: list(moving), clock.now)
    assert gate.may_complete(S.Execute, "main tree succeeded") and gate.may_complete(S.Aborting, "abort tree")
    assert not gate.may_complete(S.Holding, "Holding has no tree") and gate.waits_in(S.Holding)
    clock.advance(10)   # 1 s
    assert gate.check() == (None, None)
    moving.clear()
    assert gate.check() == ("Holding has no tree; every robot at rest", None) and not gate.waits_in(S.Holding)
    moving.append("robot: still moving")
    assert not gate.may_complete(S.Suspending, "the Suspending tree ended with SUCCESS")
    clock.advance(round((REST_TIMEOUT_S + 1.0) / 0.1))
    cause, overdue = gate.check()
    assert cause is None and overdue is not None and "Suspending: robot: still moving 31 s after" in overdue
    assert gate.check() == (None, None)   # said once
    assert not gate.waits_in(S.Aborting)   # the alarm aborted the station: nothing waits any more


def test_a_client_that_stalls_is_cut_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(http_api, "IDLE_TIMEOUT_S", 0.5)
    monkeypatch.setattr(http_api, "BODY_TIMEOUT_S", 0.5)
    server = ControlAPI(StandIn(), "t" * 43, "127.0.0.1", 0).start()
    try:
        silent = socket.create_connection(("127.0.0.1", server.port), timeout=30)
        silent.sendall(b"GET /api/sta")   # half a request line, then nothing
        assert silent.recv(1024) == b""   # closed by the server, not by this recv's 30 s timeout
        slow = socket.create_connection(("127.0.0.1", server.port), timeout=30)
        slow.sendall(b"POST /api/command HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                     b"Authorization: Bearer " + b"t" * 43 + b"\r\nContent-Length: 100\r\n\r\n{")
        answer = b""
        while b"did not arrive" not in answer and (chunk := slow.recv(4096)):
            answer += chunk
        assert answer.startswith(b"HTTP/1.1 408 ") and b"did not arrive within 0.5 s" in answer
        silent.close()
        slow.close()
        assert _call(server, "GET", "/api/status", token=None)[0] == 200   # still serving
    finally:
        server.close()
