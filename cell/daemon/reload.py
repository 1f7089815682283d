"""Hot reload: a new version of the station's files, validated off the tick thread, applied at rest.

A watcher thread checks the station's TOML and its XML (with every file it includes) about once a
second by modification time and size. A changed version is *built*: the TOML is re-read with the
daemon's tables (``[daemon]``, ``[lifecycle]``, ``[alarms]``), and every tree the station runs (main
and acting states) is built and set up against the devices that are running now. So a valid version
is one that would start.

- valid: it waits as *pending* and the controller installs it the next time the station rests
  (Stopped, Idle, Held, Aborted; never in Execute or an acting state). The root blackboard carries
  over (the run goes on), except the keys whose ``[blackboard]`` value changed in the file;
- invalid: the running version stays; the errors, one ``PATH:LINE: error: MESSAGE`` line each, are in
  the status and on the operator page until the files change again;
- a change the running devices cannot follow (``[devices]``, ``[sim]``, tick rate, station name,
  ``[daemon]``, ``[records]``, ``[recording]``) is reported as *restart needed* and nothing of it is
  applied: half a change is worse than none.

``cell ctl reload`` (``POST /api/reload``, SIGHUP) forces a check now, even when the files look the
same, and waits for its result.
"""

from __future__ import annotations

import hashlib
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cell.daemon.acting_trees import read_acting_trees
from cell.daemon.alarm_policy import AlarmPolicy, read_alarm_policy
from cell.daemon.logs import station_log
from cell.errors import CellError, ConfigError, ConfigErrors, error_lines
from cell.lifecycle import PackMLState
from cell.station.config import StationConfig, load_station_config
from cell.station.runtime import Station
from cell.tree.document import load_document
from cell.tree.node import TreeContext
from cell.tree.tree import Tree

# Tables whose change the running daemon cannot follow.
# The zone service is made once, when the station is built (its arbiter's handshake state, the robot's
# guard), and a reload shares it: a new [zones] table needs a restart rather than being ignored.
_RESTART_TABLES = ("daemon", "records", "recording", "zones")
Stamp = tuple[int, int]   # (mtime_ns, size); (-1, -1) for a missing file


@dataclass
class StationVersion:
    """One built version of the station's files, ready to install."""

    number: int
    config: StationConfig
    context: TreeContext
    main: Tree
    trees: dict[str, Tree]
    acting: dict[PackMLState, Tree]
    policy: AlarmPolicy
    files: list[Path]
    digest: str
    pollers: list[Callable[[float], None]] = field(default_factory=list)
    changed: list[str] = field(default_factory=list)


class RestartNeeded(CellError):
    """The change cannot be applied to the running devices."""


def _stamp(path: Path) -> Stamp:
    try:
        st = path.stat()
    except OSError:
        return (-1, -1)
    return (st.st_mtime_ns, st.st_size)


def _digest(files: list[Path]) -> str:
    h = hashlib.sha256()
    for path in files:
        h.update(str(path).encode())
        try:
            h.update(path.read_bytes())
        except OSError:
            h.update(b"<missing>")
    return h.hexdigest()


def station_files(config: StationConfig) -> list[Path]:
    """The TOML and every XML file the station's trees come from (includes too)."""
    files = [config.path]
    try:
        files += [Path(f) for f in load_document(config.tree_path).files]
    except CellError:
        files.append(config.tree_path)
    return files


def restart_reasons(old: StationConfig, new: StationConfig, *, sim: bool) -> list[str]:
    reasons: list[str] = []
    if old.name != new.name:
        reasons.append(f"[station] name changed ({old.name} -> {new.name})")
    if old.tick_hz != new.tick_hz:
        reasons.append(f"[station] tick_hz changed ({old.tick_hz:g} -> {new.tick_hz:g})")

    def device_view(config: StationConfig) -> dict[str, Any]:
        return {role: (spec.kind, spec.alias_of, spec.params.data) for role, spec in config.devices.items()}

    old_devices, new_devices = device_view(old), device_view(new)
    if old_devices != new_devices:
        roles = sorted(r for r in set(old_devices) | set(new_devices) if old_devices.get(r) != new_devices.get(r))
        reasons.append(f"[devices] changed ({', '.join(roles)})")
    if sim and (old.sim.world, old.sim.seed, old.sim.params.data) != (new.sim.world, new.sim.seed,
                                                                        new.sim.params.data):
        reasons.append("[sim] changed")
    for table in _RESTART_TABLES:
        if old.params.data.get(table) != new.params.data.get(table):
            reasons.append(f"[{table}] changed")
    return reasons


def build_version(station: Station, number: int) -> StationVersion:
    """Read and build the station's files as they are on disk now, against the running devices.

    Raises `RestartNeeded`, or the config/tree errors of the new version."""
    config = load_station_config(station.config.path)
    reasons = restart_reasons(station.config, config, sim=station.options.sim)
    if reasons:
        raise RestartNeeded("restart needed: " + "; ".join(reasons))
    policy = read_alarm_policy(config)
    acting_ids = read_acting_trees(config, load_document(config.tree_path))
    # The new version is built the way the station was (Station.build, on the running devices: shared
    # root blackboard, setup errors as PATH:LINE); only its trees, context and pollers are kept. Its
    # pollers are the running services' (a zone arbiter: shared, see Station.build).
    scratch = Station(config, station.registry, replace(station.options, clock=station.clock))
    scratch.build(on=station)
    main = scratch.tree
    assert main is not None
    acting = {state: scratch.build_tree(tree_id) for state, tree_id in acting_ids.items()}
    files = station_files(config)
    return StationVersion(number=number, config=config, context=scratch.context, main=main,
                          trees=dict(scratch.trees), acting=acting, policy=policy, files=files,
                          digest=_digest(files), pollers=list(scratch.pollers))


