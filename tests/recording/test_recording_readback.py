"""A recorded simulated run, read back for real: `rerun rrd verify` and the SDK's chunk reader.

The starter station runs on its simulated cell with the recorder attached; a synthetic camera built
here publishes frames with overlays and measurements on the telemetry bus, as the QC station's
skills do. What the station really was at chosen ticks is captured live and compared with what the
recording says about those ticks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from recording_kit import make_station, run_recorded, statuses, verify

from algo.geometry import Pose
from cell.recording import Recorder
from cell.recording.readback import Segment, node_statuses, read_segment
from cell.station.runtime import Station

TICKS = 700
CHOSEN = (1, 137, 250, 402, 611)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    tmp = tmp_path_factory.mktemp("rec")
    toml = make_station(tmp / "trees")
    live: dict[int, dict[str, Any]] = {}

    def capture(station: Station, recorder: Recorder) -> None:
        tick = station.tick_count
        if tick == 5:
            recorder.record_state("Execute", 6, "Start")
            station.alarms.raise_alarm("gripper", "vacuum lost", code="vacuum", alarm_class="hold")
            assert station.tree is not None
            station.tree.blackboard.set("counter", 41)
        if tick in CHOSEN:
            robot = station.devices["robot"]
            live[tick] = {"nodes": statuses(station), "in0": robot.read("digital_in0"),  # type: ignore[attr-defined]
                          "tcp": robot.tcp_pose(), "time": station.clock.now()}  # type: ignore[attr-defined]

    recorder, _ = run_recorded(toml, tmp / "run.rrd", TICKS, camera=True, at=capture, image_scale=0.5,
                               recording_id="readback-test", flush_s=1.0, snapshot_s=3.0)
    [path] = [Path(p) for p in recorder.stats.segments]
    return {"path": path, "segment": read_segment(path), "live": live, "recorder": recorder}


def test_rerun_verifies_the_file(recorded: dict[str, Any]) -> None:
    proc = verify(recorded["path"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "verified without error" in proc.stdout + proc.stderr


def test_entities_and_timelines(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    assert seg.recording_id == "readback-test" and seg.application_id == "cell-demo"
    assert {"tick", "station_time"} <= seg.timelines
    expected = {"/station", "/tree/Main", "/tree/Main/active", "/tree/Main/snapshot", "/tree/Main/shift",
                "/tree/Main/shift/go\\ to\\ ready", "/log/tree", "/log/alarms", "/log/events", "/log/blackboard",
                "/io/robot/digital_in0", "/io/robot/tool_out0", "/cell", "/cell/robot", "/cell/robot/tcp",
                "/cell/robot/poses/pick", "/cell/robot/workspace", "/robot/robot/joints", "/robot/robot/state",
                "/packml/state", "/packml/state_number", "/cameras/fixed_cam/image",
                "/cell/robot/target", "/robot/robot/target_joints",
                "/cameras/fixed_cam/overlays/contours", "/cameras/fixed_cam/overlays/circles",
                "/cameras/fixed_cam/overlays/arrows", "/cameras/fixed_cam/overlays/points",
                "/cameras/fixed_cam/overlays/labels", "/parts/measurements/width_mm", "/parts/verdicts"}
    assert expected <= seg.entities, sorted(expected - seg.entities)
    # Every temporal chunk carries both timelines.
    for entity, chunks in seg.chunks.items():
        for chunk in chunks:
            if not chunk.is_static and entity != "/__properties":
                assert set(chunk.timeline_names) == {"tick", "station_time"}, entity


def test_node_statuses_of_chosen_ticks(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    # Periodic snapshots (every 3 s here, when something changed) as well as the one at the start.
    snapshots = [tick for tick, _ in seg.times("/tree/Main/snapshot")]
    assert snapshots[0] == 0 and len(snapshots) >= 3
    for tick, live in recorded["live"].items():
        assert node_statuses(seg, "Main", tick) == live["nodes"], f"tick {tick}"
        # The viewer's way (latest-at per node entity) says the same.
        entities = seg.rows("/tree/Main/snapshot", "node_entities")[0][1]
        paths = seg.rows("/tree/Main/snapshot", "paths")[0][1]
        latest = {p: seg.latest(e, "StateChange:state", tick)[0] for p, e in zip(paths, entities)}
        assert latest == live["nodes"], f"tick {tick}"


def test_signals_pose_and_clock_at_chosen_ticks(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    for tick, live in recorded["live"].items():
        assert seg.latest("/io/robot/digital_in0", "Scalars:scalars", tick) == [1.0 if live["in0"] else 0.0]
        translation = seg.latest("/cell/robot/tcp", "Transform3D:translation", tick)
        assert translation[0] == pytest.approx([live["tcp"].x / 1000, live["tcp"].y / 1000, live["tcp"].z / 1000],
                                            abs=1e-6)
    # The station clock of a row is the clock at that tick (simulated: tick - 1 steps of 20 ms).
    times = dict(seg.times("/log/tree"))
    for tick, when in times.items():
        assert when == pytest.approx((tick - 1) * 0.02, abs=1e-9)


def test_commanded_targets_are_the_station_poses(recorded: dict[str, Any]) -> None:
    from cell.station.config import load_station_config

    seg: Segment = recorded["segment"]
    config = load_station_config(recorded["path"].parent / "trees" / "demo.toml")
    poses = config.params.table("poses")
    pick = Pose.parse(poses.raw("pick"))
    # Pick goes above the part (approach_mm) and then down to it: both targets were commanded.
    targets = [tuple(round(v * 1000, 3) for v in value[0])
               for _, value in seg.rows("/cell/robot/target", "Transform3D:translation")]
    assert (pick.x, pick.y, pick.z) in targets, targets
    assert any(t[:2] == (pick.x, pick.y) and t[2] > pick.z for t in targets), targets
    home = seg.rows("/robot/robot/target_joints", "Scalars:scalars")
    assert home and len(home[0][1]) == 6


def test_the_tree_is_logged_compactly(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    node_rows = sum(len(seg.rows(e, "StateChange:state")) for e in seg.entities
                    if e.startswith("/tree/Main/shift"))
    nodes = len(seg.rows("/tree/Main/snapshot", "paths")[0][1])
    # Changes only: far fewer rows than one per node per tick.
    assert nodes <= node_rows < TICKS * nodes / 10
    transitions = [text[0] for _, text in seg.rows("/log/tree", "TextLog:text")]
    assert any("pick the part: IDLE -> RUNNING" in t for t in transitions)


def test_events_alarms_packml_blackboard(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    # Raised after tick 5 (between ticks, as the daemon's commands come): recorded at tick 6.
    assert seg.rows("/packml/state", "StateChange:state") == [(6, ["Execute"])]
    assert seg.rows("/packml/state_number", "Scalars:scalars") == [(6, [6.0])]
    alarms = seg.rows("/log/alarms", "TextLog:text")
    assert alarms and "vacuum lost" in alarms[0][1][0] and alarms[0][0] == 6
    assert seg.rows("/log/alarms", "TextLog:level")[0][1] == ["ERROR"]
    board = [text[0] for _, text in seg.rows("/log/blackboard", "TextLog:text")]
    assert "counter = 41" in board


def test_measurements_are_tagged_with_the_part(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    widths = seg.rows("/parts/measurements/width_mm", "Scalars:scalars")
    ids = seg.rows("/parts/measurements/width_mm", "part_id")
    assert len(widths) == len(ids) == TICKS // 25
    for (tick_w, width), (tick_i, part) in zip(widths, ids):
        n = int(part[0][1:])
        assert tick_w == tick_i == 25 * n and width == [pytest.approx(120.0 + 0.01 * n)]
    assert seg.rows("/parts/verdicts", "part_id")[0][1] == ["P0001"]


def test_frames_are_jpeg_with_overlays_in_their_pixels(recorded: dict[str, Any]) -> None:
    seg: Segment = recorded["segment"]
    recorder: Recorder = recorded["recorder"]
    published = recorder.camera.published  # type: ignore[attr-defined]
    images = seg.rows("/cameras/fixed_cam/image", "EncodedImage:blob")
    dropped = recorder.stats.frames_dropped.get("fixed_cam", 0)
    assert len(images) + dropped == len(published) and recorder.stats.frames_written == len(images)
    assert seg.rows("/cameras/fixed_cam/image", "EncodedImage:media_type")[0][1] == ["image/jpeg"]
    tick, blob = images[-1]
    decoded = cv2.imdecode(np.frombuffer(bytes(blob[0]), np.uint8), cv2.IMREAD_UNCHANGED)
    assert decoded.shape == (120, 160)  # 320 x 240 at image_scale 0.5
    overlays = dict(published)[tick]
    centre = overlays[1].center
    circles = seg.latest("/cameras/fixed_cam/overlays/circles", "Ellipses2D:centers", tick)
    assert circles == [pytest.approx([centre[0] * 0.5, centre[1] * 0.5])]
    # The plate is bright where the (scaled) outline says it is, and the hole dark at the circle.
    strip = np.array(seg.latest("/cameras/fixed_cam/overlays/contours", "LineStrips2D:strips", tick)[0])
    inside = strip[:4].mean(axis=0) + np.array([0.0, -15.0])
    assert decoded[int(inside[1]), int(inside[0])] > 180
    assert decoded[int(circles[0][1]), int(circles[0][0])] < 80
