"""The control API in a process of its own, so that serving many clients costs the tick thread nothing.

In the daemon's process the HTTP server's event loop and the tick thread share one interpreter lock:
under 200 polling clients the tick thread waited for it (bench/daemon_load.py: tick lateness p99 and
skipped ticks well above the same load aimed at another process). So the daemon starts ``python -m
cell.daemon.http_process`` with one end of a socket pair and the listening socket; that process runs
`ControlAPI` (aiohttp) unchanged, with a `Backend` that asks the daemon over the pair. Its status reads
are shared (`StatusCache`), and the daemon encodes a status once per snapshot version
(`cell.daemon.status_body`): it sends the body only when the server does not have that version yet.

The daemon binds the listening socket and keeps it: the port is its own, never the server's. If the
server process dies (a crash, kill -9) the daemon runs on, raises an alarm while the API is down, and
starts a new server on the same socket after a backoff (`RESTART_BACKOFF_S`, doubling to
`MAX_BACKOFF_S`; back to the first step once a server has stayed up `STEADY_S`). Connections made
meanwhile wait in the socket's backlog and are answered by the new server.

The pair carries JSON lines; a line with ``"bytes": N`` is followed by N raw bytes (a status body).
Daemon -> server: ``{"config": {...}}`` first (the token travels here, never on the command line),
``{"serve": true}`` once the station is up, replies ``{"id", "ok"}``, ``{"id", "error": {"kind",
...}}`` or for a status ``{"id", "same": true}`` / ``{"id", "key", "watched", "bytes"}``, and
``{"close": true}``. Server -> daemon: ``{"listening": PORT}`` or ``{"failed": reason}``, then calls
``{"id", "call", "args"}``. The server ignores SIGINT and SIGTERM (the daemon's shutdown is the
daemon's) and exits when the daemon closes the pair, so a daemon killed with -9 leaves no server behind.
"""

from __future__ import annotations

import base64
import contextlib
import json
import logging
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from cell.daemon.http_api import BACKLOG, listen
from cell.daemon.requests import BadRequest, NotFound, TickThreadBusy
from cell.daemon.status_body import StatusBody
from cell.errors import CellError
from cell.lifecycle import CommandRefused, PackMLState

log = logging.getLogger("cell.daemon")

START_TIMEOUT_S = 60.0    # the server process imports aiohttp and binds (slow on a loaded machine)
CALL_TIMEOUT_S = 30.0     # longer than any backend call (commands 2 s, reload checks 10 s)
CALLS = ("status", "alarms", "ask", "reload_check", "camera_jpeg")
RESTART_BACKOFF_S = 0.5   # the first wait before a new server; doubled after each failure
MAX_BACKOFF_S = 30.0
STEADY_S = 60.0           # a server up this long resets the backoff


class DaemonError(Exception):
    """An unexpected exception in the daemon while answering (HTTP 500); the daemon logged its traceback."""


def _send(sock: socket.socket, lock: threading.Lock, message: dict[str, Any], payload: bytes = b"") -> None:
    if payload:
        message = {**message, "bytes": len(payload)}
    data = json.dumps(message, default=str).encode() + b"\n" + payload
    with lock:
        sock.sendall(data)


def _lines(stream: Any) -> Any:
    """The messages arriving on `stream` (a socket's file) until it closes; a message's ``bytes`` (a
    length) is replaced by the raw bytes that follow its line."""
    for line in stream:
        message = json.loads(line)
        length = message.get("bytes")
        if isinstance(length, int):
            payload = stream.read(length)
            if len(payload) != length:
                return   # the other side went away mid-message
            message["bytes"] = payload
        yield message


def _error_of(exc: BaseException) -> dict[str, Any]:
    if isinstance(exc, CommandRefused):
        return {"kind": "refused", "command": exc.command, "state": exc.state.name if exc.state else None,
                "allowed": list(exc.allowed), "reason": exc.reason}
    for kind, cls in (("not_found", NotFound), ("bad_request", BadRequest), ("busy", TickThreadBusy)):
        if isinstance(exc, cls):
            return {"kind": kind, "message": str(exc)}
    return {"kind": "internal", "message": f"{type(exc).__name__}: {exc}"}


