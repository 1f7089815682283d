"""The process that owns the ur-rtde objects, so nothing the library does can stall the sequencer.

ur-rtde 1.6.5 is a C++ library behind pybind11, and its Python calls hold the interpreter lock:
a constructor facing a silent peer blocks forever, a ``moveL`` after a link loss can sit in the
library's own reconnect for a minute, a malformed pose once crashed the whole process. So the
library lives here, in a child process started by `devices.ur.link.WorkerLink`; the parent bounds
every request with a timeout and kills this process when it does not answer.

Protocol on the pipe (pickled tuples):
  parent -> worker: ``(request_id, op, args)``
  worker -> parent: ``("stage", text)`` while connecting, ``("reply", request_id, ok, value)`` and,
  once connected, ``("state", dict)`` every `period_s` with the library's cached robot state.

Started as ``python -m devices.ur.worker FD PERIOD``: FD is the child's end of a socket pair.
This module imports nothing but the standard library until asked to connect (then ur-rtde), so the
worker starts fast.
"""

from __future__ import annotations

import math
import os
import socket
import sys
import time
from multiprocessing.connection import Connection
from typing import Any

RTDE_PORT = 30004
# robot_mode / safety_mode numbers (RTDE guide; devices.ur.modes has the names).
ROBOT_MODE_RUNNING = 7
SAFETY_NORMAL, SAFETY_REDUCED = 1, 2
ROBOT_STATUS_PROGRAM_RUNNING = 1 << 1   # robot_status_bits bit 1 (devices.ur.modes)
SNAPSHOT_TRIES = 10                     # reads of the fields before the last one is taken as it is

# The fields the adapter needs; a short recipe keeps the stream light (ur-rtde asks for ~60).
RECEIVE_VARIABLES = [
    "timestamp", "actual_q", "actual_TCP_pose", "actual_digital_input_bits", "actual_digital_output_bits",
    "robot_mode", "safety_mode", "runtime_state", "robot_status_bits", "safety_status_bits",
]


class WorkerError(Exception):
    """A request failed in the worker; `kind` tells the parent which fault code to use."""

    def __init__(self, message: str, kind: str = "error") -> None:
        super().__init__(message)
        self.kind = kind


def _finite(values: Any, count: int, what: str) -> list[float]:
    # Checked here again, whatever the parent did: a bad value must never reach the C++ library.
    if not isinstance(values, list | tuple) or len(values) != count:
        raise WorkerError(f"{what} must have {count} numbers", "bad_target")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise WorkerError(f"{what} has a value that is not a finite number: {v!r}", "bad_target")
        out.append(float(v))
    return out


