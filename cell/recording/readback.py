"""Reading a recording back in Python: what is in a segment, and the tree at any tick.

For a person who wants numbers rather than the viewer (a test, a notebook, a report), on top of the
SDK's `rerun.chunk.RrdReader`. A segment cut short by a crash (no footer) is read by a whole-file
scan; one whose last message is truncated is read by ``rerun rrd merge SEGMENT -o FIXED.rrd`` first.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
from rerun.chunk import Chunk, RrdReader

from cell.recording.columns import STATION_TIME, TICK


@dataclass
class Segment:
    """The chunks of one ``.rrd`` segment, by entity path."""

    path: Path
    application_id: str
    recording_id: str
    chunks: dict[str, list[Chunk]] = field(default_factory=dict)

    @property
    def entities(self) -> set[str]:
        return set(self.chunks)

    @property
    def timelines(self) -> set[str]:
        return {name for chunks in self.chunks.values() for c in chunks for name in c.timeline_names}

    def rows(self, entity: str, component: str) -> list[tuple[int | None, Any]]:
        """(tick, value) of every row of `entity` that has `component`, sorted by tick; static rows have
        tick None and come first."""
        out: list[tuple[int | None, Any]] = []
        for chunk in self.chunks.get(_norm(entity), []):
            batch = chunk.to_record_batch()
            names = batch.schema.names
            if component not in names:
                continue
            values = batch.column(component).to_pylist()
            ticks = batch.column(TICK).to_pylist() if TICK in names else [None] * len(values)
            out.extend(zip(ticks, values))
        out.sort(key=lambda row: -1 if row[0] is None else row[0])
        return out

    def times(self, entity: str) -> list[tuple[int, float]]:
        """(tick, station time in s) of every temporal row of `entity`."""
        out: list[tuple[int, float]] = []
        for chunk in self.chunks.get(_norm(entity), []):
            batch = chunk.to_record_batch()
            if TICK not in batch.schema.names or STATION_TIME not in batch.schema.names:
                continue
            ns = batch.column(STATION_TIME).cast(pa.int64()).to_pylist()
            out.extend(zip(batch.column(TICK).to_pylist(), (n / 1e9 for n in ns)))
        return sorted(out)

    def latest(self, entity: str, component: str, tick: int) -> Any:
        """The value of `component` on `entity` at `tick` (the viewer's latest-at), or None."""
        value = None
        for at, row in self.rows(entity, component):
            if at is not None and at > tick:
                break
            value = row
        return value


def read_segment(path: str | Path) -> Segment:
    """Every chunk of one segment's (first) recording."""
    path = Path(path)
    with warnings.catch_warnings():
        # A segment without footer (the last one after a crash) is read by a scan; the SDK warns.
        warnings.simplefilter("ignore")
        reader = RrdReader(path)
        stores = reader.recordings()
        store = stores[0] if stores else None
        chunks = list(reader.stream(store=store))
    segment = Segment(path, store.application_id if store else "", store.recording_id if store else "")
    for chunk in chunks:
        segment.chunks.setdefault(_norm(chunk.entity_path), []).append(chunk)
    return segment


def node_statuses(segment: Segment, tree_id: str, tick: int) -> dict[str, str]:
    """Every node's status (node path -> IDLE/RUNNING/SUCCESS/FAILURE) at the end of `tick`, rebuilt the
    compact way: the last snapshot at or before `tick`, then each node's changes after it."""
    prefix = f"/tree/{tree_id}"
    paths_rows = segment.rows(f"{prefix}/snapshot", "paths")
    if not paths_rows:
        raise KeyError(f"no tree {tree_id!r} in {segment.path}")
    paths: list[str] = paths_rows[0][1]
    snap_tick, snapshot = -1, None
    for at, statuses in segment.rows(f"{prefix}/snapshot", "status"):
        if at is not None and at <= tick:
            snap_tick, snapshot = at, statuses
    if snapshot is None:
        raise KeyError(f"no snapshot of tree {tree_id!r} at or before tick {tick} in {segment.path}")
    result = dict(zip(paths, snapshot))
    node_entities = _node_entities(segment, prefix)
    for path, entity in zip(paths, node_entities):
        for at, state in segment.rows(entity, "StateChange:state"):
            if at is not None and snap_tick < at <= tick:
                result[path] = state[0]
    return result


def _node_entities(segment: Segment, prefix: str) -> list[str]:
    """The node entities of a tree in node order (the snapshot's static ``node_entities``)."""
    rows = segment.rows(f"{prefix}/snapshot", "node_entities")
    if not rows:
        raise KeyError(f"no node list for {prefix} in {segment.path}")
    return [_norm(e) for e in rows[0][1]]


def _norm(entity: str) -> str:
    return entity if entity.startswith("/") else "/" + entity


def segments_of(paths: Iterable[str | Path]) -> list[Segment]:
    return [read_segment(p) for p in paths]
