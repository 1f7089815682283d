"""The station file's ``[daemon]`` table: where the control API listens and the daemon's time limits.

Every key is optional; the command line overrides the file (``--port``, ``--host``,
``--stop-timeout``, ``--autostart``)::

    [daemon]
    host = "127.0.0.1"          # loopback only unless you mean it
    port = 8470
    stop_timeout_s = 30.0       # SIGTERM: time for Stopping to reach Stopped before aborting
    abort_timeout_s = 10.0      # then (or after a second signal): time for Aborting to reach Aborted
    command_timeout_s = 2.0     # an HTTP command waits this long for the tick thread, then 503
    reload_check_s = 1.0        # how often the station's files are checked for changes
    late_tick_ms = 2.0          # a tick that starts later than this after its slot counts as late
    autostart = false           # Reset then Start once up (skipped while an alarm needs the operator)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from cell.station.config import StationConfig

DEFAULT_PORT = 8470


@dataclass(frozen=True)
class DaemonSettings:
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    stop_timeout_s: float = 30.0
    abort_timeout_s: float = 10.0
    command_timeout_s: float = 2.0
    reload_check_s: float = 1.0
    late_tick_s: float | None = None    # None: a tenth of the tick period
    autostart: bool = False

    def overridden(self, **values: Any) -> DaemonSettings:
        """These settings with the command line's values (None: keep the file's)."""
        return replace(self, **{k: v for k, v in values.items() if v is not None})

    def to_json(self) -> dict[str, Any]:
        return {"host": self.host, "port": self.port, "stop_timeout_s": self.stop_timeout_s,
                "abort_timeout_s": self.abort_timeout_s, "command_timeout_s": self.command_timeout_s,
                "reload_check_s": self.reload_check_s, "late_tick_s": self.late_tick_s,
                "autostart": self.autostart}


def read_daemon_settings(config: StationConfig) -> DaemonSettings:
    """The ``[daemon]`` table; a bad or unknown key is a `ConfigError` with file and line."""
    table = config.table("daemon")
    defaults = DaemonSettings()
    late_ms = table.get_float("late_tick_ms", None, positive=True)
    settings = DaemonSettings(
        host=table.get_str("host", defaults.host),
        port=table.get_int("port", defaults.port, min=0, max=65535),
        stop_timeout_s=table.get_float("stop_timeout_s", defaults.stop_timeout_s, positive=True),
        abort_timeout_s=table.get_float("abort_timeout_s", defaults.abort_timeout_s, positive=True),
        command_timeout_s=table.get_float("command_timeout_s", defaults.command_timeout_s, min=0.1, max=60.0),
        reload_check_s=table.get_float("reload_check_s", defaults.reload_check_s, min=0.1, max=3600.0),
        late_tick_s=late_ms / 1000.0 if late_ms is not None else None,
        autostart=table.get_bool("autostart", defaults.autostart),
    )
    table.finish()
    return settings