def _probe(host: str, port: int, timeout_s: float) -> None:
    """Plain TCP connect first, so refused and unreachable peers get their own clear message."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            pass
    except ConnectionRefusedError:
        raise WorkerError(f"{host}:{port} refused the connection (no controller there, or RTDE is "
                          "disabled)", "refused") from None
    except TimeoutError:
        raise WorkerError(f"{host}:{port} did not answer the connection within {timeout_s:g} s "
                          "(wrong address, or the controller is off or unplugged)", "timeout") from None
    except OSError as exc:
        raise WorkerError(f"cannot reach {host}:{port}: {exc.strerror or exc}", "no_route") from None


def package_snapshot(receive: Any, tries: int = SNAPSHOT_TRIES) -> dict[str, Any]:
    """The receive interface's fields, all from one RTDE package.

    ur-rtde takes the package's lock in each getter and the receive thread writes a whole package under
    it, but nothing holds a series of getters together: a package can land between two of them. A loaded
    run read a protective stop as "program stopped" with "safety mode NORMAL, runtime state PLAYING",
    the safety mode from the package before the stop and the status bits from the one after (issue 18).
    So the package's timestamp is read before and after the fields (a sequence lock): when it moved, the
    fields are read again. Every package has a new timestamp (the controller's clock, RTDE guide)."""
    r = receive
    state: dict[str, Any] = {}
    for _ in range(tries):
        stamp = float(r.getTimestamp())
        status = int(r.getRobotStatus())
        state = {
            "connected": bool(r.isConnected()),
            "timestamp": stamp,
            "q": list(r.getActualQ()),
            "tcp": list(r.getActualTCPPose()),
            "din": int(r.getActualDigitalInputBits()),
            "dout": int(r.getActualDigitalOutputBits()),
            "robot_mode": int(r.getRobotMode()),
            "safety_mode": int(r.getSafetyMode()),
            "runtime_state": int(r.getRuntimeState()),
            "safety_status_bits": int(r.getSafetyStatusBits()),
            "protective_stop": bool(r.isProtectiveStopped()),
            "emergency_stop": bool(r.isEmergencyStopped()),
            "program_running": bool(status & ROBOT_STATUS_PROGRAM_RUNNING),
        }
        if float(r.getTimestamp()) == stamp:
            return state
    # Packages kept landing mid-read (a worker starved for whole periods): the last read is the best there
    # is, and the next snapshot, a period later, is whole again.
    return state


class Session:
    """The three ur-rtde interfaces of one connection to one controller."""

    def __init__(self, conn: Connection, args: dict[str, Any]) -> None:
        host = str(args["host"])
        self.host = host
        probe_timeout = float(args.get("probe_timeout_s", 2.0))
        conn.send(("stage", f"connecting to {host}:{RTDE_PORT}"))
        _probe(host, RTDE_PORT, probe_timeout)
        import rtde_control
        import rtde_io
        import rtde_receive

        frequency = float(args.get("frequency", -1.0))
        upper = bool(args.get("upper_range_registers", False))
        conn.send(("stage", "starting the RTDE receive interface (RTDE handshake on port 30004)"))
        self.receive = rtde_receive.RTDEReceiveInterface(host, frequency, RECEIVE_VARIABLES, False, upper)
        self.control: Any = None
        # A controller in a protective stop, an e-stop or powered off does not start programs: the
        # control interface would wait for its script in vain. Connect for state and I/O only; the
        # station reports the stop and reconnects once a person has cleared it.
        robot_mode, safety_mode = int(self.receive.getRobotMode()), int(self.receive.getSafetyMode())
        if robot_mode == ROBOT_MODE_RUNNING and safety_mode in (SAFETY_NORMAL, SAFETY_REDUCED):
            conn.send(("stage", "starting the RTDE control interface (dashboard on 29999, control script "
                                "upload on 30003, RTDE registers)"))
            flags = rtde_control.RTDEControlInterface.FLAG_UPLOAD_SCRIPT
            if upper:
                flags |= rtde_control.RTDEControlInterface.FLAG_UPPER_RANGE_REGISTERS
            self.control = rtde_control.RTDEControlInterface(host, frequency, flags)
        conn.send(("stage", "starting the RTDE I/O interface"))
        self.io = rtde_io.RTDEIOInterface(host, False, upper)
        tcp = args.get("tcp_offset_m")
        if tcp is not None and self.control is not None:
            conn.send(("stage", "setting the TCP offset"))
            if not self.control.setTcp(_finite(tcp, 6, "TCP offset")):
                raise WorkerError("the controller refused the TCP offset", "refused_command")

    def snapshot(self) -> dict[str, Any]:
        c = self.control
        state = package_snapshot(self.receive)
        state["connected"] = state["connected"] and (c is None or bool(c.isConnected()))
        state["program_running"] = c is not None and state["program_running"]
        state["async"] = 0 if c is None else int(c.getAsyncOperationProgressEx().value())
        state["control"] = c is not None
        return state

    def _async_word(self) -> int:
        return int(self.control.getAsyncOperationProgressEx().value())

    def _require_control(self) -> Any:
        if self.control is None:
            raise WorkerError("the arm was stopped when the adapter connected, so its control program was "
                              "not started: reconnect once the stop is cleared", "program_stopped")
        return self.control

    def move(self, kind: str, args: dict[str, Any]) -> dict[str, Any]:
        target = _finite(args.get("target"), 6, "the target")
        speed, accel = _finite([args.get("speed"), args.get("accel")], 2, "speed and acceleration")
        self._require_control()
        before = self._async_word()
        if kind == "joints":
            accepted = self.control.moveJ(target, speed, accel, True)
        else:
            accepted = self.control.moveL(target, speed, accel, True)
        if not accepted:
            # The library refuses when the program stopped or a safety stop came; the receive
            # interface learns why a cycle or two later (another connection): let it catch up.
            time.sleep(0.03)
            return {"accepted": False, "state": self.snapshot()}
        # The move thread signals its start in the async-operation register; wait (briefly) to see
        # the new operation id so the parent can tell this move's end from the previous one's.
        deadline = time.monotonic() + float(args.get("start_timeout_s", 0.2))
        word = self._async_word()
        while (word >> 24) & 0x7F == (before >> 24) & 0x7F and time.monotonic() < deadline:
            time.sleep(0.002)
            word = self._async_word()
        started = (word >> 24) & 0x7F != (before >> 24) & 0x7F
        return {"accepted": True, "started": started, "operation": (word >> 24) & 0x7F, "async": word}

    def stop(self, args: dict[str, Any]) -> bool:
        (decel,) = _finite([args.get("decel")], 1, "the deceleration")
        self._require_control()
        if args.get("kind") == "joints":
            self.control.stopJ(decel, True)
        else:
            self.control.stopL(decel, True)
        return True

    def write(self, args: dict[str, Any]) -> bool:
        signal, value = str(args.get("signal")), bool(args.get("value"))
        if signal.startswith("digital_out") and signal[11:].isdigit() and 0 <= int(signal[11:]) < 8:
            return bool(self.io.setStandardDigitalOut(int(signal[11:]), value))
        if signal.startswith("tool_out") and signal[8:].isdigit() and 0 <= int(signal[8:]) < 2:
            return bool(self.io.setToolDigitalOut(int(signal[8:]), value))
        raise WorkerError(f"no output {signal!r}", "unknown_signal")

    def unlock_protective_stop(self, timeout_s: float) -> bool:
        """Through the dashboard server (port 29999), as a person would from the pendant."""
        import dashboard_client

        dashboard = dashboard_client.DashboardClient(self.host)
        dashboard.connect(int(timeout_s * 1000))
        try:
            dashboard.unlockProtectiveStop()
        finally:
            dashboard.disconnect()
        return True

    def shutdown(self) -> None:
        try:
            if self.control is not None and self.control.isConnected() and self.control.isProgramRunning():
                self.control.stopScript()
        except RuntimeError:
            pass


def _handle(conn: Connection, session: Session | None, request_id: int, op: str,
            args: dict[str, Any]) -> Session | None:
    try:
        if op == "connect":
            session = Session(conn, args)
            conn.send(("stage", f"connected to {session.host}"))
            conn.send(("reply", request_id, True, {"host": session.host}))
            return session
        if session is None:
            raise WorkerError("not connected", "not_connected")
        if op in ("move_joints", "move_linear"):
            value: Any = session.move("joints" if op == "move_joints" else "linear", args)
        elif op == "stop":
            value = session.stop(args)
        elif op == "write":
            value = session.write(args)
        elif op == "unlock_protective_stop":
            value = session.unlock_protective_stop(float(args.get("timeout_s", 1.0)))
        elif op == "shutdown":
            session.shutdown()
            conn.send(("reply", request_id, True, None))
            conn.close()
            # Skip the library's destructors: each sleeps 0.5 s on disconnect and may block on a dead link.
            os._exit(0)
        else:
            raise WorkerError(f"unknown request {op!r}", "bad_request")
        conn.send(("reply", request_id, True, value))
    except WorkerError as exc:
        conn.send(("reply", request_id, False, {"message": str(exc), "kind": exc.kind}))
    except Exception as exc:   # the library raises RuntimeError / logic_error / range_error
        conn.send(("reply", request_id, False, {"message": f"{type(exc).__name__}: {exc}", "kind": "library"}))
    return session


def main(conn: Connection, period_s: float = 0.008) -> None:
    """Serve requests until the parent closes the pipe; publish the robot state every `period_s`."""
    session: Session | None = None
    due = time.monotonic()
    try:
        while True:
            wait = max(0.0, due - time.monotonic()) if session is not None else 0.5
            if conn.poll(wait):
                request_id, op, args = conn.recv()
                session = _handle(conn, session, request_id, op, args)
            if session is not None and time.monotonic() >= due:
                try:
                    conn.send(("state", session.snapshot()))
                except RuntimeError as exc:
                    conn.send(("state", {"error": str(exc)}))
                due = time.monotonic() + period_s
    except (EOFError, OSError, KeyboardInterrupt):
        pass
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main(Connection(int(sys.argv[1])), float(sys.argv[2]) if len(sys.argv) > 2 else 0.008)
