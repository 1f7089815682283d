"""The PCB station on both image models (`[sim] image_model`, issue 19): the normal job's scenario
passes on the first model and on the second (worlds/imaging/camera_model/pcb_scene), which draws the
same board its own way; a bad model name is a one-line error naming the station file and line."""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest
from pcb_station_kit import ROOT, write_station

from algo.geometry import Pose
from algo.vision import laser, smd
from cell.cli.main import main
from cell.clock import SimClock
from cell.scenario.loader import load_scenario
from cell.scenario.runner import run_scenario
from worlds.pcb.demo import demo_board
from worlds.pcb.optics import CameraSpec
from worlds.pcb.world import PcbWorld, PcbWorldConfig

SCENARIOS = ROOT / "tests" / "scenarios" / "pcb"


@pytest.mark.parametrize(("scenario", "model"), [("normal_job", "own"), ("normal_job_independent", "independent")])
def test_the_normal_job_passes_on_either_image_model(scenario: str, model: str) -> None:
    result = run_scenario(load_scenario(SCENARIOS / f"{scenario}.scenario.toml"))
    assert result.passed, result.log[-20:]
    assert result.summary["image_model"] == model
    assert result.summary["components_removed"] == 2


def test_a_bad_image_model_is_a_one_line_error_at_its_line(tmp_path: Path) -> None:
    toml = write_station(tmp_path, replace={'image_model = "own"': 'image_model = "photoreal"'})
    line = next(i for i, text in enumerate(toml.read_text(encoding="utf-8").splitlines(), 1) if "photoreal" in text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["run", str(toml), "--sim", "--json", "--quiet", "--db", str(tmp_path / "parts.sqlite")])
    text = err.getvalue()
    assert code != 0
    assert f"{toml.name}:{line}" in text and "image_model" in text and "'independent'" in text
    assert "Traceback" not in text


def _world(model: str) -> PcbWorld:
    config = PcbWorldConfig(image_model=model, camera=CameraSpec(offset_mm=(0.0, -40.0, 140.0)), laser_mount_seed=1,
                            board_z_mm=20.0)
    return PcbWorld(demo_board(), config, rng=np.random.default_rng(4), clock=SimClock())


def test_the_second_model_draws_the_same_world_otherwise() -> None:
    own, other = _world("own"), _world("independent")
    # The same world: placement, parts, lasers; only the image differs.
    assert own.board_pose == other.board_pose and own.laser_rays[0][0].tolist() == other.laser_rays[0][0].tolist()
    cal = laser.load_calibration(ROOT / "trees" / "pcb_repair" / "laser.json")
    x, y = own.sim_component_xy("U2")
    pose = Pose(x, y + 40.0, 20.0 + 280.0 - 140.0, 0.0, 0.0, 0.2)
    a, b = own.render(pose), other.render(pose)
    assert float(np.mean(np.abs(a.astype(np.int16) - b.astype(np.int16)))) > 3.0
    f = own.config.camera.focal_px / own.camera_depth_mm(pose)
    uv = own.config.camera.project(pose, np.array([[x, y, 20.0]]))[0]
    for image in (a, b):
        body = smd.locate_smd_body(image, (float(uv[0]), float(uv[1])), (4.9 * f, 3.9 * f), 10 * f)
        assert math.hypot(body.x - uv[0], body.y - uv[1]) < 1.0
        reading = laser.measure_depth(image, cal)
        assert abs(reading.depth_mm - own.camera_depth_mm(pose)) < 0.5


def test_a_lifted_part_leaves_its_pads_on_the_second_model() -> None:
    world = _world("independent")
    assert world.independent is not None
    x, y = world.sim_component_xy("U2")
    pose = Pose(x, y + 40.0, 20.0 + 280.0 - 140.0, 0.0, 0.0, 0.0)
    world.set_lasers(False)
    f = world.config.camera.focal_px / world.camera_depth_mm(pose)
    uv = world.config.camera.project(pose, np.array([[x, y, 20.0]]))[0]
    expected = (float(uv[0]), float(uv[1]))
    smd.locate_smd_body(world.render(pose), expected, (4.9 * f, 3.9 * f), 1.5 * f)
    world.independent.remove_component("U2")
    with pytest.raises(smd.SmdNotFound):
        smd.locate_smd_body(world.render(pose), expected, (4.9 * f, 3.9 * f), 1.5 * f)