def _exception_of(error: dict[str, Any]) -> Exception:
    kind = error.get("kind")
    if kind == "refused":
        state = PackMLState[error["state"]] if error.get("state") else None
        return CommandRefused(str(error.get("command")), state, error.get("allowed") or [], str(error.get("reason")))
    cls = {"not_found": NotFound, "bad_request": BadRequest, "busy": TickThreadBusy}.get(str(kind), DaemonError)
    return cls(str(error.get("message")))


# -- the daemon's side -----------------------------------------------------------------------------------
class _Link:
    """One server process and the pair to it."""

    def __init__(self, listener: socket.socket, config: dict[str, Any]) -> None:
        ours, theirs = socket.socketpair()
        self.sock = ours
        self.lock = threading.Lock()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "cell.daemon.http_process", str(theirs.fileno()), str(listener.fileno())],
                pass_fds=(theirs.fileno(), listener.fileno()), stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        self.stream = ours.makefile("rb")
        _send(ours, self.lock, {"config": config})
        ours.settimeout(START_TIMEOUT_S)
        try:
            first = json.loads(self.stream.readline() or b"{}")
        except (TimeoutError, OSError, ValueError):
            first = {"failed": f"the control API's process did not start within {START_TIMEOUT_S:g} s"}
        ours.settimeout(None)
        if "listening" not in first:
            self.stop()
            raise CellError(str(first.get("failed") or "the control API's process exited at start"))
        self.started = time.monotonic()

    def send(self, message: dict[str, Any], payload: bytes = b"") -> None:
        with contextlib.suppress(OSError):   # the server went away; its clients get nothing more
            _send(self.sock, self.lock, message, payload)

    def stop(self) -> None:
        try:
            self.proc.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            log.error("the control API's process did not exit: killing it")
            self.proc.kill()
            self.proc.wait(timeout=15.0)
        self.stream.close()
        self.sock.close()


