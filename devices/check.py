"""Is this device there and healthy? A check that answers within its timeout whatever the peer does.

`check_device` connects a device, reads its standing fault and closes it, on a helper thread. The
caller waits at most `timeout_s`: a dead address, a refused port, a peer that accepts and never
answers, or a driver that blocks are all reported as an error line, never as a hang. A device whose
`connect` ignores its own bound is abandoned on its (daemon) thread and reported as not answering.
"""

from __future__ import annotations

import contextlib
import threading
import time
from dataclasses import asdict, dataclass
from typing import Any

from devices.base import Device, DeviceFault

# Part of the budget left for closing the device and reporting, after connect's share.
_CONNECT_SHARE = 0.85


@dataclass(frozen=True)
class CheckResult:
    role: str
    kind: str
    ok: bool
    error: str | None
    seconds: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def describe_error(exc: BaseException) -> str:
    """One line for a failed check: a fault's reason, a config error's ``PATH:LINE: ...`` text."""
    if isinstance(exc, DeviceFault):
        return exc.reason
    text = str(exc).strip()
    if isinstance(exc, OSError | RuntimeError | ValueError | KeyError | LookupError) and text:
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def check_device(device: Device, timeout_s: float, *, kind: str | None = None,
                 role: str | None = None) -> CheckResult:
    """Connect `device`, read its fault, close it; return within `timeout_s` (plus a few ms)."""
    started = time.monotonic()
    name = role or getattr(device, "name", "") or type(device).__name__
    what = kind or getattr(device, "kind", None) or type(device).__name__
    outcome: dict[str, Any] = {}
    decided = threading.Event()

    def attempt() -> None:
        try:
            device.connect(max(0.05, timeout_s * _CONNECT_SHARE))
            fault = device.fault()
            outcome["error"] = None if fault is None else fault.reason
        except BaseException as exc:  # a check reports whatever went wrong; nothing escapes the thread
            outcome["error"] = describe_error(exc)
        outcome["seconds"] = time.monotonic() - started
        decided.set()
        with contextlib.suppress(Exception):
            device.close()

    thread = threading.Thread(target=attempt, name=f"device check {name}", daemon=True)
    thread.start()
    decided.wait(timeout_s)
    if not decided.is_set():
        return CheckResult(name, what, False, f"no answer within {timeout_s:g} s (connect did not return)",
                           round(time.monotonic() - started, 3))
    # Let a quick close finish so the device is released before the caller moves on.
    thread.join(max(0.0, timeout_s - (time.monotonic() - started)))
    error = outcome.get("error")
    return CheckResult(name, what, error is None, error, round(float(outcome["seconds"]), 3))


def check_devices(devices: dict[str, tuple[Device, str]], timeout_s: float) -> list[CheckResult]:
    """Check several devices at once (role -> (device, kind)); the whole call takes about `timeout_s`."""
    results: dict[str, CheckResult] = {}
    threads = []
    for role, (device, kind) in devices.items():
        def run(role: str = role, device: Device = device, kind: str = kind) -> None:
            results[role] = check_device(device, timeout_s, kind=kind, role=role)
        thread = threading.Thread(target=run, name=f"device checks {role}", daemon=True)
        thread.start()
        threads.append(thread)
    deadline = time.monotonic() + timeout_s + 0.5
    for thread in threads:
        thread.join(max(0.0, deadline - time.monotonic()))
    return [results.get(role) or CheckResult(role, kind, False, f"no answer within {timeout_s:g} s", timeout_s)
            for role, (_, kind) in devices.items()]
