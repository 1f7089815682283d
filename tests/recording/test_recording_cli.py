"""`cell run --record/--rerun-*` as a user calls it, the [recording] table's errors, deterministic
content for a seeded run, and camera frames dropped (never waited for) when the compressor is busy."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pytest
from recording_kit import RERUN, make_station, open_station, options, run_recorded, verify

from cell.cli.main import main
from cell.ports import free_loopback_port as free_port
from cell.recording import Recorder
from cell.recording.images import FrameJob
from cell.recording.readback import Segment, node_statuses, read_segment


def test_cell_run_records_and_reports_the_segments(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    make_station(tmp_path / "trees")
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    code = main(["run", "demo", "--sim", "--parts", "1", "--json", "--quiet", "--db", str(tmp_path / "p.sqlite"),
                 "--record", str(tmp_path / "one.rrd")])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert summary["recording"]["segments"] == [str(tmp_path / "one-0001.rrd")]
    assert summary["recording"]["ticks"] == summary["ticks"]
    assert verify(tmp_path / "one-0001.rrd").returncode == 0


@pytest.mark.parametrize("argv, message", [
    (["--rerun-spawn"], "--rerun-spawn: there is no display here"),
    (["--record", "out.txt"], "a recording file ends in .rrd"),
    (["--record", "no/such/dir/out.rrd"], "does not exist"),
    (["--rerun-connect", "foo://bar"], "--rerun-connect foo://bar: invalid endpoint"),
    (["--record", "out.rrd", "--record-segment-mb", "-3"], "--record-segment-mb / [recording] segment_mb: must be >= 0"),
])
def test_sink_errors_are_clear(tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
                               argv: list[str], message: str) -> None:
    make_station(tmp_path / "trees")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    capsys.readouterr()
    assert main(["run", "demo", "--sim", "--parts", "1", "--quiet", "--db", str(tmp_path / "p.sqlite"), *argv]) == 1
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


@pytest.mark.parametrize("table, fragment", [
    ('[recording]\nflush_s = "often"\n', "recording.flush_s: expected a number"),
    ("[recording]\nflush_every = 2\n", "recording.flush_every: unknown key"),
    ('[recording.frames]\ncamera = "1;2"\n', "recording.frames.camera: a pose is"),
])
def test_recording_table_errors_name_file_line_key(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                   monkeypatch: pytest.MonkeyPatch, table: str, fragment: str) -> None:
    toml = make_station(tmp_path / "trees", extra_toml=table)
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()
    assert main(["run", "demo", "--sim", "--parts", "1", "--quiet", "--db", str(tmp_path / "p.sqlite"),
                 "--record", str(tmp_path / "x.rrd")]) == 1
    err = capsys.readouterr().err
    line = toml.read_text().splitlines().index(table.splitlines()[1]) + 1
    assert f"{toml}:{line}: error: {fragment}" in err


def test_recording_table_sets_frames_and_images(tmp_path: Path) -> None:
    toml = make_station(tmp_path / "trees", extra_toml='[recording]\nflush_s = 0.5\nimage_scale = 0.25\n'
                                                       '[recording.frames]\nfixed_camera = "400;0;700;3.14159;0;0"\n')
    opts = options(tmp_path / "t.rrd", toml=toml)
    assert opts.flush_s == 0.5 and opts.image_scale == 0.25 and set(opts.frames) == {"fixed_camera"}
    station = open_station(toml)
    recorder = Recorder.attach(station, opts)
    station.tick()
    station.close()
    recorder.close()
    seg = read_segment(recorder.stats.segments[0])
    translation = seg.latest("/cell/robot/frames/fixed_camera", "Transform3D:translation", 0)
    assert translation[0] == pytest.approx([0.4, 0.0, 0.7])


def _content(seg: Segment) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every entity, without the SDK's row ids and the wall-clock recording properties."""
    out: dict[str, list[tuple[Any, ...]]] = {}
    for entity, chunks in seg.chunks.items():
        if entity == "/__properties":
            continue
        rows: list[tuple[Any, ...]] = []
        for chunk in chunks:
            batch = chunk.to_record_batch()
            names = [n for n in batch.schema.names if n != "rerun.controls.RowId"]
            columns = [batch.column(n).cast(pa.int64()) if pa.types.is_duration(batch.column(n).type)
                       else batch.column(n) for n in names]
            values = [c.to_pylist() for c in columns]
            rows.extend(tuple(zip(names, row)) for row in zip(*values))
        out[entity] = sorted(rows, key=repr)
    return out


def test_same_seed_same_recording(tmp_path: Path) -> None:
    toml = make_station(tmp_path / "trees")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, _ = run_recorded(toml, tmp_path / "a" / "run.rrd", 500, seed=7, recording_id="same")
    b, _ = run_recorded(toml, tmp_path / "b" / "run.rrd", 500, seed=7, recording_id="same")
    content_a = _content(read_segment(a.stats.segments[0]))
    content_b = _content(read_segment(b.stats.segments[0]))
    assert set(content_a) == set(content_b)
    for entity in content_a:
        assert content_a[entity] == content_b[entity], entity