class HttpProcess:
    """The control API's process, seen from the daemon: the same `url`/`start()`/`close()` as
    `ControlAPI`, and its supervisor. Constructing it binds the port (a port in use fails here, before
    anything moves) and starts the first server."""

    def __init__(self, backend: Any, token: str, host: str = "127.0.0.1", port: int = 0, *,
                 engineer_token: str | None = None) -> None:
        self.backend = backend
        self.host = host
        self._listener = listen(host, port)
        self.port = int(self._listener.getsockname()[1])
        self._pool = ThreadPoolExecutor(4, thread_name_prefix="cell-http-answer")
        self._closing = threading.Event()
        self._serving = False
        self._config = {"token": token, "engineer_token": engineer_token, "host": host, "backlog": BACKLOG,
                        "sim": bool(backend.sim), "token_hint": backend.token_hint,
                        "verbose": logging.getLogger("cell").isEnabledFor(logging.DEBUG)}
        self._state_lock = threading.Lock()
        self.restarts = 0
        self.down_since: float | None = None   # time.time() the server was lost; None while it is up
        self.last_exit: int | None = None
        try:
            self._link = _Link(self._listener, self._config)
        except BaseException:
            self._listener.close()
            raise
        self._supervisor = threading.Thread(target=self._supervise, name="cell-http-link", daemon=True)
        self._supervisor.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    @property
    def up(self) -> bool:
        return self.down_since is None

    def status(self) -> dict[str, Any]:
        """What the status says of the control API (its process, restarts, when it went down)."""
        with self._state_lock:
            return {"up": self.down_since is None, "pid": self._link.proc.pid, "restarts": self.restarts,
                    "down_since_wall": self.down_since, "last_exit": self.last_exit}

    def start(self) -> HttpProcess:
        self._serving = True
        self._link.send({"serve": True})
        return self

    def close(self) -> None:
        self._closing.set()
        link = self._link
        link.send({"close": True})
        link.stop()
        self._supervisor.join(timeout=10.0)
        self._pool.shutdown(wait=False, cancel_futures=True)
        self._listener.close()

    # -- supervision -----------------------------------------------------------------------------------
    def _supervise(self) -> None:
        backoff = RESTART_BACKOFF_S
        while True:
            link = self._link
            self._answer_calls(link)
            if self._closing.is_set():
                return
            with contextlib.suppress(subprocess.TimeoutExpired):
                link.proc.wait(timeout=5.0)   # it closed the pair: it is exiting, or gone already
            code = link.proc.poll()
            with self._state_lock:
                self.last_exit = code
                if self.down_since is None:
                    self.down_since = time.time()
            log.error("the control API's process exited (code %s): starting a new one in %g s (the daemon runs "
                      "on; connections wait in the listen queue)", code, backoff)
            if time.monotonic() - link.started >= STEADY_S:
                backoff = RESTART_BACKOFF_S
            with contextlib.suppress(OSError):
                link.stream.close()
                link.sock.close()
            while True:
                if self._closing.wait(backoff):
                    return
                backoff = min(MAX_BACKOFF_S, backoff * 2)
                try:
                    new = _Link(self._listener, self._config)
                except (CellError, OSError) as exc:
                    log.error("the control API's process did not start again: %s (next try in %g s)", exc, backoff)
                    continue
                break
            if self._closing.is_set():
                new.send({"close": True})
                new.stop()
                return
            with self._state_lock:
                self._link = new
                self.restarts += 1
                self.down_since = None
            if self._serving:
                new.send({"serve": True})
            log.info("the control API is back (process %d, restart %d)", new.proc.pid, self.restarts)

    def _answer_calls(self, link: _Link) -> None:
        try:
            for message in _lines(link.stream):
                self._pool.submit(self._answer, link, message)
        except (OSError, ValueError) as exc:
            if not self._closing.is_set():
                log.error("the link to the control API's process broke: %s", exc)

    def _answer(self, link: _Link, message: dict[str, Any]) -> None:
        call, args = message.get("call"), message.get("args") or {}
        payload = b""
        try:
            if call not in CALLS:
                raise BadRequest(f"unknown call {call!r}")
            if call == "status":
                body = self._status_body()
                if body.key and body.key == args.get("known"):
                    reply: dict[str, Any] = {"id": message.get("id"), "same": True}
                else:
                    reply = {"id": message.get("id"), "key": body.key, "watched": body.watched}
                    payload = body.body
                link.send(reply, payload)
                return
            if call == "ask":
                result = self.backend.ask(str(args.pop("kind")), str(args.pop("origin")), **args)
            elif call == "camera_jpeg":
                # JSON lines carry text: the picture travels base64-encoded.
                jpeg = self.backend.camera_jpeg(str(args.get("camera", "")))
                result = None if jpeg is None else base64.b64encode(jpeg).decode("ascii")
            elif call == "reload_check":
                station = args.get("station")
                result = self.backend.reload_check(str(station) if station is not None else None)
            else:
                result = getattr(self.backend, str(call))()
            reply = {"id": message.get("id"), "ok": result}
        except Exception as exc:
            if not isinstance(exc, CellError):
                log.exception("the control API's %s raised", call)
            reply = {"id": message.get("id"), "error": _error_of(exc)}
        link.send(reply)

    def _status_body(self) -> StatusBody:
        body_of = getattr(self.backend, "status_body", None)
        if body_of is not None:
            body: StatusBody = body_of()
            return body
        return StatusBody.of("", self.backend.status())   # a backend without versions: encoded per read


