"""The local control API: HTTP + JSON served by aiohttp on its own event loop, and the operator page.

Reading needs no token; everything that changes the cell needs ``Authorization: Bearer TOKEN`` and a
JSON body (``Content-Type: application/json``):

- ``GET /api/status``: state name and PackTags number, mode, allowed commands, the running tree and
  its active node, counters, active alarms, last part, tick statistics, reload status: one snapshot of
  one tick boundary, encoded once per version (`cell.daemon.status_body`), gzip-compressed for a
  client that sends ``Accept-Encoding: gzip``;
- ``GET /api/alarms``: active alarms and the recent history;
- ``GET /api/events``: the status as a Server-Sent Events stream, pushed when it changes
  (`cell.daemon.status_stream`);
- ``POST /api/command`` ``{"command": "start"}``: 200 with the new state; 400 for an unknown command;
  401 without the token; 409 with the reason and the allowed commands when the state does not allow
  it (or a cause is still present); 415 for a body that is not declared JSON; 503 when the tick
  thread does not answer in time;
- ``POST /api/alarms/ack`` ``{"id": N}`` (or ``{}`` for all): 200 ``{"acknowledged": n}``; 404 for an
  alarm that is not active;
- ``POST /api/alarms/shelve`` ``{"id": N, "reason": "..."}``, ``POST /api/alarms/unshelve`` ``{"id": N}``:
  shelve a nuisance alarm with a reason (ISA-18.2; `cell.alarms`);
- ``GET /api/camera/NAME``: the last frame that camera gave a skill, as JPEG (`cell.daemon.last_frames`);
  the status carries its overlays;
- ``GET /api/tree``: the shape of every tree of the station (`cell.daemon.tree_view`); the live statuses
  and blackboard values ride on the stream;
- ``POST /api/mode`` ``{"mode": "Maintenance"}`` (engineer): the PackML unit mode;
- ``POST /api/debug`` ``{"action": "break", "node": PATH, "on": true}``, ``{"action": "step"}``,
  ``{"action": "continue"}``, ``{"action": "force", "node": PATH, "result": "FAILURE"}`` (engineer;
  `cell.daemon.debugger`);
- ``POST /api/reload`` (engineer): check the station's files now; 200 with the reload status;
- a line daemon (`cell.daemon.line_daemon`) takes ``"station": NAME`` in a command, an acknowledgement,
  a reload or a test hook: that station alone (else every station);
- ``POST /api/sim/hook`` ``{"device": "robot", "hook": "protective_stop", "args": []}``: TEST ONLY,
  calls a simulator's ``sim_*`` method; exists only in a daemon started with ``--sim``;
- ``GET /``: the operator page (static files; it reads the API like any client).

Two roles, each with its own token file: the *operator* token (commands, acknowledge, shelve) and the
*engineer* token (unit modes, breakpoints, fault injection, reload, and whatever the operator may do).
An operator token on an engineer's endpoint is answered 403.

Every request must name this daemon in its ``Host`` header (127.0.0.1, localhost, [::1] or the
address it listens on, any port): a page on another site that re-points its own name at 127.0.0.1
(DNS rebinding) sends its own name and is refused, so it cannot read the status.

Why aiohttp: the standard library's ``http.server`` is documented as not for production (a thread per
connection, a listen backlog of 5). aiohttp is a maintained asyncio server with limits on header and
body sizes; one event loop thread serves every connection (`cell.daemon.service_loop`). Backend calls
can block (sqlite, waiting for the tick thread), so they run on a small thread pool. The daemon runs
this server in a process of its own (`cell.daemon.http_process`); tests run it in-process in front of
a stand-in backend.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import logging
import socket
import traceback
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from http import HTTPStatus
from importlib.resources import files
from typing import Any, Protocol

from aiohttp import web

from cell.daemon.requests import BadRequest, NotFound, TickThreadBusy
from cell.daemon.service_loop import ServiceLoop
from cell.daemon.status_body import StatusBody
from cell.daemon.status_stream import StatusStream
from cell.daemon.token import token_matches
from cell.errors import CellError
from cell.lifecycle import CommandRefused

log = logging.getLogger("cell.daemon")

MAX_BODY = 64 * 1024
BACKLOG = 1024             # connections the kernel queues before the loop accepts them
MAX_CONNECTIONS = 512      # open connections; more are answered 503 and closed
MAX_HEADER_LINE = 8190     # bytes of the request line or of one header
MAX_HEADERS = 64
IDLE_TIMEOUT_S = 15.0      # a connection that sends no (further) request is closed after this
BODY_TIMEOUT_S = 10.0      # time a client has to send a request's body (408 after)
LINGER_S = 1.0             # after an answer to a request whose body was not read, drain it this long
BACKEND_THREADS = 4
START_TIMEOUT_S = 10.0
STATUS_FRESH_S = 0.1       # a status read this recently is served again (commands make it stale at once)

OPERATOR, ENGINEER = "operator", "engineer"
_PAGE_FILES = {"/": ("index.html", "text/html; charset=utf-8"),
               "/index.html": ("index.html", "text/html; charset=utf-8"),
               "/page.js": ("page.js", "text/javascript; charset=utf-8"),
               "/tree.js": ("tree.js", "text/javascript; charset=utf-8"),
               "/line.js": ("line.js", "text/javascript; charset=utf-8"),
               "/page.css": ("page.css", "text/css; charset=utf-8")}
_PAGE_HEADERS = {
    # The page loads only its own files and talks only to this server; nobody can frame it.
    "Content-Security-Policy": "default-src 'none'; script-src 'self'; style-src 'self'; connect-src 'self'; "
                               "img-src 'self' data:; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
}
_JSON_HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff"}


class Backend(Protocol):
    """What the API serves; the runner implements it."""

    token_hint: str
    sim: bool

    def status(self) -> dict[str, Any]: ...

    def alarms(self) -> dict[str, Any]: ...

    def ask(self, kind: str, origin: str, **args: Any) -> dict[str, Any]: ...

    def reload_check(self, station: str | None = None) -> dict[str, Any]: ...

    def camera_jpeg(self, camera: str) -> bytes | None: ...


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def host_names(bind_host: str) -> frozenset[str]:
    """The names a request's Host header may give: the loopback names and the address listened on."""
    return frozenset({"127.0.0.1", "localhost", "::1", bind_host.strip("[]").lower()})