def test_a_busy_compressor_drops_frames_and_counts_them(tmp_path: Path) -> None:
    toml = make_station(tmp_path / "trees")
    station = open_station(toml)
    opts = options(tmp_path / "drops.rrd", image_queue=1)
    recorder = Recorder.attach(station, opts)
    pipeline = recorder.images
    assert pipeline is not None
    busy, release = threading.Event(), threading.Event()
    write = pipeline._write

    def slow_write(job: FrameJob) -> None:
        busy.set()
        assert release.wait(10)
        write(job)

    pipeline._write = slow_write  # type: ignore[method-assign]
    image = np.zeros((48, 64), np.uint8)
    try:
        station.tick()
        station.telemetry.publish("frame", camera="cam", image=image, overlays=[])
        assert busy.wait(10)  # the worker holds frame 1; frame 2 fills the queue; 3..10 are dropped
        for _ in range(9):
            station.telemetry.publish("frame", camera="cam", image=image, overlays=[])
        assert pipeline.dropped == {"cam": 8}
    finally:
        release.set()
        station.close()
        recorder.close()
    assert recorder.stats.frames_written == 2 and recorder.stats.frames_dropped == {"cam": 8}
    seg = read_segment(recorder.stats.segments[0])
    assert len(seg.rows("/cameras/cam/image", "EncodedImage:blob")) == 2
    assert [v for _, v in seg.rows("/cameras/cam/dropped", "Scalars:scalars")] == [[float(n)] for n in range(1, 9)]


def test_rerun_connect_streams_to_a_live_server(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """`--rerun-connect` against a real rerun gRPC server (the `rerun` command saving what it receives:
    a viewer without a window), on loopback."""
    make_station(tmp_path / "trees")
    monkeypatch.chdir(tmp_path)
    port = free_port()
    live = tmp_path / "live.rrd"
    server = subprocess.Popen([RERUN, "--bind", "127.0.0.1", "--port", str(port), "--save", str(live)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                              env={**os.environ, "RERUN_ANALYTICS": "false"},
                              start_new_session=True)   # its own group: `rerun` may be a wrapper of the binary
    try:
        deadline = time.monotonic() + 20
        while True:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
                if sock.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert time.monotonic() < deadline and server.poll() is None, "the rerun server did not start"
            time.sleep(0.05)
        capsys.readouterr()
        code = main(["run", "demo", "--sim", "--parts", "1", "--json", "--quiet", "--db", str(tmp_path / "p.sqlite"),
                     "--rerun-connect", f"rerun+http://127.0.0.1:{port}/proxy"])
        assert code == 0
        summary = json.loads(capsys.readouterr().out.splitlines()[-1])
        assert summary["recording"]["segments"] == []  # no file sink was asked for
    finally:
        os.killpg(server.pid, signal.SIGINT)  # the server finishes writing what it received, then exits
        with contextlib.suppress(subprocess.TimeoutExpired):
            server.wait(20)
        with contextlib.suppress(ProcessLookupError):   # whatever of the group is left (a wrapper's child)
            os.killpg(server.pid, signal.SIGKILL)
        with contextlib.suppress(subprocess.TimeoutExpired):
            server.wait(10)
    seg = read_segment(live)
    assert seg.application_id == "cell-demo"
    assert {"/tree/Main/active", "/io/robot/digital_in0", "/cell/robot/tcp", "/station"} <= seg.entities
    # The whole run arrived: the last snapshot is the one written at close, after the last tick.
    last = max(tick for tick, _ in seg.times("/tree/Main/snapshot"))
    assert last == summary["ticks"] + 1
    assert set(node_statuses(seg, "Main", last).values()) == {"IDLE"}  # Station.close halted the tree


def test_bad_telemetry_never_breaks_a_tick(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    toml = make_station(tmp_path / "trees")
    station = open_station(toml)
    recorder = Recorder.attach(station, options(tmp_path / "bad.rrd"))
    try:
        station.tick()
        # A zone message whose signals are not a table, a measurement without numbers, a frame without
        # an image: recorded as far as they make sense, and nothing raises into the publishing skill.
        station.telemetry.publish("zone", zone="z1", side="a", state="REQUEST", signals=["not", "a", "table"])
        station.telemetry.publish("measurement", part_id="P1", values={"width_mm": "wide"}, verdict="reject")
        station.telemetry.publish("frame", camera="cam", image=None)
        station.tick()
    finally:
        station.close()
        recorder.close()
    assert recorder.stats.errors == 1 and "telemetry zone" in caplog.text
    seg = read_segment(recorder.stats.segments[0])
    assert seg.rows("/zones/z1/a/state", "StateChange:state")[0][1] == ["REQUEST"]
    assert seg.rows("/parts/verdicts", "part_id")[0][1] == ["P1"]
    assert "/parts/measurements/width_mm" not in seg.entities


def test_a_tree_built_later_is_recorded_too(tmp_path: Path) -> None:
    """A PackML acting state's tree is built when first needed; the recorder picks it up."""
    toml = make_station(tmp_path / "trees")
    station = open_station(toml)
    recorder = Recorder.attach(station, options(tmp_path / "later.rrd"))
    try:
        for _ in range(3):
            station.tick()
            station.advance()
        other = station.build_tree("Cycle")
        for _ in range(5):
            station.tick(other)
            station.advance()
        live = {node.path: node.status.name for node in other.nodes}
        tick = station.tick_count
    finally:
        station.close()
        recorder.close()
    seg = read_segment(recorder.stats.segments[0])
    assert "/tree/Cycle/active" in seg.entities and "/tree/Main/active" in seg.entities
    names = {"INVALID": "IDLE"}
    assert node_statuses(seg, "Cycle", tick) == {p: names.get(s, s) for p, s in live.items()}
