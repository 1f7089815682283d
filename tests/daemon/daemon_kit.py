"""A `cell daemon` subprocess on a simulated station, spoken to with real HTTP (urllib).

The daemon's stderr goes to a log file (no reader thread to leak); its URL is read from the
"listening on" line. Every wait is bounded and fails with the log's tail, so a broken daemon shows why.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
STATIONS = HERE / "stations"
PLUGIN = HERE / "plugin"
# The standard's table, written out by hand in the lifecycle tests (not generated from cell.lifecycle).
_PACKML = HERE.parent / "lifecycle" / "test_packml.py"


@contextlib.contextmanager
def systemd_socket(path: Path) -> Iterator[list[str]]:
    """A datagram socket standing in for systemd's $NOTIFY_SOCKET, read all along by a thread (the
    kernel queues only a few datagrams: `net.unix.max_dgram_qlen`, 10 by default); yields every line heard."""
    heard: list[str] = []
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    sock.settimeout(0.2)
    done = threading.Event()

    def listen() -> None:
        while not done.is_set():
            with contextlib.suppress(TimeoutError):
                heard.extend(sock.recv(4096).decode().split("\n"))

    reader = threading.Thread(target=listen, name="systemd-socket", daemon=True)
    reader.start()
    try:
        yield heard
    finally:
        done.set()
        reader.join(5.0)
        sock.close()


def packml_standard() -> Any:
    """tests/lifecycle/test_packml.py as a module: its STANDARD table, PATHS and COMMAND_ORDER."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("packml_standard_for_daemon", _PACKML)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class DaemonProcess:
    """One daemon. `start()` waits until it listens; `stop()` ends it by its pid (SIGKILL as a last resort)."""

    def __init__(self, station: Path, data_dir: Path, *, args: Sequence[str] = (), plugin: bool = False,
                 env: dict[str, str] | None = None, log_name: str = "daemon.log", sim: bool = True) -> None:
        """`sim`: with ``--sim`` (False: real devices, such as the UR emulator on loopback)."""
        self.station = station
        self.sim = sim
        self.data_dir = data_dir
        self.args = list(args)
        self.plugin = plugin
        self.extra_env = env or {}
        self.log_path = data_dir / log_name
        self.proc: subprocess.Popen[bytes] | None = None
        self.url = ""
        self._token: str | None = None

    # -- process ------------------------------------------------------------------------------------
    def start(self, timeout_s: float = 60.0) -> DaemonProcess:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "CELL_DATA_DIR": str(self.data_dir), "PYTHONUNBUFFERED": "1", **self.extra_env}
        for inherited in ("JOURNAL_STREAM", "NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
            if inherited not in self.extra_env:
                env.pop(inherited, None)   # a test runner under systemd must not leak these in
        if self.plugin:
            env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PLUGIN), env.get("PYTHONPATH", "")) if p)
        cmd = [sys.executable, "-m", "cell", "daemon", str(self.station), *(["--sim"] if self.sim else []),
               "--port", "0", *self.args]
        log = self.log_path.open("ab")
        try:
            self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=log, env=env)
        finally:
            log.close()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = re.search(r"listening on (http://\S+)", self.log())
            if match:
                self.url = match.group(1)
                return self
            if self.proc.poll() is not None:
                raise AssertionError(f"the daemon exited with {self.proc.returncode}:\n{self.log()}")
            time.sleep(0.05)
        self.stop()
        raise AssertionError(f"the daemon did not listen within {timeout_s} s:\n{self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def signal(self, signum: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(signum)

    def wait(self, timeout_s: float = 60.0) -> int:
        assert self.proc is not None
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f"the daemon did not exit within {timeout_s} s:\n{self.log()[-3000:]}") from None

    def kill9(self) -> None:
        assert self.proc is not None
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(timeout=30)

    def stop(self, *, orderly: bool = False) -> None:
        """End the daemon; safe to call twice. Two signals at once (Stop, then Abort: quick) unless
        `orderly`; SIGKILL if it does not go."""
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        if not orderly:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=30)

    # -- HTTP ---------------------------------------------------------------------------------------
    @property
    def token(self) -> str:
        if self._token is None:
            self._token = (self.data_dir / "daemon.token").read_text().strip()
        return self._token

    @property
    def engineer_token(self) -> str:
        return (self.data_dir / "engineer.token").read_text().strip()

    def request(self, method: str, path: str, body: Any = None, *, token: str | None = None,
                raw: bytes | None = None, headers: dict[str, str] | None = None) -> tuple[int, Any]:
        data = raw if raw is not None else (json.dumps(body).encode() if body is not None else None)
        hdrs = {"Content-Type": "application/json", **(headers or {})}
        if token is not None:
            hdrs["Authorization"] = f"Bearer {token}"
        req = urllib.request.Request(self.url.rstrip("/") + path, data=data, headers=hdrs, method=method)
        try:
            with urllib.request.urlopen(req, timeout=15) as response:
                payload = response.read()
                kind = response.headers.get("Content-Type", "")
                return response.status, json.loads(payload) if "json" in kind else payload.decode()
        except urllib.error.HTTPError as exc:
            payload = exc.read()
            return exc.code, json.loads(payload) if payload else {}

    def get(self, path: str) -> Any:
        code, payload = self.request("GET", path)
        assert code == 200, (code, payload)
        return payload

    def status(self) -> dict[str, Any]:
        status: dict[str, Any] = self.get("/api/status")
        return status

    def post(self, path: str, body: Any = None, *, engineer: bool = False) -> tuple[int, Any]:
        token = self.engineer_token if engineer else self.token
        return self.request("POST", path, body if body is not None else {}, token=token)

    def command(self, name: str) -> tuple[int, Any]:
        return self.post("/api/command", {"command": name})

    def ok(self, name: str) -> dict[str, Any]:
        code, payload = self.command(name)
        assert code == 200, (name, code, payload)
        reply: dict[str, Any] = payload
        return reply

    def hook(self, device: str, hook: str, *args: Any) -> Any:
        code, payload = self.post("/api/sim/hook", {"device": device, "hook": hook, "args": list(args)})
        assert code == 200, (device, hook, code, payload)
        return payload

    def wait_for(self, what: str, predicate: Callable[[dict[str, Any]], bool], timeout_s: float = 20.0,
                 ) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        status: dict[str, Any] = {}
        while time.monotonic() < deadline:
            status = self.status()
            if predicate(status):
                return status
            time.sleep(0.02)
        raise AssertionError(f"{what}: not within {timeout_s} s; last status state={status.get('state')} "
                             f"alarms={status.get('alarms')}\n{self.log()[-3000:]}")

    def wait_state(self, state: str, timeout_s: float = 20.0) -> dict[str, Any]:
        return self.wait_for(f"state {state}", lambda s: s["state"] == state, timeout_s)


def gate(daemon: DaemonProcess, signal: str, value: bool) -> None:
    """Drive a gate input of the gated test station (digital_in6: Execute, digital_in7: acting states)."""
    daemon.hook("robot", "set_input", signal, value)


def to_stopped(daemon: DaemonProcess) -> None:
    """Back to Stopped from anywhere: Abort, let Aborting finish, Clear, let Clearing finish."""
    state = daemon.status()["state"]
    if state == "Stopped":
        return
    gate(daemon, "digital_in6", False)
    gate(daemon, "digital_in7", True)
    if state not in ("Aborting", "Aborted"):
        daemon.ok("abort")
    daemon.wait_state("Aborted")
    daemon.ok("clear")
    daemon.wait_state("Stopped")
    gate(daemon, "digital_in7", False)
