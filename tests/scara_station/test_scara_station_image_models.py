"""The SCARA cell on both image models (`[sim] image_model`, issue 19): the pick and place passes on the
first model (worlds/scara/camera.py) and on the second (worlds/imaging/camera_model/table_scene.py), which
draws the same table its own way; a bad model name is a one-line error naming the station file and line."""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest
from scara_station_kit import TREES, station_copy, world_of

from algo.vision.circles import find_circles
from cell.cli.main import main
from cell.scenario.loader import load_scenario
from cell.scenario.runner import run_scenario
from skills.station_camera import StationCamera

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios" / "scara"


@pytest.mark.parametrize(("scenario", "model"), [("normal_cycle", "own"), ("normal_cycle_independent", "independent")])
def test_the_pick_and_place_passes_on_either_image_model(scenario: str, model: str) -> None:
    result = run_scenario(load_scenario(SCENARIOS / f"{scenario}.scenario.toml"))
    assert result.passed, result.log[-20:]
    assert result.summary["image_model"] == model
    assert result.summary["in_hole"] == 2


def test_a_bad_image_model_is_a_one_line_error_at_its_line(tmp_path: Path) -> None:
    toml = station_copy(tmp_path, replace={'^image_model = "own"': 'image_model = "photoreal"'})
    line = next(i for i, text in enumerate(toml.read_text(encoding="utf-8").splitlines(), 1) if "photoreal" in text)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = main(["run", str(toml), "--sim", "--json", "--quiet", "--db", str(tmp_path / "parts.sqlite")])
    text = err.getvalue()
    assert code != 0
    assert f"{toml.name}:{line}" in text and "image_model" in text and "'independent'" in text
    assert "Traceback" not in text
    assert len(text.strip().splitlines()) == 1


def test_the_second_model_draws_the_same_table_otherwise_and_the_hole_is_found_on_both() -> None:
    camera = StationCamera.from_files(TREES / "scara_pick_place" / "plane.json",
                                      TREES / "scara_pick_place" / "camera.json")
    own, other = world_of(seed=3), world_of(seed=3, image_model="independent")
    assert own.independent is None and other.independent is not None
    # The same world: the same plate and cylinders; only the image differs.
    assert (own.plate.x, own.plate.hole) == (other.plate.x, other.plate.hole)
    assert [(c.x, c.y) for c in own.standing()] == [(c.x, c.y) for c in other.standing()]
    a, b = own.frame(), other.frame()
    assert a.shape == b.shape and a.dtype == b.dtype == np.uint8
    assert float(np.mean(np.abs(a.astype(np.int16) - b.astype(np.int16)))) > 3.0
    hole = own.plate.hole
    assert hole is not None
    for image in (a, b):
        search = find_circles(camera.undistort(image), camera.to_robot, diameter_mm=22.0, tolerance_mm=1.0,
                              polarity="dark")
        assert len(search.found) == 1, search.rejected
        # Far inside the 1 mm clearance the placement needs; the model's own figure is in the report.
        assert math.hypot(search.found[0].x_mm - hole[0], search.found[0].y_mm - hole[1]) < 0.1


def test_the_second_model_is_the_same_frame_for_the_same_seed() -> None:
    a, b = world_of(seed=9, image_model="independent"), world_of(seed=9, image_model="independent")
    c = world_of(seed=10, image_model="independent")
    assert np.array_equal(a.frame(), b.frame())
    assert not np.array_equal(a.frame(), c.frame())
