"""A spawned cell: one ``cell daemon LINE --cell NAME --opcua ENDPOINT`` process on this machine.

The process gets its own data directory (its token, OPC UA password and certificate, part records),
its log in ``daemon.log`` there, and on Linux the kernel's parent-death signal, so a supervisor that
dies without its shutdown (SIGKILL) takes its cells with it instead of leaving orphans.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

log = logging.getLogger("cell.line")
PR_SET_PDEATHSIG = 1
SYSTEMD_ONLY_FOR_THE_UNIT = ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID")


def _die_with_parent() -> None:   # runs in the child between fork and exec
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)


class CellProcess:
    def __init__(self, name: str, line_path: Path, endpoint: str, data_dir: Path, *, sim: bool,
                 seed: int | None = None, mqtt: str | None = None, sim_speed: float = 1.0) -> None:
        self.name = name
        self.line_path = line_path
        self.endpoint = endpoint
        self.data_dir = data_dir
        self.sim = sim
        self.seed = seed
        self.mqtt = mqtt
        self.sim_speed = sim_speed
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self._log: IO[bytes] | None = None

    @property
    def log_path(self) -> Path:
        return self.data_dir / "daemon.log"

    @property
    def password_path(self) -> Path:
        return self.data_dir / "opcua.password"

    def argv(self) -> list[str]:
        argv = [sys.executable, "-m", "cell", "daemon", str(self.line_path), "--cell", self.name,
                "--opcua", self.endpoint, "--port", "0"]
        if self.sim:
            argv.append("--sim")
        if self.seed is not None:
            argv += ["--seed", str(self.seed)]
        if self.mqtt is not None:
            argv += ["--mqtt", self.mqtt]
        if self.sim_speed != 1.0:
            argv += ["--sim-speed", f"{self.sim_speed:g}"]
        return argv

    def start(self) -> None:
        self.data_dir.mkdir(parents=True, exist_ok=True)
        if self._log is None:
            self._log = open(self.log_path, "ab")   # noqa: SIM115   (kept open while the process lives)
        # systemd's variables are the supervisor's (the unit's main process): a cell that inherited them
        # would tell systemd it is the service (READY=1, MAINPID=its own pid).
        env = {key: value for key, value in os.environ.items() if key not in SYSTEMD_ONLY_FOR_THE_UNIT}
        env["CELL_DATA_DIR"] = str(self.data_dir)
        self.proc = subprocess.Popen(self.argv(), stdin=subprocess.DEVNULL, stdout=self._log,
                                     stderr=subprocess.STDOUT, env=env, preexec_fn=_die_with_parent)
        self.starts += 1
        log.info("cell %s: started pid %d (%s)", self.name, self.proc.pid, self.endpoint)

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def exit_code(self) -> int | None:
        return self.proc.poll() if self.proc is not None else None

    def last_log_line(self) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").strip().splitlines()
        except OSError:
            return ""
        return lines[-1] if lines else ""

    def password(self) -> str | None:
        try:
            return self.password_path.read_text().strip() or None
        except OSError:
            return None

    def stop(self, timeout_s: float) -> None:
        """SIGTERM (the daemon's Stop-then-exit), then SIGKILL after `timeout_s`; waits for the exit."""
        proc = self.proc
        if proc is None:
            return
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                proc.send_signal(signal.SIGCONT)   # a stopped (SIGSTOP) process cannot hear SIGTERM
                proc.terminate()
            deadline = time.monotonic() + timeout_s
            while proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.05)
            if proc.poll() is None:
                log.warning("cell %s: did not stop within %g s; killed", self.name, timeout_s)
                proc.kill()
                proc.wait(10)
        log.info("cell %s: exited %s", self.name, proc.returncode)

    def close(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None
