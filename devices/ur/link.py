"""The parent's side of the ur-rtde worker process: requests with deadlines, and a watchdog.

`WorkerLink` starts ``python -m devices.ur.worker`` as a fresh process (a new interpreter: no
inherited threads or locks, and unlike multiprocessing's ``spawn`` it never re-runs the caller's
main script), talks to it over a socket pair with `multiprocessing.connection.Connection` (pickled
messages) and reads its replies and state reports on one thread. Every request has
a deadline; a request past its deadline, a worker that stops reporting for `stale_after_s`, or a
worker process that exits all end the link (`on_lost` is called once, with the reason and a fault
code) and the process is killed: the sequencer regains control within those bounds whatever the
library or the controller does. The link never restarts itself; the adapter starts a new one when
asked to connect again.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import IO, Any

import devices

ReplyHandler = Callable[[bool, Any], None]
LostHandler = Callable[[str, str], None]
StateHandler = Callable[[dict[str, Any]], None]

_POLL_S = 0.01


@dataclass
class _Pending:
    op: str
    deadline: float
    on_reply: ReplyHandler
    timeout_s: float


class WorkerLink:
    """One worker process; `request()` never blocks, replies come back on the link's thread."""

    def __init__(self, name: str, *, on_state: StateHandler, on_lost: LostHandler,
                 period_s: float = 0.008, stale_after_s: float = 0.5) -> None:
        self.name = name
        self.period_s = period_s
        self.stale_after_s = stale_after_s
        self.stage = "starting the ur-rtde worker process"
        self._on_state = on_state
        self._on_lost = on_lost
        self._lock = threading.Lock()
        self._pending: dict[int, _Pending] = {}
        self._ids = itertools.count(1)
        self._conn: Connection | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None
        self._thread: threading.Thread | None = None
        self._closing = threading.Event()
        self._lost: tuple[str, str] | None = None
        self._last_state = 0.0
        self._watch_states = False

    # -- lifecycle ------------------------------------------------------------------------------
    def start(self) -> None:
        parent, child = socket.socketpair()
        # The library prints to stdout/stderr; keep it out of the cell's terminal but at hand for
        # the fault message (`library_output`).
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (kept open for the worker's lifetime)
        env = dict(os.environ)
        root = str(Path(devices.__file__).resolve().parent.parent)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "devices.ur.worker", str(child.fileno()), repr(self.period_s)],
                pass_fds=(child.fileno(),), stdin=subprocess.DEVNULL, stdout=self._log,
                stderr=subprocess.STDOUT, env=env, close_fds=True)
        finally:
            child.close()
        self._conn = Connection(parent.detach())
        self._thread = threading.Thread(target=self._run, name=f"ur-rtde link ({self.name})", daemon=True)
        self._thread.start()

    def library_output(self, limit: int = 400) -> str:
        """The last lines the worker (ur-rtde) printed, for a fault message."""
        log = self._log
        if log is None:
            return ""
        try:
            log.seek(0, os.SEEK_END)
            size = log.tell()
            log.seek(max(0, size - limit))
            text = log.read().decode(errors="replace")
        except (OSError, ValueError):
            return ""
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        return " / ".join(lines[-3:])

    @property
    def pid(self) -> int | None:
        """The worker's process id while it runs (for diagnostics)."""
        process = self._process
        return process.pid if process is not None and process.poll() is None else None

    @property
    def lost(self) -> tuple[str, str] | None:
        """(reason, code) once the link has ended, else None."""
        return self._lost

    def request(self, op: str, args: dict[str, Any], timeout_s: float, on_reply: ReplyHandler) -> bool:
        """Send a request; `on_reply(ok, value)` runs on the link's thread. False when the link is down."""
        with self._lock:
            if self._lost is not None or self._conn is None:
                return False
            request_id = next(self._ids)
            self._pending[request_id] = _Pending(op, time.monotonic() + timeout_s, on_reply, timeout_s)
            try:
                self._conn.send((request_id, op, args))
            except (OSError, ValueError):
                self._pending.pop(request_id, None)
                return False
        return True

    def close(self, grace_s: float = 1.0) -> None:
        """Ask the worker to stop its script and exit; kill it after `grace_s`; join the thread."""
        self._closing.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(2.0)
        self._thread = None
        process = self._process
        if process is not None and process.poll() is None and self._lost is None and self._conn is not None:
            with contextlib.suppress(OSError, ValueError, subprocess.TimeoutExpired):
                self._conn.send((0, "shutdown", {}))
                process.wait(grace_s)
        self._kill()

    def _kill(self) -> None:
        process = self._process
        if process is not None and process.poll() is None:
            process.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                process.wait(2.0)
        conn = self._conn
        self._conn = None
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()
        log, self._log = self._log, None
        if log is not None:
            with contextlib.suppress(OSError):
                log.close()

    # -- the link's thread ----------------------------------------------------------------------
    def _run(self) -> None:
        while not self._closing.is_set():
            conn = self._conn
            if conn is None:
                return
            try:
                ready = conn.poll(_POLL_S)
                message = conn.recv() if ready else None
            except (EOFError, OSError, ValueError):
                if not self._closing.is_set():
                    self._end(self._death_reason(), "link_lost")
                return
            if message is not None:
                self._dispatch(message)
            self._check_deadlines()

    def _death_reason(self) -> str:
        exitcode = None
        if self._process is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                exitcode = self._process.wait(0.5)
        said = self.library_output()
        said = f" (the library said: {said})" if said else ""
        if exitcode is not None and exitcode < 0:
            return f"the ur-rtde worker process crashed (signal {-exitcode}) while {self.stage}{said}"
        return f"the ur-rtde worker process ended (exit code {exitcode}) while {self.stage}{said}"

    def _dispatch(self, message: tuple[Any, ...]) -> None:
        kind = message[0]
        if kind == "state":
            self._last_state = time.monotonic()
            self._watch_states = True
            self._on_state(message[1])
        elif kind == "stage":
            self.stage = str(message[1])
        elif kind == "reply":
            _, request_id, ok, value = message
            with self._lock:
                pending = self._pending.pop(request_id, None)
            if pending is not None:
                pending.on_reply(bool(ok), value)

    def _check_deadlines(self) -> None:
        now = time.monotonic()
        with self._lock:
            late = [(rid, p) for rid, p in self._pending.items() if now > p.deadline]
        if late:
            _, pending = late[0]
            what = self.stage if pending.op == "connect" else f"waiting for a {pending.op} request"
            self._end(f"no answer within {pending.timeout_s:.1f} s while {what}", "timeout")
            return
        if self._watch_states and now - self._last_state > self.stale_after_s:
            self._end(f"the ur-rtde worker sent no robot state for {now - self._last_state:.1f} s "
                      "(stuck inside the library)", "timeout")

    def abort(self, reason: str, code: str) -> None:
        """End the link now (the owner saw stale or disconnected data): kill the worker."""
        self._end(reason, code)

    def _end(self, reason: str, code: str) -> None:
        """End the link once: fail every pending request, kill the worker, tell the owner."""
        with self._lock:
            if self._lost is not None:
                return
            self._lost = (reason, code)
            pending, self._pending = list(self._pending.values()), {}
        self._closing.set()
        self._kill()
        for p in pending:
            p.on_reply(False, {"message": reason, "kind": code, "link": True})
        self._on_lost(reason, code)
