"""A UR controller emulator on one loopback address: RTDE, dashboard and script ports.

`URControllerEmulator` binds the ports a UR controller serves (29999 dashboard, 30001-30003 script,
30004 RTDE) on its own address (any 127.0.0.x: Linux routes all of 127/8 to the loopback, so
several emulators run side by side), runs the controller's real-time cycle on an asyncio loop in
one thread and moves the simulated UR5 in real time. The real ur-rtde library talks to it exactly as
to a robot.

Faults it injects on request (`faults` and the methods below): a peer that accepts and never
answers, a dropped link (every connection closed; new ones refused until `restore_link`), a stalled
data stream (connections stay open, no more data), protective stop, emergency stop, program stopped
on the pendant.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import threading
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

from algo.geometry import Pose
from devices.ur.emulator import dashboard, script_port
from devices.ur.emulator.controller import ControllerModel
from devices.ur.emulator.rtde_session import RTDESession
from devices.ur.sim import UR5_HOME

T = TypeVar("T")

CB3_VERSION = (3, 15, 7, 106331)
ESERIES_VERSION = (5, 11, 1, 108318)


@dataclass(frozen=True)
class EmulatorPorts:
    dashboard: int = 29999
    primary: int = 30001
    secondary: int = 30002
    realtime: int = 30003
    rtde: int = 30004


@dataclass
class Faults:
    """What the emulator is doing wrong right now (read by every session on every message)."""

    silent: bool = False         # accept connections, never write a byte
    stalled: bool = False        # RTDE data packages stop; sockets stay open
    link_down: bool = False      # listeners closed: new connections are refused


@dataclass
class Connections:
    accepted: dict[str, int] = field(default_factory=dict)
    open: dict[str, int] = field(default_factory=dict)


class URControllerEmulator:
    """Start with `start()` (or as a context manager); `close()` ends every thread and socket."""

    def __init__(self, host: str = "127.0.0.1", *, eseries: bool = False, ports: EmulatorPorts | None = None,
                 home: Sequence[float] = UR5_HOME, version: tuple[int, int, int, int] | None = None) -> None:
        self.host = host
        self.ports = ports or EmulatorPorts()
        self.eseries = eseries
        self.model = ControllerModel(version=version or (ESERIES_VERSION if eseries else CB3_VERSION),
                                     frequency=500.0 if eseries else 125.0, home=home)
        self.faults = Faults()
        self.connections = Connections()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._servers: list[asyncio.base_events.Server] = []
        self._writers: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task[Any]] = set()
        self._rtde_sessions: dict[int, RTDESession] = {}
        self._input_owner: dict[str, int] = {}
        self._next_session = 1
        self._cycle_task: asyncio.Task[None] | None = None
        self.cycles = 0

    @classmethod
    def on_free_address(cls, attempts: int = 20, **options: Any) -> URControllerEmulator:
        """Start on a loopback address nobody serves yet (a random 127.x.y.z), so tests and
        emulators started by other people on the same machine never collide."""
        rng = random.Random()
        error: OSError | None = None
        for _ in range(attempts):
            host = f"127.{rng.randint(16, 254)}.{rng.randint(0, 255)}.{rng.randint(1, 254)}"
            emulator = cls(host, **options)
            try:
                return emulator.start()
            except OSError as exc:
                error = exc
        raise OSError(f"no free loopback address after {attempts} attempts: {error}")

    # -- lifecycle ------------------------------------------------------------------------------
    def start(self, timeout_s: float = 5.0) -> URControllerEmulator:
        if self._loop is not None:
            return self
        loop = asyncio.new_event_loop()
        self._loop = loop
        self._thread = threading.Thread(target=loop.run_forever, name=f"ur-emulator {self.host}", daemon=True)
        self._thread.start()
        try:
            self._call(self._open(), timeout_s)
        except BaseException:
            self.close()
            raise
        return self

    def close(self) -> None:
        loop, thread = self._loop, self._thread
        if loop is None or thread is None:
            return
        if loop.is_running():
            with contextlib.suppress(Exception):
                self._call(self._shutdown(), 5.0)
            loop.call_soon_threadsafe(loop.stop)
        thread.join(5.0)
        if not loop.is_running():
            loop.close()
        self._loop = None
        self._thread = None

    def __enter__(self) -> URControllerEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _call(self, coro: Coroutine[Any, Any, T], timeout_s: float) -> T:
        assert self._loop is not None
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    # -- faults ---------------------------------------------------------------------------------
    def set_silent(self, on: bool = True) -> None:
        """Accept connections and never write a byte (on every port, existing links included)."""
        self.faults.silent = on

    def stall_stream(self, on: bool = True) -> None:
        """Stop (or resume) the RTDE data packages; every connection stays open."""
        self.faults.stalled = on

    def drop_link(self) -> None:
        """The cable is pulled: every open connection is closed and new ones are refused."""
        self._call(self._drop(), 5.0)

    def restore_link(self) -> None:
        self._call(self._listen(), 5.0)

    def protective_stop(self, why: str = "protective stop injected") -> None:
        self.model.protective_stop(why)

    def emergency_stop(self, why: str = "emergency stop pressed") -> None:
        self.model.emergency_stop(why)

    def stop_program(self, why: str = "stopped on the pendant") -> None:
        self.model.stop_program(why)

    def unlock_protective_stop(self) -> bool:
        return self.model.unlock_protective_stop()

    def clear_faults(self) -> None:
        self.model.clear_faults()

    # -- the cell's wiring ----------------------------------------------------------------------
    def set_digital_input(self, name: str, value: bool) -> None:
        """Drive ``digital_in0..7`` or ``tool_in0..1`` as a sensor wired to the controller would."""
        self.model.set_digital_input(name, value)

    def digital_output(self, name: str) -> bool:
        return self.model.digital_output(name)

    def tcp_pose(self) -> Pose:
        with self.model.lock:
            return self.model.arm.tcp_pose()

    def joint_positions(self) -> tuple[float, ...]:
        with self.model.lock:
            return self.model.arm.joint_positions()

    def set_joints(self, joints: Sequence[float]) -> None:
        """Put the arm somewhere at once (test setup, arm at rest)."""
        with self.model.lock:
            self.model.arm.sim_set_joints(joints)

    def runtime_state(self) -> str:
        return self.model.runtime

    def commands_seen(self) -> list[int]:
        with self.model.lock:
            return list(self.model.script.commands_seen) if self.model.script is not None else []

    def accepted(self, port: str) -> int:
        """How many connections were accepted on `port` (``rtde``, ``dashboard``, ``realtime``...)."""
        return self.connections.accepted.get(port, 0)

    # -- RTDE input ownership -------------------------------------------------------------------
    def claim_input(self, session_id: int, name: str) -> bool:
        owner = self._input_owner.setdefault(name, session_id)
        return owner == session_id

    def release_inputs(self, session_id: int) -> None:
        for name in [n for n, owner in self._input_owner.items() if owner == session_id]:
            del self._input_owner[name]
        self._rtde_sessions.pop(session_id, None)

    # -- inside the loop ------------------------------------------------------------------------
    async def _open(self) -> None:
        await self._listen()
        self._cycle_task = asyncio.get_running_loop().create_task(self._cycle())

    async def _listen(self) -> None:
        if self._servers:
            return
        handlers: list[tuple[str, int, Callable[..., Coroutine[Any, Any, None]]]] = [
            ("rtde", self.ports.rtde, self._serve_rtde),
            ("dashboard", self.ports.dashboard, self._serve_dashboard),
            ("primary", self.ports.primary, self._serve_script),
            ("secondary", self.ports.secondary, self._serve_script),
            ("realtime", self.ports.realtime, self._serve_script),
        ]
        try:
            for port_name, port, handler in handlers:
                server = await asyncio.start_server(self._acceptor(port_name, handler), self.host, port,
                                                    reuse_address=True)
                self._servers.append(server)
        except OSError:
            for server in self._servers:
                server.close()
            self._servers = []
            raise
        self.faults.link_down = False

    def _acceptor(self, port_name: str, handler: Callable[..., Coroutine[Any, Any, None]]
                  ) -> Callable[[asyncio.StreamReader, asyncio.StreamWriter], Coroutine[Any, Any, None]]:
        async def accept(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            await self._accept(port_name, handler, reader, writer)
        return accept

    async def _accept(self, port_name: str, handler: Callable[..., Coroutine[Any, Any, None]],
                      reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.connections.accepted[port_name] = self.connections.accepted.get(port_name, 0) + 1
        self.connections.open[port_name] = self.connections.open.get(port_name, 0) + 1
        self._writers.add(writer)
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        try:
            await handler(reader, writer)
        finally:
            self.connections.open[port_name] -= 1
            self._writers.discard(writer)
            if task is not None:
                self._tasks.discard(task)
            with contextlib.suppress(Exception):
                writer.close()

    async def _serve_rtde(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        session_id = self._next_session
        self._next_session += 1
        session = RTDESession(self, reader, writer, session_id)
        self._rtde_sessions[session_id] = session
        await session.run()

    async def _serve_dashboard(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        await dashboard.serve(self, reader, writer)

    async def _serve_script(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        await script_port.serve(self, reader)

    async def _cycle(self) -> None:
        """The controller's real-time cycle: tick the model, then feed every started RTDE stream."""
        loop = asyncio.get_running_loop()
        period = 1.0 / self.model.frequency
        due = loop.time()
        while True:
            snapshot = self.model.tick()
            self.cycles += 1
            for session in list(self._rtde_sessions.values()):
                session.on_cycle(snapshot, self.cycles)
            due += period
            delay = due - loop.time()
            if delay < -5 * period:
                due = loop.time()            # fell far behind (a stalled host): do not burst
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))

    async def _drop(self) -> None:
        self.faults.link_down = True
        for server in self._servers:
            server.close()
        self._servers = []
        for writer in list(self._writers):
            writer.transport.abort()

    async def _shutdown(self) -> None:
        if self._cycle_task is not None:
            self._cycle_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._cycle_task
        for server in self._servers:
            server.close()
        self._servers = []
        for writer in list(self._writers):
            writer.transport.abort()
        tasks = list(self._tasks)
        for task in tasks:
            task.cancel()
        if tasks:
            await asyncio.gather(*tasks, return_exceptions=True)
