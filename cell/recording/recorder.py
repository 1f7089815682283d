"""The recorder: watches a running station and writes everything it does into a rerun recording.

It is an observer (BT.CPP's ``StatusChangeLogger``, py_trees' visitors): it subscribes to the
station's tick listeners, each tree's status listener, the telemetry bus and the alarm and event
logs; skills never call it. The daemon tells it PackML state changes through `record_state`.

Per tick it appends plain values to per-entity columns (`cell.recording.columns`) and, every
``flush_s`` of station time, sends them with one ``send_columns`` per entity; camera frames go to
a worker thread (`cell.recording.images`). What a segment needs to be read alone (station, tree
outline, fixed frames, the full current state) is logged again at the start of every segment; a hot
reload that replaces a recorded tree starts a new segment (a segment holds one layout per tree).
docs/recording.md lists every entity.

Lifecycle: `Recorder.attach(station, options)` after ``Station.build()``; `close()` after
``Station.close()`` (so the halt of the tree is recorded too): it flushes, joins the image worker and
closes the sink, leaving no thread behind.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rerun as rr

from cell.recording.blueprint import station_blueprint
from cell.recording.columns import ColumnBatch
from cell.recording.events import EventRecorder
from cell.recording.frames import log_cell
from cell.recording.images import ImagePipeline
from cell.recording.options import RecordingOptions
from cell.recording.signals import SignalLog, unique_devices
from cell.recording.sink import RecordingSink
from cell.recording.tree_log import TreeLog
from devices.interfaces import Camera

if TYPE_CHECKING:
    from cell.station.runtime import Station
    from cell.tree.tree import Tree

log = logging.getLogger("cell.recording")


@dataclass
class RecorderStats:
    ticks: int = 0
    flushes: int = 0
    chunks: int = 0
    frames_written: int = 0
    frames_dropped: dict[str, int] = field(default_factory=dict)
    segments: list[str] = field(default_factory=list)
    errors: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"ticks": self.ticks, "flushes": self.flushes, "chunks": self.chunks,
                "frames_written": self.frames_written, "frames_dropped": dict(self.frames_dropped),
                "segments": list(self.segments), "errors": self.errors}


class Recorder:
    """One station's recording. Use `Recorder.attach`; `close()` when the station has stopped."""

    def __init__(self, station: Station, options: RecordingOptions) -> None:
        self.station = station
        self.options = options
        self.batch = ColumnBatch()
        self.trees = TreeLog(self.batch)
        joints_s = options.joints_s if options.joints_s is not None else (0.5 if station.options.sim else 0.0)
        self.signals = SignalLog(self.batch, station.devices, joints_s=joints_s)
        self.events = EventRecorder(self.batch, self._now)
        self.cameras = [role for role, _ in unique_devices(station.devices, Camera)]
        app = options.application_id or f"cell-{station.config.name}"
        rid = options.recording_id or uuid.uuid4().hex
        self.sink = RecordingSink(options, app, rid)
        self.images: ImagePipeline | None = None
        self.stats = RecorderStats()
        self._closed = False
        self._next_flush = 0.0
        self._next_snapshot = 0.0
        self._tick = 0
        self._time = 0.0
        self._reported: set[str] = set()
        self._tree_ids: set[int] = set()

    # -- attaching ----------------------------------------------------------------------------------
    @classmethod
    def attach(cls, station: Station, options: RecordingOptions) -> Recorder:
        """Start recording `station` (built, with its main tree) to the sinks in `options`."""
        recorder = cls(station, options)
        try:
            recorder._start()
        except BaseException:
            recorder._abandon()
            raise
        return recorder

    def _abandon(self) -> None:
        """Undo a start that failed half way: no worker thread or open sink is left behind."""
        self._closed = True
        if self.on_tick in self.station.tick_listeners:
            self.station.tick_listeners.remove(self.on_tick)
        if self.images is not None:
            self.images.close()
        self.sink.close()

    def _start(self) -> None:
        station = self.station
        for key, tree in station.trees.items():
            self.trees.watch(tree, tree.tree_id if key == "" else key)
        self._tree_ids = {id(tree) for tree in station.trees.values()}
        self.sink.blueprint = self._blueprint()
        now = station.clock.now()
        self._tick, self._time = station.tick_count, now
        self.sink.open(now)
        if self.options.images:
            self.images = ImagePipeline(self.sink.rec, quality=self.options.jpeg_quality,
                                        scale=self.options.image_scale, queue_size=self.options.image_queue,
                                        every=self.options.image_every, on_drop=self._on_drop)
        self._begin_segment()
        station.tick_listeners.append(self.on_tick)
        station.telemetry.subscribe(self._on_telemetry)
        station.alarms.subscribe(self._guarded("alarm", self.events.on_alarm))
        station.events.subscribe(self._guarded("event", self.events.on_event))
        self._next_flush = now + self.options.flush_s
        self._next_snapshot = now + self.options.snapshot_s

    def _guarded(self, where: str, listener: Callable[[Any], None]) -> Callable[[Any], None]:
        def call(item: Any) -> None:
            try:
                listener(item)
            except Exception as exc:
                self._failed(where, exc)
        return call

    def _blueprint(self) -> Any:
        return station_blueprint([w.prefix for w in self.trees.trees], self.cameras, self.signals.robot_roles)

    def _send_blueprint(self) -> None:
        """A view appeared (a camera, a tree): the new layout becomes the default, and the next segments'."""
        self.sink.blueprint = self._blueprint()
        self.sink.rec.send_blueprint(self.sink.blueprint, make_active=False, make_default=True)

    def _begin_segment(self) -> None:
        """What makes a segment readable on its own: static entities, then the full current state."""
        rec = self.sink.rec
        station = self.station
        config = station.config
        rec.send_recording_name(f"{config.name}")
        rec.log("station", rr.TextDocument(self._station_text(), media_type="text/markdown"), static=True)
        log_cell(rec, config, self.signals.robot_roles, self.options.frames)
        self.trees.log_static(rec)
        self.signals.log_static(rec)
        tick, t = self._tick, self._time
        with self.batch.lock:
            self.trees.full_state(tick, t)
            self.signals.full_state(tick, t)
        if self.sink.current is not None:
            self.stats.segments.append(str(self.sink.current))

    def _station_text(self) -> str:
        config = self.station.config
        opts = self.station.options
        seed = opts.seed if opts.seed is not None else config.sim.seed
        lines = [f"# Station `{config.name}`", "", config.description or "", "",
                 f"- station file: `{config.path}`", f"- tree file: `{config.tree_path}`",
                 f"- tick rate: {config.tick_hz:g} Hz",
                 f"- simulated: {f'yes, seed {seed}' if opts.sim else 'no'}",
                 f"- recording id: `{self.sink.recording_id}`"]
        if self.sink.current is not None:
            lines.append(f"- segment: `{Path(self.sink.current).name}`")
        return "\n".join(lines)

    # -- observing ------------------------------------------------------------------------------------
    def _now(self) -> tuple[int, float]:
        """(tick, station time) for something that happens now: during tick N (or just before it, as
        the daemon's commands do) it is attributed to tick N."""
        return self.station.tick_count + 1, self.station.clock.now()

    def on_tick(self, station: Station) -> None:
        if self._closed:
            return
        try:
            self._on_tick(station)
        except Exception as exc:  # the station must never die of its recording
            self._failed("tick", exc)

    def _failed(self, where: str, exc: Exception) -> None:
        self.stats.errors += 1
        key = f"{where}: {type(exc).__name__}: {exc}"
        if key not in self._reported:
            self._reported.add(key)
            log.error("recording: %s (recording goes on; later repeats are not logged)", key)

    def _on_tick(self, station: Station) -> None:
        tick = station.tick_count
        t = station.clock.now()
        self._tick, self._time = tick, t
        if len(station.trees) != len(self._tree_ids) or any(
                id(tree) not in self._tree_ids for tree in station.trees.values()):
            self._watch_new_trees()
        with self.batch.lock:
            self.trees.on_tick(tick, t)
            self.signals.on_tick(tick, t)
        self.stats.ticks += 1
        if t >= self._next_flush:
            self.flush()

    def _watch_new_trees(self) -> None:
        """A tree the station built after recording started (a PackML acting state's tree, a reload)."""
        watched_keys = {w.key for w in self.trees.trees}
        fresh = [(key or tree.tree_id, tree) for key, tree in self.station.trees.items()
                 if id(tree) not in self._tree_ids]
        if self.sink.current is not None and any(key in watched_keys for key, _ in fresh):
            self._new_segment_for(fresh)
            return
        for key, tree in self.station.trees.items():
            if id(tree) not in self._tree_ids:
                watched = self.trees.watch(tree, key or tree.tree_id)
                self.trees.log_static(self.sink.rec, [watched])
                with self.batch.lock:
                    self.trees.full_state(self._tick, self._time, [watched])
                self._send_blueprint()
        self._tree_ids = {id(tree) for tree in self.station.trees.values()}

    def _new_segment_for(self, fresh: list[tuple[str, Tree]]) -> None:
        """A reload replaced a recorded tree: its layout (the snapshot's node names) is static in a
        segment, so the new version starts a new segment and each segment keeps one layout per tree."""
        for key, tree in fresh:
            self.trees.watch(tree, key)
        self._tree_ids = {id(tree) for tree in self.station.trees.values()}
        self.sink.blueprint = self._blueprint()
        with self.batch.lock:
            self.stats.chunks += self.batch.send(self.sink.rec)   # what the old version did: its segment
        self.sink.rotate(self._time)
        self._begin_segment()

    def _on_telemetry(self, topic: str, payload: dict[str, Any]) -> None:
        if self._closed:
            return
        try:
            self._record_telemetry(topic, payload)
        except Exception as exc:  # a skill's publish must never fail because of the recorder
            self._failed(f"telemetry {topic}", exc)

    def _record_telemetry(self, topic: str, payload: dict[str, Any]) -> None:
        if topic == "frame":
            self._on_frame(payload)
        elif topic == "measurement":
            self.events.on_measurement(payload)
        elif topic == "located":
            self.events.on_located(payload)
        elif topic == "part":
            self.events.on_part(payload)
        elif topic == "target":
            self.events.on_target(payload)
        elif topic == "zone":
            tick, t = self._now()
            with self.batch.lock:
                self.signals.on_zone(tick, t, payload)
        else:
            self.events.on_other(topic, payload)

    def _on_frame(self, payload: Mapping[str, Any]) -> None:
        if self.images is None:
            return
        camera = str(payload.get("camera", "camera"))
        if camera not in self.cameras:
            self.cameras.append(camera)
            self._send_blueprint()
        tick, t = self._now()
        self.images.submit(tick, t, camera, payload.get("image"), payload.get("overlays") or ())

    def _on_drop(self, camera: str, count: int, tick: int, t: float) -> None:
        self.stats.frames_dropped[camera] = count
        with self.batch.lock:
            self.batch.scalar(f"cameras/{rr.escape_entity_path_part(camera)}/dropped").add(tick, t, float(count))

    def record_state(self, name: str, number: int, command: str | None = None) -> None:
        """A PackML state change: state name, PackTags number, the command that caused it (if any)."""
        if not self._closed:
            try:
                self.events.record_state(name, number, command)
            except Exception as exc:
                self._failed("PackML state", exc)

    # -- flushing -------------------------------------------------------------------------------------
    def flush(self) -> None:
        """Send what was gathered; snapshot the trees when due; start a new segment when due."""
        t = self._time
        with self.batch.lock:
            if t >= self._next_snapshot:
                self.trees.snapshot(self._tick, t)
                self._next_snapshot = t + self.options.snapshot_s
            self.stats.chunks += self.batch.send(self.sink.rec)
        self.stats.flushes += 1
        self._next_flush = t + self.options.flush_s
        if self.sink.rotation_due(t):
            self.sink.rotate(t)
            self._begin_segment()
            with self.batch.lock:
                self.stats.chunks += self.batch.send(self.sink.rec)
        self.sink.flush(wait_s=0.0)

    def close(self) -> None:
        """Record what is still pending (the tree's halt), flush, join the image worker, close the sink."""
        if self._closed:
            return
        station = self.station
        # The halt of the tree (Station.close) comes after the last tick: like any event between
        # ticks it belongs to the next tick number.
        self._tick, self._time = self._now()
        with self.batch.lock:
            self.trees.on_tick(self._tick, self._time)
        self._closed = True
        self.trees.enabled = False
        self.events.enabled = False
        if self.on_tick in station.tick_listeners:
            station.tick_listeners.remove(self.on_tick)
        if self.images is not None:
            self.images.close()
            self.stats.frames_written = self.images.written
        with self.batch.lock:
            self.trees.snapshot(self._tick, self._time)
            self.stats.chunks += self.batch.send(self.sink.rec)
        self.sink.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