def host_allowed(header: str | None, names: frozenset[str]) -> bool:
    """True when `header` (``name``, ``name:port``, ``[v6]`` or ``[v6]:port``) names one of `names`."""
    if not header:
        return False
    header = header.lower()
    if header.startswith("["):
        name, closed, rest = header[1:].partition("]")
        if not closed:
            return False
        port = rest[1:] if rest.startswith(":") else None
        if rest and port is None:
            return False
    else:
        name, colon, port_text = header.partition(":")
        port = port_text if colon else None
    if port is not None and not (port.isdigit() and len(port) <= 5):
        return False
    return name in names


def json_response(code: int, payload: dict[str, Any], headers: dict[str, str] | None = None) -> web.Response:
    return web.Response(status=code, body=json.dumps(payload, default=str).encode(),
                        content_type="application/json", headers={**_JSON_HEADERS, **(headers or {})})


def _load_page() -> dict[str, bytes]:
    page = files("cell.daemon") / "page"
    return {name: (page / name).read_bytes() for name, _ in set(_PAGE_FILES.values())}


def listen(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    try:
        sock = socket.create_server((host, port), family=family, backlog=BACKLOG)
    except OSError as exc:
        raise CellError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.setblocking(False)
    return sock


class _Refuse(asyncio.Protocol):
    """What a connection beyond MAX_CONNECTIONS gets: a 503 and a close, nothing parsed."""

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        body = b'{"error": "too many connections to the control API; try again"}'
        assert isinstance(transport, asyncio.WriteTransport)
        transport.write(b"HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\n"
                        b"Retry-After: 1\r\nConnection: close\r\nContent-Length: " + str(len(body)).encode()
                        + b"\r\n\r\n" + body)
        transport.close()


class ControlAPI:
    """The HTTP server. The port is bound at construction (a port in use fails before anything moves);
    `start()` serves on the service loop's thread; `close()` ends every stream and stops it."""

    def __init__(self, backend: Backend, token: str, host: str = "127.0.0.1", port: int = 0, *,
                 service_loop: ServiceLoop | None = None, engineer_token: str | None = None,
                 sock: socket.socket | None = None) -> None:
        self.backend = backend
        self.token = token
        self.engineer_token = engineer_token
        self.page = _load_page()
        self.host = host
        self.names = host_names(host)
        # `sock`: a listening socket someone else bound (the daemon keeps it across restarts of this server).
        self.sock = listen(host, port) if sock is None else sock
        self.sock.setblocking(False)
        self.port = int(self.sock.getsockname()[1])
        self.service_loop = service_loop or ServiceLoop()
        self._own_loop = service_loop is None
        self._pool = ThreadPoolExecutor(BACKEND_THREADS, thread_name_prefix="cell-http")
        self.status_cache = StatusCache(lambda: self._in_pool(self._read_status))
        self.stream = StatusStream(self.status_cache.get)
        self._runner: web.AppRunner | None = None
        self._server: asyncio.AbstractServer | None = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> ControlAPI:
        self.service_loop.start()
        self.service_loop.run(self._serve(), START_TIMEOUT_S)
        return self

    def close(self) -> None:
        if self._runner is not None and self.service_loop.running:
            try:
                self.service_loop.run(self._stop_serving(), START_TIMEOUT_S)
            except CellError as exc:
                log.error("the control API did not stop in order: %s", exc)
        if self._own_loop:
            self.service_loop.close()
        self._pool.shutdown(wait=False, cancel_futures=True)
        self.sock.close()

    # -- serving (on the loop) --------------------------------------------------------------------------------
    def _app(self) -> web.Application:
        app = web.Application(client_max_size=MAX_BODY, middlewares=[self._front_door])
        for path in _PAGE_FILES:
            app.router.add_get(path, self._page)
        app.router.add_get("/favicon.ico", self._favicon)
        app.router.add_get("/api/status", self._status)
        app.router.add_get("/api/alarms", self._alarms)
        app.router.add_get("/api/events", self.stream.serve)
        app.router.add_get("/api/tree", self._tree)
        app.router.add_get("/api/camera/{camera}", self._camera)
        for path, handler in (("/api/command", self._command), ("/api/alarms/ack", self._ack),
                              ("/api/alarms/shelve", self._shelve), ("/api/alarms/unshelve", self._unshelve),
                              ("/api/sim/hook", self._sim_hook)):
            app.router.add_post(path, self._post(handler))
        for path, handler in (("/api/reload", self._reload), ("/api/mode", self._mode), ("/api/debug", self._debug)):
            app.router.add_post(path, self._post(handler, ENGINEER))
        return app

    async def _serve(self) -> None:
        self._runner = web.AppRunner(self._app(), handle_signals=False, access_log=None,
                                     keepalive_timeout=IDLE_TIMEOUT_S, max_line_size=MAX_HEADER_LINE,
                                     max_field_size=MAX_HEADER_LINE, max_headers=MAX_HEADERS,
                                     lingering_time=LINGER_S, shutdown_timeout=2.0)
        await self._runner.setup()
        http = self._runner.server
        assert http is not None

        def connection() -> asyncio.BaseProtocol:
            if len(http.connections) >= MAX_CONNECTIONS:
                return _Refuse()
            return http()

        loop = asyncio.get_running_loop()
        self._server = await loop.create_server(connection, sock=self.sock, backlog=BACKLOG)

    async def _stop_serving(self) -> None:
        if self._server is not None:
            self._server.close()    # no new connections
        await self.stream.close()   # every stream ends with a "bye" event
        if self._runner is not None:
            await self._runner.cleanup()

    async def _in_pool(self, call: Callable[[], Any]) -> Any:
        return await asyncio.get_running_loop().run_in_executor(self._pool, call)

    # -- middleware ---------------------------------------------------------------------------------------
    @web.middleware
    async def _front_door(self, request: web.Request,
                          handler: Callable[[web.Request], Awaitable[web.StreamResponse]]) -> web.StreamResponse:
        """Every request: the Host check, JSON for a wrong path or method, the request line at debug level."""
        host = request.headers.get("Host")
        if not host_allowed(host, self.names):
            log.info("%s: %s %s refused: Host %r is not a name of this daemon", self._origin(request),
                     request.method, request.path, host)
            return json_response(HTTPStatus.FORBIDDEN, {
                "error": f"Host {host!r} is not a name of this daemon: use http://127.0.0.1:{self.port}/ "
                         "(or localhost, [::1], the address it listens on)"})
        try:
            response = await handler(request)
        except web.HTTPNotFound:
            response = json_response(HTTPStatus.NOT_FOUND, {"error": f"no such resource: {request.path}"})
        except web.HTTPMethodNotAllowed as exc:
            allowed = ", ".join(sorted(exc.allowed_methods - {"HEAD"}))
            response = json_response(HTTPStatus.METHOD_NOT_ALLOWED, {"error": f"{request.path} takes {allowed}"},
                                     {"Allow": allowed})
        if log.isEnabledFor(logging.DEBUG):
            # Request lines only (never headers: the token travels in one), and only when asked for.
            log.debug("%s %s %s -> %d", self._origin(request), request.method, request.path_qs, response.status)
        return response

    # -- the GET endpoints ----------------------------------------------------------------------------------
    async def _page(self, request: web.Request) -> web.Response:
        name, content_type = _PAGE_FILES[request.path]
        return web.Response(body=self.page[name], headers={"Content-Type": content_type,
                                                           "X-Content-Type-Options": "nosniff",
                                                           **_PAGE_HEADERS})

    async def _favicon(self, request: web.Request) -> web.Response:
        return web.Response(status=HTTPStatus.NO_CONTENT, headers={"Content-Type": "image/x-icon"})

    async def _status(self, request: web.Request) -> web.Response:
        try:
            status = await self.status_cache.get()
        except Exception as exc:
            return self._refusal(request, exc)
        headers = {**_JSON_HEADERS, "Vary": "Accept-Encoding"}
        if accepts_gzip(request.headers.get("Accept-Encoding")):
            return web.Response(body=status.gzipped(), content_type="application/json",
                                headers={**headers, "Content-Encoding": "gzip"})
        return web.Response(body=status.body, content_type="application/json", headers=headers)

    def _read_status(self) -> StatusBody:
        # On a pool thread: the backend may block, and encoding (and compressing) a large status is work
        # the loop is spared. A backend that encodes its own (the daemon, once per version) is asked for that.
        body_of = getattr(self.backend, "status_body", None)
        status = body_of() if body_of is not None else StatusBody.of("", self.backend.status())
        status.gzipped()
        return status

    async def _alarms(self, request: web.Request) -> web.Response:
        return await self._guard(request, lambda: (HTTPStatus.OK, self.backend.alarms()))

    # -- the POST endpoints -----------------------------------------------------------------------------------
    def _role(self, authorization: str | None) -> str | None:
        if self.engineer_token is not None and token_matches(self.engineer_token, authorization):
            return ENGINEER
        return OPERATOR if token_matches(self.token, authorization) else None

    def _post(self, action: Callable[[web.Request, dict[str, Any]], tuple[int, dict[str, Any]]],
              role: str = OPERATOR) -> Callable[[web.Request], Awaitable[web.Response]]:
        async def handle(request: web.Request) -> web.Response:
            try:
                # Read the body even for a request that is refused: closing a socket with unread data
                # resets it, and the client might lose the answer.
                async with asyncio.timeout(BODY_TIMEOUT_S):
                    raw = await request.read()
            except web.HTTPRequestEntityTooLarge:
                return json_response(HTTPStatus.BAD_REQUEST, {"error": f"the body must be at most {MAX_BODY} bytes"})
            except TimeoutError:
                return json_response(HTTPStatus.REQUEST_TIMEOUT, {
                    "error": f"the body did not arrive within {BODY_TIMEOUT_S:g} s"}, {"Connection": "close"})
            given = self._role(request.headers.get("Authorization"))
            if given is None:
                log.info("%s: %s refused: no valid token", self._origin(request), request.path)
                return json_response(HTTPStatus.UNAUTHORIZED, {
                    "error": f"this needs Authorization: Bearer TOKEN ({self.backend.token_hint})"},
                    {"WWW-Authenticate": 'Bearer realm="cell"'})
            if role == ENGINEER and given != ENGINEER:
                log.info("%s: %s refused: the operator token is not the engineer's", self._origin(request),
                         request.path)
                return json_response(HTTPStatus.FORBIDDEN, {
                    "error": f"{request.path} needs the engineer token, not the operator's "
                             f"({self.backend.token_hint})"})
            if request.content_type != "application/json":
                return json_response(HTTPStatus.UNSUPPORTED_MEDIA_TYPE, {
                    "error": f"commands are JSON: send Content-Type: application/json, not "
                             f"{request.headers.get('Content-Type') or 'none'}"})
            try:
                body = _parse(raw)
            except BadRequest as exc:
                return json_response(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            try:
                return await self._guard(request, lambda: action(request, body))
            finally:
                self.status_cache.stale()   # whatever the command changed shows in the next status

        return handle

    def _command(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        command = body.get("command")
        if not isinstance(command, str):
            raise BadRequest('expected {"command": "start"} (a command name as a string)')
        return HTTPStatus.OK, self.backend.ask("command", self._origin(request), command=command, **_station(body))

    def _ack(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        alarm_id = body.get("id")
        if alarm_id is not None and (isinstance(alarm_id, bool) or not isinstance(alarm_id, int)):
            raise BadRequest('expected {"id": N} with an alarm number, or {} for every alarm')
        return HTTPStatus.OK, self.backend.ask("ack", self._origin(request), id=alarm_id, **_station(body))

    def _shelve(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        alarm_id, reason = body.get("id"), body.get("reason")
        if isinstance(alarm_id, bool) or not isinstance(alarm_id, int) or not isinstance(reason, str) \
                or not reason.strip():
            raise BadRequest('expected {"id": N, "reason": "why it is shelved"}')
        return HTTPStatus.OK, self.backend.ask("shelve", self._origin(request), id=alarm_id, reason=reason[:200],
                                               **_station(body))

    def _unshelve(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        alarm_id = body.get("id")
        if isinstance(alarm_id, bool) or not isinstance(alarm_id, int):
            raise BadRequest('expected {"id": N}')
        return HTTPStatus.OK, self.backend.ask("shelve", self._origin(request), id=alarm_id, reason=None,
                                               **_station(body))

    def _mode(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        mode = body.get("mode")
        if not isinstance(mode, str):
            raise BadRequest('expected {"mode": "Production"} (Production, Maintenance or Manual)')
        return HTTPStatus.OK, self.backend.ask("mode", self._origin(request), mode=mode)

    def _debug(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        action = body.get("action")
        if not isinstance(action, str):
            raise BadRequest('expected {"action": "break" | "step" | "continue" | "force", ...}')
        args = {k: v for k, v in body.items() if k in ("action", "node", "on", "result")}
        return HTTPStatus.OK, self.backend.ask("debug", self._origin(request), **args)

    async def _camera(self, request: web.Request) -> web.Response:
        camera = request.match_info["camera"]
        try:
            image = await self._in_pool(lambda: self.backend.camera_jpeg(camera))
        except Exception as exc:
            return self._refusal(request, exc)
        if image is None:
            return json_response(HTTPStatus.NOT_FOUND, {"error": f"no frame from camera {camera!r} yet"})
        return web.Response(body=image, content_type="image/jpeg", headers=_JSON_HEADERS)

    async def _tree(self, request: web.Request) -> web.Response:
        return await self._guard(request, lambda: (HTTPStatus.OK, self.backend.ask("tree", self._origin(request))))

    def _reload(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        log.info("reload check requested by %s", self._origin(request))
        return HTTPStatus.OK, self.backend.reload_check(**_station(body))

    def _sim_hook(self, request: web.Request, body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
        if not self.backend.sim:
            raise NotFound("/api/sim/hook is a test hook of simulated runs: start the daemon with --sim")
        args = body.get("args", [])
        if not isinstance(args, list):
            raise BadRequest("args is a list of values")
        return HTTPStatus.OK, self.backend.ask(
            "sim_hook", self._origin(request), device=str(body.get("device", "")), hook=str(body.get("hook", "")),
            args=args, **_station(body))

    # -- plumbing -------------------------------------------------------------------------------------------
    @staticmethod
    def _origin(request: web.Request) -> str:
        return f"http {request.remote or '?'}"

    async def _guard(self, request: web.Request, action: Callable[[], tuple[int, dict[str, Any]]]) -> web.Response:
        """Run `action` (which may block) on the pool; map what it raises to a status code."""
        try:
            code, payload = await self._in_pool(action)
        except Exception as exc:
            return self._refusal(request, exc)
        return json_response(code, payload)

    def _refusal(self, request: web.Request, exc: Exception) -> web.Response:
        """The answer to what a backend call raised."""
        if isinstance(exc, CommandRefused):
            if exc.state is None:
                return json_response(HTTPStatus.BAD_REQUEST, {"error": exc.reason})
            return json_response(HTTPStatus.CONFLICT, {"error": exc.reason, "state": exc.state.name,
                                                       "state_number": exc.state.value, "allowed": list(exc.allowed)})
        if isinstance(exc, NotFound):
            return json_response(HTTPStatus.NOT_FOUND, {"error": str(exc)})
        if isinstance(exc, BadRequest):
            return json_response(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
        if isinstance(exc, TickThreadBusy):
            return json_response(HTTPStatus.SERVICE_UNAVAILABLE, {"error": str(exc)}, {"Retry-After": "1"})
        log.error("%s %s %s raised %s: %s\n%s", self._origin(request), request.method, request.path,
                  type(exc).__name__, exc, "".join(traceback.format_exception(exc)).rstrip())
        return json_response(HTTPStatus.INTERNAL_SERVER_ERROR,
                             {"error": f"internal error: {type(exc).__name__}: {exc}"})


class StatusCache:
    """One status read shared by every request that arrives while it is fresh (`STATUS_FRESH_S`) or being
    read: 200 clients polling cost one backend read per tenth of a second, not 200 (and the daemon
    encodes a body once per snapshot version, not per read). `stale()` (after every command) makes the
    next request read anew, and a read already under way when it was called is not handed to later
    requests either."""

    def __init__(self, read: Callable[[], Awaitable[StatusBody]]) -> None:
        self._read = read
        self._generation = 0
        self._cached: tuple[int, float, StatusBody] | None = None
        self._pending: tuple[int, asyncio.Future[StatusBody]] | None = None

    def stale(self) -> None:
        self._generation += 1
        self._cached = None

    async def get(self) -> StatusBody:
        loop = asyncio.get_running_loop()
        generation = self._generation
        if self._cached is not None:
            cached_generation, read_at, value = self._cached
            if cached_generation == generation and loop.time() - read_at < STATUS_FRESH_S:
                return value
        if self._pending is None or self._pending[0] != generation or self._pending[1].done():
            future = asyncio.ensure_future(self._fill(generation, loop.time()))
            # Every waiter may have gone (clients that hung up): the error is theirs, not the loop's.
            future.add_done_callback(lambda f: f.cancelled() or f.exception())
            self._pending = (generation, future)
        return await asyncio.shield(self._pending[1])

    async def _fill(self, generation: int, started: float) -> StatusBody:
        value = await self._read()   # an error reaches every waiting request and is not kept
        if generation == self._generation:
            self._cached = (generation, started, value)
        return value


def accepts_gzip(header: str | None) -> bool:
    """True when an Accept-Encoding header (RFC 9110 12.5.3) accepts gzip: listed (or ``*``), q not 0."""
    accepted: dict[str, bool] = {}
    for item in (header or "").split(","):
        name, _, params = item.strip().lower().partition(";")
        quality = 1.0
        for param in params.split(";"):
            key, _, value = param.strip().partition("=")
            if key == "q":
                try:
                    quality = float(value)
                except ValueError:
                    quality = 0.0
        if name:
            accepted[name.strip()] = quality > 0.0
    return accepted.get("gzip", accepted.get("x-gzip", accepted.get("*", False)))


def _station(body: dict[str, Any]) -> dict[str, str]:
    """``{"station": NAME}`` of a request that names one station of a line, else nothing."""
    station = body.get("station")
    if station is None:
        return {}
    if not isinstance(station, str) or not station:
        raise BadRequest('"station" is a station\'s name (a string)')
    return {"station": station}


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