# -- the server's side -----------------------------------------------------------------------------------
class _DaemonBackend:
    """`Backend` for `ControlAPI` in the server process: every call is a question to the daemon."""

    def __init__(self, sock: socket.socket, token_hint: str, sim: bool) -> None:
        self.token_hint = token_hint
        self.sim = sim
        self._sock = sock
        self._lock = threading.Lock()
        self._waiting: dict[int, Future[Any]] = {}
        self._next = 0
        self._body: StatusBody | None = None

    def status(self) -> dict[str, Any]:
        return dict(json.loads(self.status_body().body))

    def status_body(self) -> StatusBody:
        """The daemon's current status body; only its key travels when this process has that one."""
        known = self._body
        answer = self._call("status", known=known.key if known is not None else None)
        if answer.get("same") and known is not None:
            return known
        body = StatusBody(str(answer.get("key") or ""), bytes(answer["bytes"]), str(answer.get("watched") or ""))
        self._body = body
        return body

    def alarms(self) -> dict[str, Any]:
        return dict(self._call("alarms"))

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]:
        return dict(self._call("ask", kind=kind, origin=origin, **args))

    def reload_check(self, station: str | None = None) -> dict[str, Any]:
        return dict(self._call("reload_check", **({"station": station} if station is not None else {})))

    def camera_jpeg(self, camera: str) -> bytes | None:
        encoded = self._call("camera_jpeg", camera=camera)
        return None if encoded is None else base64.b64decode(encoded)

    def _call(self, call: str, **args: Any) -> Any:
        future: Future[Any] = Future()
        with self._lock:
            self._next += 1
            call_id = self._next
            self._waiting[call_id] = future
        try:
            _send(self._sock, self._lock, {"id": call_id, "call": call, "args": args})
            return future.result(timeout=CALL_TIMEOUT_S)
        except FutureTimeout:
            raise TickThreadBusy(f"the daemon did not answer within {CALL_TIMEOUT_S:g} s") from None
        finally:
            with self._lock:
                self._waiting.pop(call_id, None)

    def deliver(self, message: dict[str, Any]) -> None:
        with self._lock:
            future = self._waiting.get(int(message.get("id") or 0))
        if future is None:
            return   # an answer that came after its caller gave up
        if "error" in message:
            future.set_exception(_exception_of(message["error"]))
        elif "ok" in message:
            future.set_result(message.get("ok"))
        else:
            future.set_result(message)   # a status: its key and bytes, or "same"


def serve(fd: int, listen_fd: int) -> int:
    """The server process: configure from the daemon's first message, serve on the daemon's listening
    socket until told to stop."""
    from cell.daemon.http_api import ControlAPI
    from cell.daemon.logs import configure_logging

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, signal.SIG_IGN)   # the daemon orders the shutdown and then closes the pair
    sock = socket.socket(fileno=fd)
    lock = threading.Lock()
    messages = _lines(sock.makefile("rb"))
    first: dict[str, Any] = next(messages, {})
    config: dict[str, Any] = first.get("config") or {}
    configure_logging(verbose=bool(config.get("verbose")))
    backend = _DaemonBackend(sock, str(config.get("token_hint", "")), bool(config.get("sim")))
    try:
        engineer = config.get("engineer_token")
        listener = socket.socket(fileno=listen_fd)
        api = ControlAPI(backend, str(config["token"]), str(config["host"]), int(listener.getsockname()[1]),
                         engineer_token=str(engineer) if engineer else None, sock=listener)
    except CellError as exc:
        _send(sock, lock, {"failed": str(exc)})
        return 1
    _send(sock, lock, {"listening": api.port})
    started = False
    try:
        for message in messages:
            if "id" in message:
                backend.deliver(message)
            elif message.get("serve") and not started:
                api.start()
                started = True
            elif message.get("close"):
                break
    except (OSError, ValueError) as exc:
        log.error("the link to the daemon broke: %s", exc)
    finally:
        api.close()
        sock.close()
    return 0


if __name__ == "__main__":
    sys.exit(serve(int(sys.argv[1]), int(sys.argv[2])))
