"""Where a running daemon can be found: one small JSON file per daemon, for ``cell ctl`` without ``--url``.

A daemon writes ``daemons/STATION.PID.json`` under the data directory once it listens (its URL, pid,
station and token file; never the token) and removes it at exit. A line daemon writes its line's name
and lists its stations, so ``cell ctl --station NAME`` finds it by any of them. A daemon killed with -9 leaves its
file behind: a file whose pid is no longer running is stale, and is removed when found.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from cell.errors import CellError
from cell.records import default_data_dir

DIR_NAME = "daemons"


def runtime_dir() -> Path:
    return default_data_dir() / DIR_NAME


@dataclass(frozen=True)
class RunningDaemon:
    station: str
    url: str
    pid: int
    token_file: str | None
    path: Path
    stations: tuple[str, ...] = ()   # a line daemon's stations (keys and names); empty for one station

    def runs(self, name: str) -> bool:
        return name == self.station or name in self.stations


def write_runtime_file(station: str, url: str, token_file: Path, directory: Path | None = None, *,
                       stations: list[str] | None = None) -> Path:
    """Announce this daemon; returns the file to remove at exit. Written whole (a rename), mode 0600."""
    directory = directory or runtime_dir()
    directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    path = directory / f"{station}.{os.getpid()}.json"
    temporary = path.with_suffix(".tmp")
    body = json.dumps({"station": station, "url": url, "pid": os.getpid(), "token_file": str(token_file),
                       "started_wall": time.time(), **({"stations": stations} if stations else {})})
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(body + "\n")
    os.replace(temporary, path)
    return path


def remove_runtime_file(path: Path) -> None:
    path.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:   # running, as another user
        return True
    return True


def running_daemons(directory: Path | None = None) -> list[RunningDaemon]:
    """The daemons whose files are there and whose pid still runs; stale and unreadable files are removed."""
    directory = directory or runtime_dir()
    found = []
    for path in sorted(directory.glob("*.json")):
        try:
            entry = json.loads(path.read_text(encoding="utf-8"))
            daemon = RunningDaemon(str(entry["station"]), str(entry["url"]), int(entry["pid"]),
                                   entry.get("token_file"), path, tuple(str(s) for s in entry.get("stations", [])))
        except (OSError, ValueError, KeyError, TypeError):
            path.unlink(missing_ok=True)
            continue
        if _alive(daemon.pid):
            found.append(daemon)
        else:
            path.unlink(missing_ok=True)   # a daemon that died without cleaning up
    return found


def find_daemon(station: str | None, directory: Path | None = None) -> RunningDaemon | None:
    """The one running daemon (of `station`, if given); None when there is none; `CellError` when the
    choice is not clear."""
    daemons = running_daemons(directory)
    if station is not None:
        daemons = [d for d in daemons if d.runs(station)]
    if len(daemons) > 1:
        listed = ", ".join(f"{d.station} (pid {d.pid}) at {d.url}" for d in daemons)
        raise CellError(f"several daemons run: {listed}; say which with --station NAME or --url")
    return daemons[0] if daemons else None
