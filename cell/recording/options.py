"""What to record and where: the station's ``[recording]`` table and the command-line sinks.

The station file says how a recording of this station looks (how often it is flushed, how camera
frames are compressed, when a file is cut into a new segment); the command line says where it goes
(``--record PATH.rrd``, ``--rerun-connect URL``, ``--rerun-spawn``). Recording is off unless one of
the sinks is given. Every key of the table, with its default::

    [recording]
    flush_s = 5.0          # station seconds between two flushes to the sink (what a crash can lose)
    snapshot_s = 30.0      # station seconds between two full snapshots of every node's status
    segment_mb = 256.0     # a file segment is closed and the next one started at this size ...
    segment_s = 3600.0     # ... or after this many station seconds (0: no limit)
    images = true          # record the camera frames the station grabbed
    jpeg_quality = 80      # 1..100
    image_scale = 1.0      # frames are downscaled by this factor before compression (0.05..1)
    image_queue = 4        # frames waiting for the compressor; when full, new frames are dropped
    image_every = 1        # record one frame in N per camera
    joints_s = 0.0         # a moving robot's joints at most this often (0: every tick; --sim default 0.5)

    [recording.frames]     # extra fixed frames for the 3D view: NAME = "x;y;z;rx;ry;rz" (robot base, mm, rad)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from algo.geometry import Pose
from cell.errors import CellError
from devices.params import Params


@dataclass
class SinkOptions:
    """Where the recording goes. At least one of the three, or recording is off."""

    record: Path | None = None          # file: segments PATH-0001.rrd, PATH-0002.rrd, ...
    connect: str | None = None          # a running viewer: rerun+http://HOST:PORT/proxy
    spawn: bool = False                 # start a local viewer and stream to it
    spawn_port: int = 9876

    @property
    def enabled(self) -> bool:
        return self.record is not None or self.connect is not None or self.spawn


@dataclass
class RecordingOptions:
    sinks: SinkOptions = field(default_factory=SinkOptions)
    # Each flush writes one chunk per entity that changed, about 1.3 kB of schema each: at 5 s the
    # starter station writes about 20 MB per hour, at 1 s it would be twice that.
    flush_s: float = 5.0
    snapshot_s: float = 30.0
    segment_mb: float = 256.0
    segment_s: float = 3600.0
    images: bool = True
    jpeg_quality: int = 80
    image_scale: float = 1.0
    image_queue: int = 4
    image_every: int = 1
    joints_s: float | None = None       # None: every tick on real devices, 0.5 s on a simulated arm
    frames: dict[str, Pose] = field(default_factory=dict)
    recording_id: str | None = None     # default: a new random id per run
    application_id: str | None = None   # default: "cell-<station name>"

    @classmethod
    def from_table(cls, table: Params, sinks: SinkOptions | None = None, **overrides: Any) -> RecordingOptions:
        """Read a station's ``[recording]`` table (errors name the file, line and key); `overrides`
        (not None) win over the table, as command-line options do."""
        opts = cls(sinks=sinks or SinkOptions())
        opts.flush_s = table.get_float("flush_s", opts.flush_s, min=0.01, max=600.0)
        opts.snapshot_s = table.get_float("snapshot_s", opts.snapshot_s, min=0.01)
        opts.segment_mb = table.get_float("segment_mb", opts.segment_mb, min=0.0)
        opts.segment_s = table.get_float("segment_s", opts.segment_s, min=0.0)
        opts.images = table.get_bool("images", opts.images)
        opts.jpeg_quality = table.get_int("jpeg_quality", opts.jpeg_quality, min=1, max=100)
        opts.image_scale = table.get_float("image_scale", opts.image_scale, min=0.05, max=1.0)
        opts.image_queue = table.get_int("image_queue", opts.image_queue, min=1, max=256)
        opts.image_every = table.get_int("image_every", opts.image_every, min=1)
        opts.joints_s = table.get_float("joints_s", opts.joints_s, min=0.0)
        frames = table.table("frames", {})
        for name in list(frames.keys()):
            text = frames.get_str(name)
            try:
                opts.frames[name] = Pose.parse(text)
            except ValueError as exc:
                raise frames.error(name, str(exc)) from None
        frames.finish()
        table.finish()
        for key, value in overrides.items():
            if value is None:
                continue
            if not hasattr(opts, key):
                raise TypeError(f"unknown recording option {key!r}")
            setattr(opts, key, value)
        opts.check()
        return opts

    def check(self) -> None:
        for option, key, value in (("--record-segment-mb", "segment_mb", self.segment_mb),
                                   ("--record-segment-s", "segment_s", self.segment_s)):
            if value < 0:
                raise CellError(f"{option} / [recording] {key}: must be >= 0 (0: no limit), got {value:g}")
        if self.snapshot_s < self.flush_s:
            # A snapshot is written with a flush; asking for more often would only mean "every flush".
            self.snapshot_s = self.flush_s
