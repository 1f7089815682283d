"""Laser depth: spot finding on rendered frames, the physical model against the paper's line, each
failure with its reason, and the calibration file."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from algo.geometry import Pose
from algo.vision import laser
from devices.params import ConfigError
from worlds.pcb.render import MATERIAL_INDEX
from worlds.pcb.world import PcbWorld


def _pose_with_spot_on(world: PcbWorld, material: str, depth: float, seed: int) -> Pose:
    """A camera pose over the demo board with one spot wholly on `material`, the other on one material."""
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(world.texture.material == MATERIAL_INDEX[material])
    for _ in range(500):
        yaw = float(rng.uniform(-math.pi, math.pi))
        offsets = [s.point_mm[:2] for s in world.sim_spots(Pose(0.0, 0.0, depth, 0.0, 0.0, yaw))]  # type: ignore[union-attr]
        j = int(rng.integers(len(rows)))
        bx = (cols[j] + 0.5) / world.texture.px_per_mm
        by = world.features.height_mm - (rows[j] + 0.5) / world.texture.px_per_mm
        tx, ty = world.board_to_world(bx, by)
        off = offsets[int(rng.integers(2))]
        pose = Pose(tx - off[0], ty - off[1], depth, 0.0, 0.0, yaw)
        surfaces = world.sim_spot_surfaces(pose)
        if (all(max(s.values()) >= 0.999 and "table" not in s and "hole" not in s for s in surfaces)
                and any(s.get(material, 0.0) >= 0.999 for s in surfaces)):
            return pose
    raise AssertionError(f"no pose puts a spot on {material} at {depth} mm")


def test_calibration_fits_the_physical_model_far_better_than_a_line(calibration: laser.LaserCalibration) -> None:
    assert calibration.fit["max_mm"] < 0.1
    assert calibration.fit["line_rms_px"] < 0.2
    # Over 200-400 mm the separation is a hyperbola in depth: a straight line misses by many mm.
    assert calibration.fit["linear_max_mm"] > 5.0


@pytest.mark.parametrize("material", ["mask", "pad", "silkscreen"])
@pytest.mark.parametrize("depth", [205.0, 262.0, 318.0, 391.0])
def test_depth_on_each_surface_within_margin(shared_world: PcbWorld, calibration: laser.LaserCalibration,
                                             material: str, depth: float) -> None:
    pose = _pose_with_spot_on(shared_world, material, depth, seed=int(depth))
    reading = laser.measure_depth(shared_world.render(pose), calibration)
    truth = shared_world.camera_depth_mm(pose)
    assert abs(reading.depth_mm - truth) < 0.3, (material, depth, reading)
    spots = [s.pixel for s in shared_world.sim_spots(pose)]   # type: ignore[union-attr]
    for got, want in zip(reading.spots_px, spots):
        assert math.dist(got, want) < 0.5
    assert reading.separation_px == pytest.approx(math.dist(*reading.spots_px))


def test_linear_fit_is_worse_than_the_physical_model(panel_view: Callable[[float], np.ndarray],
                                                     calibration: laser.LaserCalibration) -> None:
    errors_phys, errors_lin = [], []
    for depth in (210.0, 290.0, 395.0):
        r = laser.measure_depth(panel_view(depth), calibration)
        errors_phys.append(abs(r.depth_mm - depth))
        errors_lin.append(abs(r.depth_linear_mm - depth))
    assert max(errors_phys) < 0.2
    assert max(errors_lin) > 10 * max(errors_phys)


def test_no_spot_when_the_lasers_are_off(new_world: Callable[..., PcbWorld],
                                         calibration: laser.LaserCalibration) -> None:
    world = new_world(7)
    world.set_exposure(0.5)
    world.set_lasers(False)
    x, y = world.nominal_component_xy("U2")
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(world.render(Pose(x, y, 280.0)), calibration)
    assert info.value.code == "no_spot"


def test_one_spot_when_a_beam_falls_off_the_board(shared_world: PcbWorld,
                                                  calibration: laser.LaserCalibration) -> None:
    # Camera over the board's left edge: one spot lands on the black fixture cloth.
    bx, by = shared_world.board_to_world(-8.0, shared_world.features.height_mm / 2)
    for yaw in np.linspace(-math.pi, math.pi, 24, endpoint=False):
        pose = Pose(bx, by, 240.0, 0.0, 0.0, float(yaw))
        names = [max(s, key=lambda k: s[k]) for s in shared_world.sim_spot_surfaces(pose)]
        if names.count("table") == 1 and all(max(s.values()) > 0.99 for s in shared_world.sim_spot_surfaces(pose)):
            break
    else:
        raise AssertionError("no yaw puts exactly one spot off the board")
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(shared_world.render(pose), calibration)
    assert info.value.code == "one_spot"
    assert "only one laser spot" in info.value.reason


def _paint_spot(image: np.ndarray, x: float, y: float, radius: float = 3.0) -> None:
    """A saturated red spot with a white core, drawn where no laser puts one."""
    cv2.circle(image, (round(x * 16), round(y * 16)), int(radius * 16 + 24), (40, 40, 255), -1,
               cv2.LINE_AA, shift=4)
    cv2.circle(image, (round(x * 16), round(y * 16)), int(radius * 16), (255, 255, 255), -1,
               cv2.LINE_AA, shift=4)


def _erase_spot(image: np.ndarray, background: np.ndarray, x: float, y: float, r: int = 12) -> None:
    xi, yi = round(x), round(y)
    image[yi - r:yi + r, xi - r:xi + r] = background[yi - r:yi + r, xi - r:xi + r]


def test_spots_off_their_lines_are_implausible(panel_view: Callable[[float], np.ndarray],
                                               calibration: laser.LaserCalibration,
                                               calibration_panel: PcbWorld) -> None:
    image = panel_view(300.0).copy()
    calibration_panel.set_lasers(False)
    try:
        dark = calibration_panel.render(calibration_panel.tool_pose())
    finally:
        calibration_panel.set_lasers(True)
    real = laser.measure_depth(image, calibration)
    # Move spot 1 far off its line: remove it and paint one 100 px away from both spots.
    (_, y0), (x1, y1) = real.spots_px
    _erase_spot(image, dark, x1, y1)
    away = 100.0 if y1 >= y0 else -100.0
    _paint_spot(image, x1, y1 + away)
    assert len(laser.find_spots(image)) == 2
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(image, calibration)
    assert info.value.code == "implausible"
    assert "not where the lasers can put them" in info.value.reason


def test_a_depth_outside_the_calibration_is_implausible(calibration_panel: PcbWorld,
                                                        calibration: laser.LaserCalibration) -> None:
    x, y = calibration_panel.board_to_world(80.0, 50.0)
    image = calibration_panel.render(Pose(x, y, 455.0, 0.0, 0.0, 0.3))
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(image, calibration)
    assert info.value.code == "implausible"
    assert "outside the calibrated 200-400 mm" in info.value.reason


def test_bad_images_are_refused(calibration: laser.LaserCalibration) -> None:
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(np.zeros((720, 1280), np.uint8), calibration)
    assert info.value.code == "bad_image"
    with pytest.raises(laser.LaserDepthError) as info:
        laser.measure_depth(np.zeros((480, 640, 3), np.uint8), calibration)
    assert info.value.code == "bad_image" and "640x480" in info.value.reason


def test_glare_and_a_red_part_in_plain_light_are_not_spots(panel_view: Callable[[float], np.ndarray],
                                                           calibration: laser.LaserCalibration) -> None:
    image = panel_view(300.0).copy()
    truth = laser.measure_depth(image, calibration)
    cv2.circle(image, (640, 200), 6, (255, 255, 255), -1)            # specular glare: white, no red rim
    cv2.rectangle(image, (600, 450), (612, 458), (50, 50, 200), -1)   # a red LED in diffuse light
    spots = laser.find_spots(image)
    assert len(spots) == 2
    reading = laser.measure_depth(image, calibration)
    assert reading.depth_mm == pytest.approx(truth.depth_mm, abs=1e-6)


def test_background_frame_is_subtracted(calibration_panel: PcbWorld, calibration: laser.LaserCalibration) -> None:
    x, y = calibration_panel.board_to_world(80.0, 50.0)
    pose = Pose(x, y, 333.0, 0.0, 0.0, 0.3)
    lit = calibration_panel.render(pose).copy()
    calibration_panel.set_lasers(False)
    try:
        dark = calibration_panel.render(pose)
    finally:
        calibration_panel.set_lasers(True)
    cv2.rectangle(lit, (600, 450), (612, 458), (60, 60, 255), -1)    # a red part that is in both frames
    cv2.rectangle(dark, (600, 450), (612, 458), (60, 60, 255), -1)
    reading = laser.measure_depth(lit, calibration, background=dark)
    assert reading.depth_mm == pytest.approx(333.0, abs=0.3)


def test_fit_recovers_known_lines_and_order_survives_the_beams_passing() -> None:
    a = np.array([[900.0, 340.0], [380.0, 380.0]])
    b = np.array([[-80000.0, 2000.0], [80000.0, -2000.0]])
    depths = [200.0, 240.0, 280.0, 300.0, 320.0, 360.0, 400.0]
    samples = []
    for i, d in enumerate(depths):
        p0, p1 = a[0] + b[0] / d, a[1] + b[1] / d
        # Hand them over in a scrambled order: the fit must follow each spot along depth.
        samples.append((d, tuple(p1), tuple(p0)) if i % 2 else (d, tuple(p0), tuple(p1)))
    cal = laser.fit_calibration(laser.order_spot_pairs(samples), image_size=(1280, 720))
    got_a, got_b = np.array(cal.a_px), np.array(cal.b_px_mm)
    # Spot 0 is the one on the left at the nearest depth.
    first = 0 if (a[0] + b[0] / 200)[0] < (a[1] + b[1] / 200)[0] else 1
    np.testing.assert_allclose(got_a, a[[first, 1 - first]], atol=1e-6)
    np.testing.assert_allclose(got_b, b[[first, 1 - first]], rtol=1e-9)
    for d in (210.0, 299.0, 395.0):
        pts = cal.expected_spots(d)
        assert cal.depth(pts[0], pts[1]) == pytest.approx(d, rel=1e-9)


def test_fit_needs_three_distinct_depths() -> None:
    with pytest.raises(ValueError, match="at least 3 depths"):
        laser.fit_calibration([(200.0, (0, 0), (1, 1)), (300.0, (0, 0), (2, 2))], image_size=(10, 10))
    with pytest.raises(ValueError, match="3 different depths"):
        laser.fit_calibration([(200.0, (0, 0), (1, 1))] * 3, image_size=(10, 10))


def test_calibrate_from_images_names_the_bad_image(calibration_images: list[np.ndarray]) -> None:
    blank = np.zeros_like(calibration_images[0])
    with pytest.raises(ValueError, match=r"blank.png: found 0 laser spot\(s\), expected 2"):
        laser.calibrate_from_images([*calibration_images[:3], blank], [200, 225, 250, 275],
                                    names=["a.png", "b.png", "c.png", "blank.png"])
    with pytest.raises(ValueError, match="one depth per image"):
        laser.calibrate_from_images(calibration_images[:3], [200, 225])


def test_calibration_file_round_trip(tmp_path: Path, calibration: laser.LaserCalibration) -> None:
    path = tmp_path / "laser.json"
    calibration.save(path)
    back = laser.load_calibration(path)
    assert back == calibration


def _write(tmp_path: Path, data: object) -> Path:
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(data, indent=2) if not isinstance(data, str) else data, encoding="utf-8")
    return path


@pytest.mark.parametrize(("change", "message"), [
    (lambda d: d.update(format="something"), "format: expected 'cell.laser_calibration'"),
    (lambda d: d.update(version=9), "version: expected 1"),
    (lambda d: d.pop("spots"), "spots: missing (required)"),
    (lambda d: d["spots"][1].update(b_px_mm=[1.0]), "spots[1].b_px_mm: expected 2 numbers"),
    (lambda d: d["spots"][0].update(a_px=["x", 1.0]), "spots[0].a_px[0]: expected a finite number"),
    (lambda d: d.update(depth_range_mm=[400, 200]), "depth_range_mm: expected 0 < near < far"),
    (lambda d: d["linear"].pop("slope_mm_per_px"), "linear.slope_mm_per_px: missing"),
    (lambda d: d["spots"][1].update(b_px_mm=d["spots"][0]["b_px_mm"]), "spots: the two spot lines are parallel"),
    (lambda d: d.update(plausibility={"line_tolerance_px": -1}), "plausibility.line_tolerance_px: expected a positive"),
])
def test_bad_calibration_files_name_the_key(tmp_path: Path, calibration: laser.LaserCalibration,
                                            change: Callable[[dict], object], message: str) -> None:
    data = calibration.to_json()
    change(data)
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        laser.load_calibration(path)
    assert str(info.value).startswith(f"{path}: error: {message}"), str(info.value)


def test_broken_json_names_the_line(tmp_path: Path) -> None:
    path = _write(tmp_path, '{\n  "format": "cell.laser_calibration",\n  "version": 1\n  "model": 2\n}\n')
    with pytest.raises(ConfigError, match=r"cal.json:4: error: not valid JSON"):
        laser.load_calibration(path)
    with pytest.raises(ConfigError, match="cannot read laser calibration"):
        laser.load_calibration(tmp_path / "none.json")
