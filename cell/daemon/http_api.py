"""The local control API: HTTP + JSON on the standard library's threading server, and the operator page.

Reading needs no token; everything that changes the cell needs ``Authorization: Bearer TOKEN``:

- ``GET /api/status``: state name and PackTags number, mode, allowed commands, the running tree and
  its active node, counters, active alarms, last part, tick statistics, reload status;
- ``GET /api/alarms``: active alarms and the recent history;
- ``POST /api/command`` ``{"command": "start"}``: 200 with the new state; 400 for an unknown command;
  401 without the token; 409 with the reason and the allowed commands when the state does not allow
  it (or a cause is still present); 503 when the tick thread does not answer in time;
- ``POST /api/alarms/ack`` ``{"id": N}`` (or ``{}`` for all): 200 ``{"acknowledged": n}``; 404 for an
  alarm that is not active;
- ``POST /api/reload``: check the station's files now; 200 with the reload status;
- ``POST /api/sim/hook`` ``{"device": "robot", "hook": "protective_stop", "args": []}``: TEST ONLY,
  calls a simulator's ``sim_*`` method; exists only in a daemon started with ``--sim``;
- ``GET /``: the operator page (static files; it reads the API like any client).

Each connection gets a thread with a socket timeout, so a slow or stuck client holds nothing but its
own thread; request bodies are limited to 64 KiB. Commands go to the tick thread through the request
queue; this module never touches the station.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import socket
import threading
import traceback
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib.resources import files
from typing import Any, Protocol
from urllib.parse import urlsplit

from cell.daemon.requests import BadRequest, NotFound, TickThreadBusy
from cell.daemon.token import token_matches
from cell.errors import CellError
from cell.lifecycle import CommandRefused

log = logging.getLogger("cell.daemon")

MAX_BODY = 64 * 1024
_PAGE_FILES = {"/": ("index.html", "text/html; charset=utf-8"),
               "/index.html": ("index.html", "text/html; charset=utf-8"),
               "/page.js": ("page.js", "text/javascript; charset=utf-8"),
               "/page.css": ("page.css", "text/css; charset=utf-8")}
_PAGE_HEADERS = {
    # The page loads only its own files and talks only to this server; nobody can frame it.
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; "
                               "img-src 'self' data:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
}


class Backend(Protocol):
    """What the API serves; the runner implements it."""

    token_hint: str
    sim: bool

    def status(self) -> dict[str, Any]: ...

    def alarms(self) -> dict[str, Any]: ...

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]: ...

    def reload_check(self) -> dict[str, Any]: ...


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _load_page() -> dict[str, bytes]:
    page = files("cell.daemon") / "page"
    return {name: (page / name).read_bytes() for name, _ in set(_PAGE_FILES.values())}


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    api: ControlAPI


class _Server6(_Server):
    address_family = socket.AF_INET6


class ControlAPI:
    """The HTTP server. `start()` serves on its own thread; `close()` stops it and joins its threads."""

    def __init__(self, backend: Backend, token: str, host: str = "127.0.0.1", port: int = 0) -> None:
        self.backend = backend
        self.token = token
        self.page = _load_page()
        server_cls = _Server6 if ":" in host else _Server
        try:
            self.server = server_cls((host, port), _Handler)
        except OSError as exc:
            raise CellError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
        self.server.api = self
        self.host = host
        self.port = int(self.server.server_address[1])
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> ControlAPI:
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="cell-http", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is not None:
            self.server.shutdown()
            self._thread.join(timeout=10.0)
        self.server.server_close()


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    server_version = "cell-daemon"
    protocol_version = "HTTP/1.0"
    timeout = 10.0   # seconds a client may take to send its request

    # -- routing -------------------------------------------------------------------------------------------
    def do_GET(self) -> None:
        path = urlsplit(self.path).path
        api = self.server.api
        if path in _PAGE_FILES:
            name, content_type = _PAGE_FILES[path]
            self._send(HTTPStatus.OK, api.page[name], content_type, _PAGE_HEADERS)
        elif path == "/api/status":
            self._guard(lambda: (HTTPStatus.OK, api.backend.status()))
        elif path == "/api/alarms":
            self._guard(lambda: (HTTPStatus.OK, api.backend.alarms()))
        elif path == "/favicon.ico":
            self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
        else:
            self._json(HTTPStatus.NOT_FOUND, {"error": f"no such resource: {path}"})

    def do_POST(self) -> None:
        path = urlsplit(self.path).path
        routes = {"/api/command": self._command, "/api/alarms/ack": self._ack, "/api/reload": self._reload,
                  "/api/sim/hook": self._sim_hook}
        handler = routes.get(path)
        if handler is None:
            self._json(HTTPStatus.NOT_FOUND, {"error": f"no such resource: {path}"})
            return
        api = self.server.api
        try:
            # Read the body even for a request that is refused: closing a socket with unread data
            # resets it, and the client might lose the answer.
            raw = self._raw_body()
        except BadRequest as exc:
            self._json(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            return
        if not token_matches(api.token, self.headers.get("Authorization")):
            log.info("http %s: %s refused: no valid token", self._origin(), path)
            self._json(HTTPStatus.UNAUTHORIZED, {"error": f"this needs Authorization: Bearer TOKEN "
                                                          f"({api.backend.token_hint})"},
                       {"WWW-Authenticate": 'Bearer realm="cell"'})
            return
        try:
            body = self._parse(raw)
        except BadRequest as exc:
            self._json(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            return
        self._guard(lambda: handler(body))

    def do_PUT(self) -> None:
        self._json(HTTPStatus.METHOD_NOT_ALLOWED, {"error": "use GET or POST"}, {"Allow": "GET, POST"})

    do_DELETE = do_PATCH = do_PUT

    # -- the POST endpoints -----------------------------------------------------------------------------------
    def _command(self, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        command = body.get("command")
        if not isinstance(command, str):
            raise BadRequest('expected {"command": "start"} (a command name as a string)')
        return HTTPStatus.OK, self.server.api.backend.ask("command", self._origin(), command=command)

    def _ack(self, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        alarm_id = body.get("id")
        if alarm_id is not None and (isinstance(alarm_id, bool) or not isinstance(alarm_id, int)):
            raise BadRequest('expected {"id": N} with an alarm number, or {} for every alarm')
        return HTTPStatus.OK, self.server.api.backend.ask("ack", self._origin(), id=alarm_id)

    def _reload(self, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        log.info("reload check requested by %s", self._origin())
        return HTTPStatus.OK, self.server.api.backend.reload_check()

    def _sim_hook(self, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        if not self.server.api.backend.sim:
            raise NotFound("/api/sim/hook is a test hook of simulated runs: start the daemon with --sim")
        args = body.get("args", [])
        if not isinstance(args, list):
            raise BadRequest("args is a list of values")
        return HTTPStatus.OK, self.server.api.backend.ask(
            "sim_hook", self._origin(), device=str(body.get("device", "")), hook=str(body.get("hook", "")),
            args=args)

    # -- plumbing -------------------------------------------------------------------------------------------
    def _origin(self) -> str:
        return f"http {self.client_address[0]}"

    def _raw_body(self) -> bytes:
        length_text = self.headers.get("Content-Length")
        if length_text is None:
            return b""
        try:
            length = int(length_text)
        except ValueError:
            raise BadRequest("Content-Length is not a number") from None
        if length < 0 or length > MAX_BODY:
            raise BadRequest(f"the body must be at most {MAX_BODY} bytes")
        return self.rfile.read(length) if length else b""

    @staticmethod
    def _parse(raw: bytes) -> dict[str, Any]:
        if not raw.strip():
            return {}
        try:
            body = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as exc:
            raise BadRequest(f"the body is not JSON: {exc}") from None
        if not isinstance(body, dict):
            raise BadRequest("the body must be a JSON object")
        return body

    def _guard(self, action: Any) -> None:
        try:
            code, payload = action()
        except CommandRefused as refusal:
            if refusal.state is None:
                self._json(HTTPStatus.BAD_REQUEST, {"error": refusal.reason})
            else:
                self._json(HTTPStatus.CONFLICT, {"error": refusal.reason, "state": refusal.state.name,
                                                 "state_number": refusal.state.value,
                                                 "allowed": list(refusal.allowed)})
            return
        except NotFound as exc:
            self._json(HTTPStatus.NOT_FOUND, {"error": str(exc)})
            return
        except BadRequest as exc:
            self._json(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            return
        except TickThreadBusy as exc:
            self._json(HTTPStatus.SERVICE_UNAVAILABLE, {"error": str(exc)}, {"Retry-After": "1"})
            return
        except Exception as exc:
            log.error("http %s %s raised %s: %s\n%s", self.command, self.path, type(exc).__name__, exc,
                      "".join(traceback.format_exception(exc)).rstrip())
            self._json(HTTPStatus.INTERNAL_SERVER_ERROR, {"error": f"internal error: {type(exc).__name__}: {exc}"})
            return
        self._json(code, payload)

    def _json(self, code: int, payload: dict[str, Any], headers: dict[str, str] | None = None) -> None:
        body = json.dumps(payload, default=str).encode()
        self._send(code, body, "application/json", {"Cache-Control": "no-store", **(headers or {})})

    def _send(self, code: int, body: bytes, content_type: str, headers: dict[str, str] | None = None) -> None:
        try:
            self.send_response(code)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("X-Content-Type-Options", "nosniff")
            for key, value in (headers or {}).items():
                self.send_header(key, value)
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):
            pass  # the client went away; nothing to tell it

    def log_message(self, format: str, *args: Any) -> None:
        # Request lines only (never headers: the token travels in one), and only when asked for.
        log.debug("http %s %s", self.client_address[0], format % args)
