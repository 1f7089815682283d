"""The ``GET /api/status`` body, serialised once per snapshot version and shared by every reader.

The status is about 35 KB of JSON since the operator page. Encoding it for each request (or each tenth
of a second) was most of the control API's work under many clients, so the daemon encodes it once per
version of the tick's snapshot (`StationController.snapshot`), and the HTTP process serves those bytes
as they are: to a client that polls, to the live stream (its ``data:`` line) and, compressed once, to
one that accepts gzip. `watched` is the fingerprint of what makes the live stream push at once.

No aiohttp here: the daemon's process imports this, and only the HTTP process serves.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

# What makes a status worth pushing now; the rest (tick statistics, clocks, poses) rides along.
WATCHED = ("state", "state_number", "mode", "allowed", "causes", "alarms", "counters", "last_part",
           "last_finished", "tree", "io", "reload", "shutdown", "devices", "events")
# A body this old is built again even if the snapshot has no new version: a tick thread that stopped
# publishing must show in ``tick_age_s``, not hide behind a cached body.
MAX_AGE_S = 0.5
GZIP_LEVEL = 6   # ~35 KB -> ~5 KB in about a millisecond, once per version


def fingerprint(status: dict[str, Any]) -> str:
    encoded = json.dumps([status.get(key) for key in WATCHED], sort_keys=True, default=str).encode()
    return hashlib.blake2b(encoded, digest_size=16).hexdigest()


@dataclass
class StatusBody:
    """One encoded status: `key` names it (the same key, the same bytes), `body` is its JSON."""

    key: str
    body: bytes
    watched: str
    _gzipped: bytes | None = field(default=None, repr=False)

    def gzipped(self) -> bytes:
        if self._gzipped is None:   # two threads may both compress: the same bytes, no harm
            self._gzipped = gzip.compress(self.body, GZIP_LEVEL, mtime=0)
        return self._gzipped

    @classmethod
    def of(cls, key: str, status: dict[str, Any]) -> StatusBody:
        return cls(key, json.dumps(status, default=str).encode(), fingerprint(status))


class StatusBodies:
    """The daemon's side: the body of the snapshot's current version, built on first demand.

    `build(snapshot)` makes the status dict from one snapshot (plus what is read at request time:
    tick statistics, tick age). It is called at most once per snapshot version, or again when the
    body is older than `MAX_AGE_S`."""

    def __init__(self, snapshot: Callable[[], dict[str, Any]],
                 build: Callable[[dict[str, Any]], dict[str, Any]]) -> None:
        self._snapshot = snapshot
        self._build = build
        self._lock = threading.Lock()
        self._current: tuple[Any, float, StatusBody] | None = None
        self.builds = 0   # how many bodies were encoded (the tests read it)

    def stale(self) -> None:
        """The next read builds a new body: something the snapshot does not carry changed (a reload
        check that found the line file changed)."""
        with self._lock:
            self._current = None

    def get(self) -> StatusBody:
        with self._lock:   # concurrent readers wait for one build rather than each building
            snapshot = self._snapshot()
            version = snapshot.get("version")
            now = time.monotonic()
            if self._current is not None:
                built_version, built_at, body = self._current
                if version is not None and built_version == version and now - built_at < MAX_AGE_S:
                    return body
            self.builds += 1
            body = StatusBody.of(f"{version}.{self.builds}", self._build(snapshot))
            self._current = (version, now, body)
            return body
