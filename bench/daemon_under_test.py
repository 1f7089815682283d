"""A `cell daemon` subprocess for the benchmarks (bench/daemon_load.py, bench/plant.py): start it with a
private data directory on loopback, wait until it listens (its "listening on" line), read its status,
send it commands with its token, wait for a state, and stop it with SIGTERM (SIGKILL as a last resort).
Every wait is bounded and ends the benchmark with the daemon's log tail.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REQUEST_TIMEOUT_S = 15.0   # `cell ctl`'s


class BenchDaemon:
    """`cell daemon STATION --sim --port 0 ARGS`, its stderr in FOLDER/daemon.log."""

    def __init__(self, station: str | Path, folder: Path, args: Sequence[str] = (), *,
                 env: dict[str, str] | None = None, start_timeout_s: float = 120.0) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.log_path = folder / "daemon.log"
        environment = {**os.environ, "CELL_DATA_DIR": str(folder), **(env or {})}
        for inherited in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "JOURNAL_STREAM"):
            environment.pop(inherited, None)   # a benchmark run under systemd must not talk to it
        with self.log_path.open("ab") as log:
            self.proc = subprocess.Popen([sys.executable, "-m", "cell", "daemon", str(station), "--sim", "--port", "0",
                                          *args], stdout=subprocess.DEVNULL, stderr=log, env=environment)
        self.url = ""   # "http://127.0.0.1:PORT/"
        self._wait_listening(start_timeout_s)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def _wait_listening(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = re.search(r"listening on (http://\S+)", self.log())
            if match:
                self.url = match.group(1).rstrip("/") + "/"
                return
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        self.stop()
        raise SystemExit(f"the daemon did not start:\n{self.log()[-2000:]}")

    @property
    def token(self) -> str:
        return (self.folder / "daemon.token").read_text().strip()

    def status(self) -> dict[str, Any]:
        with urllib.request.urlopen(self.url + "api/status", timeout=REQUEST_TIMEOUT_S) as response:
            status: dict[str, Any] = json.loads(response.read())
            return status

    def command(self, name: str) -> None:
        request = urllib.request.Request(self.url + "api/command", data=json.dumps({"command": name}).encode(),
                                         headers={"Authorization": f"Bearer {self.token}",
                                                  "Content-Type": "application/json"}, method="POST")
        with urllib.request.urlopen(request, timeout=REQUEST_TIMEOUT_S):
            pass

    def wait_state(self, state: str, timeout_s: float = 120.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.status().get("state") == state:
                return
            time.sleep(0.02)
        raise SystemExit(f"the daemon did not reach {state} within {timeout_s:g} s:\n{self.log()[-2000:]}")

    def stop(self) -> None:
        """SIGTERM twice (the second aborts a Stopping that waits for a move), then SIGKILL after 30 s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=30)
