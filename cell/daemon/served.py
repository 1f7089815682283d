"""What every daemon serves the same way, one station or a line of them.

The control API runs in a process of its own, supervised (`cell.daemon.http_process`): the tick thread
never shares its interpreter with 200 polling clients, and a crashed or killed server is started again
on the same socket while an info alarm (``api_down``) says the API is down. ``/api/status`` is one
snapshot taken on the tick thread at a tick boundary, versioned, and encoded once per version
(`cell.daemon.status_body`); a command is answered only once the snapshot that shows it is out (the
tick answers after it publishes). `Daemon` (one station) and `LineDaemon` (a line file) both build on
`ServedDaemon` and differ only in what their snapshot holds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from cell.daemon.http_process import HttpProcess
from cell.daemon.status_body import StatusBodies, StatusBody

if TYPE_CHECKING:
    from cell.alarms import Alarm, AlarmLog, EventLog

STARTING = {"state": None, "starting": True}


class ServedDaemon:
    """The control API's process and the versioned status, for a daemon that sets `sim`, `token_hint`
    and calls `_open_api`, `_serve_status` and (each tick) `_watch_api`."""

    sim: bool
    token_hint: str

    def __init__(self) -> None:
        self.api: HttpProcess | None = None
        self.bodies: StatusBodies | None = None
        self._snapshot_of: Callable[[], dict[str, Any]] | None = None
        self._status_of_snapshot: Callable[[dict[str, Any]], dict[str, Any]] | None = None
        self._api_alarm: Alarm | None = None

    def _open_api(self, token: str, host: str, port: int, engineer_token: str) -> HttpProcess:
        """Bind the control port and start the API's first process (a port in use fails here, before
        anything moves); it serves once `start()` is called."""
        self.api = HttpProcess(self, token, host, port, engineer_token=engineer_token)
        return self.api

    def _serve_status(self, snapshot: Callable[[], dict[str, Any]],
                      build: Callable[[dict[str, Any]], dict[str, Any]]) -> None:
        """`snapshot()` gives the tick's latest versioned snapshot, `build` the status of one snapshot
        (adding what is the daemon's own: its pid, url, tick statistics)."""
        self._snapshot_of, self._status_of_snapshot = snapshot, build
        self.bodies = StatusBodies(snapshot, build)

    def _watch_api(self, alarms: AlarmLog, events: EventLog, what_runs_on: str) -> None:
        """An info alarm while the control API's process is down (its supervisor restarts it), cleared
        when it is back: the station runs on, and the operator page cannot say so itself. On the tick
        thread."""
        api = self.api
        if api is None:
            return
        if not api.up and self._api_alarm is None:
            self._api_alarm = alarms.raise_alarm(
                "control_api", f"the control API's process exited (code {api.last_exit}): restarting it; "
                f"{what_runs_on}", code="api_down", alarm_class="info", detected_by="supervisor")
        elif api.up and self._api_alarm is not None:
            alarms.deactivate(self._api_alarm)
            self._api_alarm = None
            events.log("daemon", f"the control API is back (restart {api.restarts})", "device")

    def api_status(self) -> dict[str, Any] | None:
        return self.api.status() if self.api is not None else None

    # -- the Backend the HTTP API serves (the threads answering its process) ------------------------------
    def status(self) -> dict[str, Any]:
        if self._snapshot_of is None or self._status_of_snapshot is None:
            return dict(STARTING)
        return self._status_of_snapshot(self._snapshot_of())

    def status_body(self) -> StatusBody:
        """The status encoded once per snapshot version."""
        if self.bodies is None:
            return StatusBody.of("starting", dict(STARTING))
        return self.bodies.get()
