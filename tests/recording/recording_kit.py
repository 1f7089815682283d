"""Shared pieces of the recording tests: a starter station on disk, a synthetic camera on the
telemetry bus, running a station with the recorder, and the real `rerun` command line."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from cell.recording import Recorder, RecordingOptions, SinkOptions
from cell.station.runtime import Station, StationOptions
from cell.telemetry import Overlay
from cell.tree.status import status_name

RERUN = str(Path(sys.executable).with_name("rerun"))


def make_station(directory: Path, name: str = "demo", extra_toml: str = "") -> Path:
    """`cell new NAME` into `directory` (the starter station on the basic simulated cell)."""
    from cell.cli.main import main

    assert main(["new", name, "--dir", str(directory)]) == 0
    toml = directory / f"{name}.toml"
    if extra_toml:
        toml.write_text(toml.read_text(encoding="utf-8") + "\n" + extra_toml, encoding="utf-8")
    return toml


def open_station(toml: Path, seed: int = 1) -> Station:
    station = Station.open(toml, options=StationOptions(sim=True, seed=seed))
    station.connect()
    return station


def options(path: Path, **kw: Any) -> RecordingOptions:
    from cell.station.config import load_station_config

    table = load_station_config(kw.pop("toml")).table("recording") if "toml" in kw else None
    sinks = SinkOptions(record=path)
    if table is not None:
        return RecordingOptions.from_table(table, sinks, **kw)
    opts = RecordingOptions(sinks=sinks, recording_id=kw.pop("recording_id", None))
    for key, value in kw.items():
        setattr(opts, key, value)
    return opts


def statuses(station: Station) -> dict[str, str]:
    assert station.tree is not None
    return {node.path: status_name(node.status) for node in station.tree.nodes}


class SyntheticCamera:
    """A camera built for the test: every `every` ticks it renders a bright plate with a hole on a
    dark background, at a place that moves with the tick, and publishes it on the telemetry bus
    with overlays as a measuring skill would (outline, hole circle, axis, centroid, dimension).
    It publishes inside the tick, as a skill does (it runs when the station steps its world)."""

    def __init__(self, station: Station, role: str = "fixed_cam", every: int = 25,
                 size: tuple[int, int] = (320, 240)) -> None:
        self.station = station
        self.role = role
        self.every = every
        self.size = size
        self.published: list[tuple[int, list[Overlay]]] = []
        step = station.step_world

        def step_and_grab() -> None:
            step()
            self._grab(station, station.tick_count + 1)

        station.step_world = step_and_grab  # type: ignore[method-assign]

    def _grab(self, station: Station, tick: int) -> None:
        if tick % self.every:
            return
        width, height = self.size
        image = np.full((height, width), 20, np.uint8)
        x0 = 40 + (tick // self.every) % 50
        corners = np.array([[x0, 60], [x0 + 120, 60], [x0 + 120, 140], [x0, 140]], float)
        cv2.fillConvexPoly(image, corners.astype(np.int32), 230)
        centre = (x0 + 60.0, 100.0)
        cv2.circle(image, (int(centre[0]), int(centre[1])), 15, 20, -1)
        overlays = [Overlay("contour", points=corners.tolist(), label="plate"),
                    Overlay("circle", center=centre, radius=15.0, label="d=30.0"),
                    Overlay("arrow", points=[list(centre), [centre[0] + 50, centre[1]]], colour=(255, 0, 0)),
                    Overlay("point", center=centre, label="centroid"),
                    Overlay("text", center=(x0, 50.0), label="120.0 x 80.0 mm")]
        self.published.append((tick, overlays))
        station.telemetry.publish("frame", camera=self.role, image=image, timestamp=station.clock.now(),
                                  seq=len(self.published), overlays=overlays)
        station.telemetry.publish("measurement", part_id=f"P{len(self.published):04d}", part="plate",
                                  values={"width_mm": 120.0 + 0.01 * len(self.published), "height_mm": 80.0},
                                  verdict="accept", reasons=[])


def run_recorded(toml: Path, out: Path, ticks: int, *, seed: int = 1, camera: bool = False,
                 at: Callable[[Station, Recorder], None] | None = None, **opts: Any) -> tuple[Recorder, Station]:
    """Run the station `ticks` ticks with a recorder writing to `out`; `at(station, recorder)` after
    every tick (after the recorder saw it). Returns the closed recorder and station."""
    station = open_station(toml, seed)
    cam = SyntheticCamera(station) if camera else None
    recorder = Recorder.attach(station, options(out, **opts))
    try:
        for _ in range(ticks):
            station.tick()
            if at is not None:
                at(station, recorder)
            station.advance()
    finally:
        station.close()
        recorder.close()
    recorder.camera = cam  # type: ignore[attr-defined]
    return recorder, station


def rerun_cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "RERUN_ANALYTICS": "false"}
    return subprocess.run([RERUN, *args], capture_output=True, text=True, timeout=timeout, env=env)


def verify(path: Path, *, footers: bool = True) -> subprocess.CompletedProcess[str]:
    return rerun_cli("rrd", "verify", f"--check-footers={'true' if footers else 'false'}", str(path))
