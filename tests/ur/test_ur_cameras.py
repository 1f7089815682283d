"""Cameras: an image folder replayed in order; OpenCV capture on its background thread (a real
`cv2.VideoCapture` on a video file), an absent device reported as such, a silent one as no_frame."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from cell.clock import WallClock
from devices.base import DeviceFault, OpStatus
from devices.cameras import ImageFolderCamera, OpenCVCamera, build_image_folder, build_opencv
from devices.factory import BuildContext
from devices.interfaces import Camera, Frame
from devices.params import Params, TomlSource


def wait(status: OpStatus[Frame], timeout_s: float = 3.0) -> OpStatus[Frame]:
    deadline = time.monotonic() + timeout_s
    while not status.done and time.monotonic() < deadline:
        time.sleep(0.005)
    assert status.done, f"{status} did not finish"
    return status


def wait_for(condition: Callable[[], bool], timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()


@pytest.fixture
def frames_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, name in enumerate(["b.png", "a.png", "c.jpg"]):      # name order: a, b, c
        cv2.imwrite(str(folder / name), np.full((48, 64, 3), 40 * (i + 1), np.uint8))
    (folder / "notes.txt").write_text("not an image")
    return folder


def test_an_image_folder_replays_frames_in_name_order_and_loops(frames_dir: Path) -> None:
    camera = ImageFolderCamera("replay", frames_dir, WallClock())
    assert isinstance(camera, Camera)
    camera.connect(1.0)
    try:
        assert camera.resolution() == (64, 48)
        levels = []
        for _ in range(4):
            frame = wait(camera.grab()).result
            assert frame.camera == "replay"
            levels.append(int(frame.image[0, 0, 0]))
        assert levels[:3] == [80, 40, 120] and levels[3] == levels[0]     # a, b, c, then a again
    finally:
        camera.close()


def test_an_image_folder_without_loop_ends_with_no_frame(frames_dir: Path) -> None:
    camera = ImageFolderCamera("replay", frames_dir, WallClock(), loop=False, mono=True)
    camera.connect(1.0)
    try:
        statuses = [camera.grab() for _ in range(4)]
        assert all(wait(s).success for s in statuses[:3])
        assert statuses[0].result.image.ndim == 2
        assert statuses[3].error is not None and statuses[3].error.code == "no_frame"
        assert [s.result.seq for s in statuses[:3]] == [1, 2, 3]
    finally:
        camera.close()


def test_an_empty_or_missing_folder_fails_connect(tmp_path: Path) -> None:
    with pytest.raises(DeviceFault) as caught:
        ImageFolderCamera("replay", tmp_path, WallClock()).connect(1.0)
    assert caught.value.code == "no_frame" and caught.value.device == "replay"
    with pytest.raises(DeviceFault) as caught:
        ImageFolderCamera("replay", tmp_path / "nope", WallClock()).connect(1.0)
    assert caught.value.code == "absent"


def test_an_absent_camera_index_is_reported_as_absent() -> None:
    camera = OpenCVCamera("flange_camera", 57, WallClock(), timeout_s=0.5)
    with pytest.raises(DeviceFault) as caught:
        camera.connect(1.0)
    assert caught.value.code == "absent" and caught.value.device == "flange_camera"
    assert "index 57" in caught.value.reason
    status = camera.grab()
    assert status.done and status.error is not None and status.error.code == "not_connected"
    camera.close()


@pytest.fixture
def video(tmp_path: Path) -> Path:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (80, 60))
    for i in range(12):
        writer.write(np.full((60, 80, 3), 10 * i, np.uint8))
    writer.release()
    return path


def test_opencv_capture_grabs_on_its_thread_and_a_stream_that_ends_is_no_frame(video: Path) -> None:
    camera = OpenCVCamera("fixed_camera", str(video), WallClock(), timeout_s=0.3)
    camera.connect(2.0)
    try:
        assert camera.resolution() == (80, 60)
        started = time.monotonic()
        status = camera.grab()
        assert time.monotonic() - started < 0.05          # grab returns at once; the frame comes later
        first = wait(status).result
        second = wait(camera.grab()).result
        assert second.seq > first.seq and second.timestamp >= first.timestamp
        # 12 frames at 25 fps: the clip is over within half a second, then nothing more comes.
        assert wait_for(lambda: camera.fault() is not None, 3.0)
        fault = camera.fault()
        assert fault is not None and fault.code == "no_frame" and fault.device == "fixed_camera"
        late = wait(camera.grab())
        assert late.error is not None and late.error.code == "no_frame"
    finally:
        camera.close()


def test_a_grab_without_a_new_frame_in_time_fails_with_no_frame(tmp_path: Path) -> None:
    slow = tmp_path / "slow.avi"                     # 2 frames per second: slower than the grab timeout
    writer = cv2.VideoWriter(str(slow), cv2.VideoWriter_fourcc(*"MJPG"), 2.0, (80, 60))
    for i in range(6):
        writer.write(np.full((60, 80, 3), 30 * i, np.uint8))
    writer.release()
    camera = OpenCVCamera("fixed_camera", str(slow), WallClock(), timeout_s=0.15)
    camera.connect(2.0)
    try:
        wait(camera.grab(), 2.0)                     # in step with the camera's frames...
        status = wait(camera.grab(), 2.0)            # ...the next one is 0.5 s away
        assert status.error is not None and status.error.code == "no_frame"
        assert "fixed_camera" in str(status.error) and "0.15 s" in status.error.reason
        assert camera.fault() is None                # a slow frame is not a dead camera
    finally:
        camera.close()


def context(kind: str, table: str, tmp_path: Path) -> BuildContext:
    source = TomlSource.from_text(f"[devices.cam]\n{table}\n", path=tmp_path / "cell.toml")
    params = Params(dict(source.data["devices"]["cam"]), source=source, prefix=("devices", "cam"))
    return BuildContext(role="cam", kind=kind, params=params, clock=WallClock(), station_dir=tmp_path)


def test_camera_factories_read_typed_keys(tmp_path: Path, frames_dir: Path) -> None:
    camera = build_opencv(context("opencv", "index = 2\nwidth = 1920\nheight = 1080\nexposure = -6\ntimeout_s = 2",
                                  tmp_path))
    assert camera.source == 2 and camera.requested["width"] == 1920 and camera.timeout_s == 2.0
    relative = build_opencv(context("opencv", 'url = "clip.avi"', tmp_path))
    assert relative.source == str(tmp_path / "clip.avi")
    replay = build_image_folder(context("image_folder", 'path = "frames"\nloop = false', tmp_path))
    assert replay.folder == frames_dir and not replay.loop
    with pytest.raises(Exception, match="exactly one of 'index'"):
        build_opencv(context("opencv", 'index = 0\nurl = "rtsp://cam/1"', tmp_path))
    with pytest.raises(Exception, match=r"cell.toml:2: error: devices.cam.index: expected an integer"):
        build_opencv(context("opencv", 'index = "zero"', tmp_path))
