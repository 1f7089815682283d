"""The daemon's OPC UA server: the station as a PackML unit (OPC 30050), on a thread of its own.

The asyncua server runs its own event loop on its own thread. The tick thread never waits on it: after
each tick it hands the newest `UnitTags` to `push()`, which keeps only the latest snapshot and wakes the
loop with ``call_soon_threadsafe``; the loop writes the tags that changed, so a subscribed client sees
a state change within one tick plus its publishing interval. A method call runs the command through
the daemon's own `ask` (the same request queue, controller and refusals as the HTTP API) on an
executor thread, so the loop keeps serving while the tick thread answers.

Security (`cell.plant.opcua_security`): on a loopback endpoint both None and Basic256Sha256
SignAndEncrypt are offered; on any other address only Basic256Sha256 SignAndEncrypt. Anonymous
sessions read; the operator (password or trusted certificate) commands.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import threading
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path
from typing import Any

from asyncua import Server, ua

from cell.daemon.http_api import is_loopback
from cell.daemon.requests import BadRequest, NotFound, TickThreadBusy
from cell.errors import CellError
from cell.lifecycle import CommandRefused, UnitMode
from cell.plant.opcua_model import UnitNodes, build_unit
from cell.plant.opcua_security import (
    UnitPermissions,
    UnitUsers,
    load_password,
    server_certificate,
    trusted_client_certificates,
)
from cell.plant.packtags import PackTagsTracker, UnitTags
from cell.plant.settings import check_endpoint

log = logging.getLogger("cell.plant")
START_TIMEOUT_S = 120.0   # building the address space is CPU work: 35-40 s seen on a machine at load average 20
STOP_TIMEOUT_S = 10.0
Ask = Callable[..., dict[str, Any]]


class _AsyncuaToCell(logging.Handler):
    """asyncua's own warnings and errors, as one line each in the daemon's log (never a traceback on
    stderr through logging's last-resort handler: a failure that matters is reported by us, once)."""

    def emit(self, record: logging.LogRecord) -> None:
        log.log(record.levelno, "asyncua: %s", record.getMessage().splitlines()[0] if record.msg else "")


def _route_asyncua_logs() -> None:
    asyncua = logging.getLogger("asyncua")
    if not any(isinstance(h, _AsyncuaToCell) for h in asyncua.handlers):
        asyncua.addHandler(_AsyncuaToCell(logging.WARNING))
        asyncua.propagate = False


class PackMLServer:
    """One station's OPC UA server. `start()` returns once it listens (or raises `CellError`)."""

    def __init__(self, endpoint: str, tracker: PackTagsTracker, ask: Ask, token_path: Path) -> None:
        self.host, self.port = check_endpoint(endpoint)
        self.endpoint = endpoint
        self.tracker = tracker
        self.ask = ask
        self.token_path = token_path
        self.secure_only = not is_loopback(self.host)
        self.password_file: Path | None = None
        self.certificate: Path | None = None
        self._latest: UnitTags | None = None
        self._written: UnitTags | None = None
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._nodes: UnitNodes | None = None
        self._server: Server | None = None
        self._key_pair: tuple[Path, Path] | None = None

    # -- the tick thread's side --------------------------------------------------------------------------
    def start(self, first: UnitTags) -> None:
        password, self.password_file, created = load_password(self.token_path)
        if created:
            log.info("OPC UA operator password made in %s", self.password_file)
        self._latest = first
        # The certificate first, outside the start timeout: its key is made once per daemon folder, and
        # on a loaded machine that can take longer than the server's own start (START_TIMEOUT_S bounds that).
        cert, key, created = server_certificate(self.token_path, self._uri())
        if created:
            log.info("OPC UA server certificate made in %s", cert)
        self._key_pair = cert, key
        _route_asyncua_logs()
        self._thread = threading.Thread(target=self._run, args=(password,), name="opcua", daemon=True)
        self._thread.start()
        if not self._ready.wait(START_TIMEOUT_S):
            raise CellError(f"the OPC UA server on {self.endpoint} did not start within {START_TIMEOUT_S:g} s")
        if self._error is not None:
            raise CellError(f"the OPC UA server cannot serve {self.endpoint}: {self._error}") from None

    def push(self, tags: UnitTags) -> None:
        """The newest tags (tick thread): never blocks, keeps only the latest until the loop writes it."""
        loop, wake = self._loop, self._wake
        if loop is None or wake is None:
            return
        with self._lock:
            pending = self._latest is not None
            self._latest = tags
        if not pending:
            with contextlib.suppress(RuntimeError):   # the loop is closing
                loop.call_soon_threadsafe(wake.set)

    def close(self) -> None:
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(stop.set)
        if self._thread is not None:
            self._thread.join(STOP_TIMEOUT_S)
            if self._thread.is_alive():
                log.error("the OPC UA server did not stop within %g s", STOP_TIMEOUT_S)

    # -- the server's thread -------------------------------------------------------------------------------
    def _run(self, password: str) -> None:
        loop = asyncio.new_event_loop()
        try:
            loop.run_until_complete(self._main(loop, password))
        except BaseException as exc:
            self._error = exc
            log.error("the OPC UA server stopped: %s: %s", type(exc).__name__, exc)
        finally:
            self._ready.set()
            self._loop = None
            loop.close()

    def _uri(self) -> str:
        return f"urn:cell:daemon:{self.tracker.station_name}"

    async def _main(self, loop: asyncio.AbstractEventLoop, password: str) -> None:
        self._wake, self._stop = asyncio.Event(), asyncio.Event()
        station = self.tracker.station_name
        uri = self._uri()
        users = UnitUsers(password, trusted_client_certificates(self.token_path))
        server = Server(user_manager=users)  # type: ignore[arg-type]   # asyncua's UserManager is a protocol in all but name
        await server.init()
        server.set_endpoint(self.endpoint)
        server.set_server_name(f"cell daemon {station}")
        await server.set_application_uri(uri)
        assert self._key_pair is not None
        cert, key = self._key_pair
        self.certificate = cert
        await server.load_certificate(str(cert))
        await server.load_private_key(str(key))
        policies = [ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt]
        if not self.secure_only:
            policies.insert(0, ua.SecurityPolicyType.NoSecurity)
        server.set_security_policy(policies, permission_ruleset=UnitPermissions())  # type: ignore[arg-type]
        server.set_identity_tokens([ua.AnonymousIdentityToken, ua.UserNameIdentityToken, ua.X509IdentityToken])
        assert self._latest is not None
        first = self._latest
        self._nodes = await build_unit(server, station, first, command=self._command,
                                       set_unit_mode=self._set_unit_mode, set_mach_speed=self._set_mach_speed)
        self._written = first
        with self._lock:
            self._latest = None
        self._server = server
        async with server:
            self._loop = loop
            self._ready.set()
            log.info("OPC UA: %s serves %s as a PackML unit (%s)", self.endpoint, station,
                     "Basic256Sha256 SignAndEncrypt only" if self.secure_only else
                     "None or Basic256Sha256 SignAndEncrypt; anonymous reads, the operator commands")
            writer = asyncio.ensure_future(self._writer())
            await self._stop.wait()
            writer.cancel()
            await asyncio.gather(writer, return_exceptions=True)

    async def _writer(self) -> None:
        assert self._wake is not None and self._server is not None and self._nodes is not None
        while True:
            await self._wake.wait()
            self._wake.clear()
            with self._lock:
                tags, self._latest = self._latest, None
            if tags is None:
                continue
            await self._write(tags)

    async def _write(self, tags: UnitTags) -> None:
        assert self._server is not None and self._nodes is not None
        old = self._written
        changed = {f.name for f in fields(UnitTags) if old is None or getattr(old, f.name) != getattr(tags, f.name)}
        if not changed:
            return
        values = self._nodes.values(tags)
        for path, node_id in self._nodes.ids.items():
            if _depends(path) & changed:
                await self._server.write_attribute_value(node_id, ua.DataValue(values[path]))
        self._written = tags

    # -- methods ---------------------------------------------------------------------------------------------
    def _command(self, name: str) -> Callable[..., Any]:
        async def call(parent: ua.NodeId) -> ua.CallMethodResult:
            return await self._ask("command", name, command=name.lower())
        return call

    async def _set_unit_mode(self, parent: ua.NodeId, mode: Any) -> ua.CallMethodResult:
        number = mode.Value if isinstance(mode, ua.Variant) else mode
        chosen = next((m for m in UnitMode if m.value == number), None)
        if chosen is None:
            return await self._refused(ua.StatusCodes.BadInvalidArgument,
                                       f"SetUnitMode {number}: modes are "
                                       + ", ".join(f"{m.value} {m.name}" for m in UnitMode))
        return await self._ask("mode", "SetUnitMode", mode=chosen.name)

    async def _set_mach_speed(self, parent: ua.NodeId, speed: Any) -> ua.CallMethodResult:
        value = speed.Value if isinstance(speed, ua.Variant) else speed
        try:
            self.tracker.set_mach_speed(float(value))
        except (TypeError, ValueError) as exc:
            return await self._refused(ua.StatusCodes.BadOutOfRange, str(exc))
        if self._server is not None and self._nodes is not None:
            # The setpoint is the server's own: shown at once, not a tick later (the tick writes it again).
            await self._server.write_attribute_value(self._nodes.ids["Status.MachSpeed"],
                                                     ua.DataValue(ua.Variant(float(value), ua.VariantType.Float)))
        return _result(ua.StatusCodes.Good, f"MachSpeed {float(value):g}")

    async def _ask(self, kind: str, what: str, **args: Any) -> ua.CallMethodResult:
        loop = asyncio.get_running_loop()
        try:
            reply = await loop.run_in_executor(None, functools.partial(self.ask, kind, "opcua", **args))
        except CommandRefused as refusal:
            return await self._refused(ua.StatusCodes.BadInvalidState, refusal.reason)
        except TickThreadBusy as exc:
            return await self._refused(ua.StatusCodes.BadTimeout, str(exc))
        except (BadRequest, NotFound) as exc:
            return await self._refused(ua.StatusCodes.BadInvalidArgument, str(exc))
        except CellError as exc:
            return await self._refused(ua.StatusCodes.BadInvalidState, str(exc))
        entered = reply.get("entered") or reply.get("mode") or reply.get("state") or ""
        return _result(ua.StatusCodes.Good, f"{what}: {entered}")

    async def _refused(self, code: int, reason: str) -> ua.CallMethodResult:
        log.info("OPC UA call refused: %s", reason)
        if self._server is not None and self._nodes is not None and self._nodes.last_refusal is not None:
            await self._server.write_attribute_value(self._nodes.last_refusal,
                                                     ua.DataValue(ua.Variant(reason, ua.VariantType.String)))
        return _result(code, reason)


def _result(code: int, text: str) -> ua.CallMethodResult:
    result = ua.CallMethodResult()
    result.StatusCode = ua.StatusCode(ua.UInt32(code))
    result.OutputArguments = [ua.Variant(text, ua.VariantType.String)]
    return result


# Which UnitTags fields each node's value is made of (a node is written only when one of them changed).
_SOURCES = {
    "Status.StateCurrent": {"state"}, "Status.UnitModeCurrent": {"mode"}, "Status.MachSpeed": {"mach_speed"},
    "Status.CurMachSpeed": {"cur_mach_speed"}, "Status.EquipmentBlocked": {"blocked"},
    "Status.EquipmentStarved": {"starved"}, "Admin.ProdProcessedCount": {"processed", "processed_acc"},
    "Admin.ProdDefectiveCount": {"defective", "defective_acc"}, "Admin.StopReason": {"stop_reason"},
    "Admin.AccTimeSinceReset": {"acc_time_s"}, "Admin.MachDesignSpeed": {"design_speed"},
    "Admin.StateCurrentTime": {"state_current_s"}, "Admin.StateCumulativeTime": {"state_cumulative_s"},
    "Admin.ModeCurrentTime": {"mode_current_s"}, "Admin.ModeCumulativeTime": {"mode_cumulative_s"},
    "BaseStateMachine.CurrentState": {"state_name"}, "BaseStateMachine.CurrentState.Number": {"state"},
}


def _depends(path: str) -> set[str]:
    return _SOURCES[path]