class ReloadWatcher:
    """Watches the station's files on its own thread; the controller takes and installs what it finds."""

    def __init__(self, station: Station, *, check_s: float = 1.0, log_name: str | None = None) -> None:
        """`log_name`: the station's name in the log (a line daemon's stations share one)."""
        self.station = station
        self.log = station_log(log_name)
        self.check_s = check_s
        self._files = station_files(station.config)
        self._stamps = {path: _stamp(path) for path in self._files}
        self._running_digest = _digest(self._files)
        self._version = 1
        self._next_number = 2
        self._lock = threading.Condition()
        self._pending: StationVersion | None = None
        self._errors: list[str] = []
        self._restart: str | None = None
        self._checks = 0
        self._checked_at: float | None = None
        self._applied: list[dict[str, Any]] = []
        self._force = False            # set by check_soon (a signal handler): no lock
        self._force_requests = 0       # forced checks asked for by request_check ...
        self._force_done = 0           # ... and served
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- the thread ----------------------------------------------------------------------------------
    def start(self) -> ReloadWatcher:
        self._thread = threading.Thread(target=self._run, name="cell-reload", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(self.check_s)
            self._wake.clear()
            if self._stop.is_set():
                break
            with self._lock:
                wanted = self._force_requests
            force = self._force or wanted > self._force_done
            self._force = False
            try:
                self.check(force=force)
            except Exception as exc:  # the watcher must outlive any surprise in a build
                self.log.error("reload check raised %s: %s\n%s", type(exc).__name__, exc,
                          "".join(traceback.format_exception(exc)).rstrip())
            finally:
                with self._lock:
                    self._force_done = max(self._force_done, wanted)
                    self._lock.notify_all()

    # -- checking -------------------------------------------------------------------------------------
    def check(self, *, force: bool = False) -> None:
        """Look at the files now; build and validate a changed version (any version when `force`)."""
        stamps = {path: _stamp(path) for path in self._files}
        if not force and stamps == self._stamps:
            return
        changed = [str(p) for p in self._files if stamps.get(p) != self._stamps.get(p)]
        self._stamps = stamps
        with self._lock:
            number = self._next_number
        pending: StationVersion | None = None
        errors: list[str] = []
        restart: str | None = None
        try:
            version = build_version(self.station, number)
        except RestartNeeded as exc:
            restart = str(exc)
        except (CellError, ConfigError, ConfigErrors) as exc:
            errors = error_lines(exc)
        except Exception as exc:
            errors = [f"error: building the new version raised {type(exc).__name__}: {exc}"]
        else:
            self._files = version.files
            self._stamps = {path: _stamp(path) for path in self._files}
            if version.digest != self._running_digest:
                version.changed = changed or ["(forced check)"]
                pending = version
        with self._lock:
            had_pending = self._pending is not None
            self._pending, self._errors, self._restart = pending, errors, restart
            if pending is not None:
                self._next_number += 1
            self._checks += 1
            self._checked_at = time.time()
            self._lock.notify_all()
        if restart:
            self.log.warning("reload: %s; the running version stays", restart)
        for line in errors:
            self.log.warning("reload: %s", line)
        if errors:
            self.log.warning("reload: the new version is invalid; the running version %d stays", self._version)
        if pending is not None:
            self.log.info("reload: version %d is valid (%s); it applies when the station rests "
                     "(Stopped, Idle, Held, Aborted)", pending.number, ", ".join(pending.changed))
        elif had_pending and not errors and not restart:
            self.log.info("reload: the files are back to the running version %d", self._version)

    def check_soon(self) -> None:
        """Force a check on the watcher thread without waiting (safe from a signal handler: no lock)."""
        self._force = True
        self._wake.set()

    def request_check(self, timeout_s: float) -> dict[str, Any]:
        """Force a check now and wait (bounded) for it; the reload status afterwards."""
        with self._lock:
            self._force_requests += 1
            wanted = self._force_requests
        self._wake.set()
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while self._force_done < wanted:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._lock.wait(left)
            done = self._force_done >= wanted
        status = self.status()
        status["checked"] = done
        return status

    # -- what the controller does with it ---------------------------------------------------------------
    def take_pending(self) -> StationVersion | None:
        """The validated version waiting to be installed, if any (and if it is not what already runs)."""
        with self._lock:
            version, self._pending = self._pending, None
            if version is not None and version.digest == self._running_digest:
                return None   # built while an identical version was being installed
            return version

    def applied(self, version: StationVersion, state: str) -> None:
        with self._lock:
            self._version = version.number
            self._running_digest = version.digest
            self._applied = [*self._applied[-4:], {"version": version.number, "at": time.time(), "state": state,
                                                   "changed": version.changed}]
        self.log.info("reload: version %d applied in %s (%s)", version.number, state, ", ".join(version.changed))

    def status(self) -> dict[str, Any]:
        with self._lock:
            pending = self._pending
            return {
                "version": self._version,
                "files": [str(p) for p in self._files],
                "pending": {"version": pending.number, "changed": pending.changed} if pending else None,
                "errors": list(self._errors),
                "restart_needed": self._restart,
                "checks": self._checks,
                "checked_at": self._checked_at,
                "applied": list(self._applied),
            }
