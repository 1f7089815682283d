"""The control API in a process of its own, so that serving many clients costs the tick thread nothing.

In the daemon's process the HTTP server's event loop and the tick thread share one interpreter lock:
under 200 polling clients the tick thread waited for it (bench/daemon_load.py: tick lateness p99 and
skipped ticks well above the same load aimed at another process). So the daemon starts ``python -m
cell.daemon.http_process`` with one end of a socket pair; that process runs `ControlAPI` (aiohttp)
unchanged, with a `Backend` that asks the daemon over the pair. Its status reads are shared
(`StatusCache`), so the daemon answers about ten status reads a second whatever the number of clients.

The pair carries JSON lines. Daemon -> server: ``{"config": {...}}`` first (the token travels here,
never on the command line), ``{"serve": true}`` once the station is up, replies ``{"id", "ok"}`` or
``{"id", "error": {"kind", ...}}``, and ``{"close": true}``. Server -> daemon: ``{"listening": PORT}``
or ``{"failed": reason}``, then calls ``{"id", "call", "args"}``. The server ignores SIGINT and
SIGTERM (the daemon's shutdown is the daemon's) and exits when the daemon closes the pair, so a
daemon killed with -9 leaves no server behind.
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
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from cell.daemon.requests import BadRequest, NotFound, TickThreadBusy
from cell.errors import CellError
from cell.lifecycle import CommandRefused, PackMLState

log = logging.getLogger("cell.daemon")

START_TIMEOUT_S = 60.0    # the server process imports aiohttp and binds (slow on a loaded machine)
CALL_TIMEOUT_S = 30.0     # longer than any backend call (commands 2 s, reload checks 10 s)
CALLS = ("status", "alarms", "ask", "reload_check", "camera_jpeg")


class DaemonError(Exception):
    """An unexpected exception in the daemon while answering (HTTP 500); the daemon logged its traceback."""


def _send(sock: socket.socket, lock: threading.Lock, message: dict[str, Any]) -> None:
    data = json.dumps(message, default=str).encode() + b"\n"
    with lock:
        sock.sendall(data)


def _lines(stream: Any) -> Any:
    """The JSON messages arriving on `stream` (a socket's file) until it closes."""
    for line in stream:
        yield json.loads(line)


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
class HttpProcess:
    """The control API's process, seen from the daemon: the same `url`/`start()`/`close()` as
    `ControlAPI`. Constructing it binds the port (a port in use fails here, before anything moves)."""

    def __init__(self, backend: Any, token: str, host: str = "127.0.0.1", port: int = 0, *,
                 engineer_token: str | None = None) -> None:
        self.backend = backend
        self.host = host
        ours, theirs = socket.socketpair()
        self._sock = ours
        self._lock = threading.Lock()
        self._pool = ThreadPoolExecutor(4, thread_name_prefix="cell-http-answer")
        self._closing = False
        try:
            self.proc = subprocess.Popen([sys.executable, "-m", "cell.daemon.http_process", str(theirs.fileno())],
                                         pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL)
        finally:
            theirs.close()
        config = {"token": token, "engineer_token": engineer_token, "host": host, "port": port,
                  "sim": bool(backend.sim),
                  "token_hint": backend.token_hint, "verbose": logging.getLogger("cell").isEnabledFor(logging.DEBUG)}
        _send(ours, self._lock, {"config": config})
        ours.settimeout(START_TIMEOUT_S)
        self._stream = ours.makefile("rb")
        try:
            first = json.loads(self._stream.readline() or b"{}")
        except (TimeoutError, ValueError):
            first = {"failed": f"the control API's process did not start within {START_TIMEOUT_S:g} s"}
        ours.settimeout(None)
        if "listening" not in first:
            self._stop_process()
            raise CellError(str(first.get("failed") or "the control API's process exited at start"))
        self.port = int(first["listening"])
        self._reader = threading.Thread(target=self._answer_calls, name="cell-http-link", daemon=True)
        self._reader.start()

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> HttpProcess:
        _send(self._sock, self._lock, {"serve": True})
        return self

    def close(self) -> None:
        self._closing = True
        with contextlib.suppress(OSError):   # it may be gone already
            _send(self._sock, self._lock, {"close": True})
        self._stop_process()
        self._reader.join(timeout=10.0)
        self._pool.shutdown(wait=False, cancel_futures=True)

    def _stop_process(self) -> None:
        try:
            self.proc.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            log.error("the control API's process did not exit: killing it")
            self.proc.kill()
            self.proc.wait(timeout=15.0)
        self._stream.close()
        self._sock.close()

    def _answer_calls(self) -> None:
        try:
            for message in _lines(self._stream):
                self._pool.submit(self._answer, message)
        except (OSError, ValueError) as exc:
            if not self._closing:
                log.error("the link to the control API's process broke: %s", exc)
            return
        if not self._closing:
            log.error("the control API's process exited (code %s): the API is down until the daemon restarts",
                      self.proc.poll())

    def _answer(self, message: dict[str, Any]) -> None:
        call, args = message.get("call"), message.get("args") or {}
        try:
            if call not in CALLS:
                raise BadRequest(f"unknown call {call!r}")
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
            reply: dict[str, Any] = {"id": message.get("id"), "ok": result}
        except Exception as exc:
            if not isinstance(exc, CellError):
                log.exception("the control API's %s raised", call)
            reply = {"id": message.get("id"), "error": _error_of(exc)}
        with contextlib.suppress(OSError):   # the server went away; its clients get nothing more
            _send(self._sock, self._lock, reply)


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

    def status(self) -> dict[str, Any]:
        return dict(self._call("status"))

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
        else:
            future.set_result(message.get("ok"))


def serve(fd: int) -> int:
    """The server process: configure from the daemon's first message, bind, serve until told to stop."""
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
        api = ControlAPI(backend, str(config["token"]), str(config["host"]), int(config["port"]),
                         engineer_token=str(engineer) if engineer else None)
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
    sys.exit(serve(int(sys.argv[1])))
