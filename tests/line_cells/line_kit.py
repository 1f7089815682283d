"""A `cell line` supervisor subprocess for the line tests, and bounded polls of its status API."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cell.ports import free_loopback_port as free_port

HERE = Path(__file__).resolve().parent
STATIONS = HERE / "stations"
PLUGIN = HERE.parent / "daemon" / "plugin"     # the daemon tests' part-record skills
if str(HERE.parent / "daemon") not in sys.path:
    sys.path.insert(0, str(HERE.parent / "daemon"))

from daemon_kit import systemd_socket  # noqa: E402   (tests/daemon: a stand-in for systemd's socket)

__all__ = ["STATIONS", "Supervisor", "cell_of", "executing", "free_port", "pid_alive", "systemd_socket"]


def cell_of(status: dict[str, Any], name: str) -> dict[str, Any]:
    """One cell's entry in the supervisor's status."""
    cell: dict[str, Any] = status["cells"][name]
    return cell


def executing(status: dict[str, Any]) -> bool:
    """Every cell reachable, in Execute and held by nobody."""
    return all(c["reachable"] and (c["tags"] or {}).get("state") == "Execute" and c["held_by"] is None
               for c in status["cells"].values())


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie is gone for our purpose (its parent has not reaped it yet)
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


class Supervisor:
    """`cell line LINE --port P` in its own data directory; `stop()` sends SIGTERM and waits (bounded)."""

    def __init__(self, line: Path, data_dir: Path, *args: str, env: dict[str, str] | None = None) -> None:
        self.line = line
        self.extra_env = env or {}
        self.heard: list[str] = []   # what a stand-in for systemd heard (daemon_kit.systemd_socket)
        self.data_dir = data_dir
        self.port = free_port()
        self.opcua = f"opc.tcp://127.0.0.1:{free_port()}"
        self.args = args
        self.proc: subprocess.Popen[bytes] | None = None
        self.log_path = data_dir / "supervisor.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> Supervisor:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "CELL_DATA_DIR": str(self.data_dir), "PYTHONUNBUFFERED": "1",
               "PYTHONPATH": os.pathsep.join(p for p in (str(PLUGIN), os.environ.get("PYTHONPATH", "")) if p),
               **self.extra_env}
        cmd = [sys.executable, "-m", "cell", "line", str(self.line), "--sim", "--port", str(self.port),
               "--opcua", self.opcua, *self.args]
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        return self

    def status(self) -> dict[str, Any] | None:
        try:
            with urllib.request.urlopen(f"{self.url}/api/status", timeout=5) as reply:
                data: dict[str, Any] = json.load(reply)
                return data
        except OSError:
            return None

    def until(self, check: Callable[[dict[str, Any]], bool], what: str, timeout_s: float = 120.0) -> dict[str, Any]:
        """The status once `check` holds; fails the test with the last status and the log's tail."""
        deadline = time.monotonic() + timeout_s
        last = None
        while time.monotonic() < deadline:
            assert self.proc is not None
            if self.proc.poll() is not None:
                raise AssertionError(f"the supervisor exited {self.proc.returncode} waiting for {what}:\n{self.tail()}")
            last = self.status()
            if last is not None and check(last):
                return last
            time.sleep(0.2)
        raise AssertionError(f"not within {timeout_s:g} s: {what}\nlast status: {json.dumps(last)[:3000]}\n"
                             f"{self.tail()}")

    def command(self, command: str) -> dict[str, Any]:
        token = (self.data_dir / "daemon.token").read_text().strip()
        request = urllib.request.Request(f"{self.url}/api/command", data=json.dumps({"command": command}).encode(),
                                         headers={"Authorization": f"Bearer {token}",
                                                  "Content-Type": "application/json"})
        with urllib.request.urlopen(request, timeout=120) as reply:
            data: dict[str, Any] = json.load(reply)
            return data

    def tail(self, lines: int = 40) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def stop(self, timeout_s: float = 120.0) -> int:
        proc = self.proc
        if proc is None:
            return 0
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
            raise AssertionError(f"the supervisor did not exit within {timeout_s:g} s of SIGTERM:\n"
                                 f"{self.tail()}") from None

    def kill_all(self) -> None:
        """Cleanup after a failed test: the supervisor and any cell it left (by pid, from the last status)."""
        status = self.status() or {}
        pids = [c.get("pid") for c in (status.get("cells") or {}).values() if c.get("pid")]
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        for pid in pids:
            if pid_alive(pid):
                os.kill(pid, signal.SIGCONT)
                os.kill(pid, signal.SIGKILL)
