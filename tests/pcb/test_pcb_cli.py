"""``cell vision laser-calibrate`` and ``cell vision laser-depth`` run as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _cell(*args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cell", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture(scope="module")
def images(tmp_path_factory: pytest.TempPathFactory, panel_view: Callable[[float], np.ndarray]) -> Path:
    folder = tmp_path_factory.mktemp("laser")
    for depth in (200, 250, 300, 350, 400, 287):
        cv2.imwrite(str(folder / f"d{depth}.png"), panel_view(float(depth)))
    cv2.imwrite(str(folder / "dark.png"), np.zeros((720, 1280, 3), np.uint8))
    (folder / "notes.txt").write_text("not an image", encoding="utf-8")
    return folder


@pytest.fixture(scope="module")
def cal_file(images: Path) -> tuple[Path, dict[str, float]]:
    cal = images / "cal.json"
    proc = _cell("vision", "laser-calibrate", "d200.png", "d250.png", "d300.png", "d350.png", "d400.png",
                 "--depths", "200", "250", "300", "350", "400", "-o", cal, "--json", cwd=images)
    assert proc.returncode == 0, proc.stderr
    return cal, json.loads(proc.stdout)


def test_calibrate_then_measure(images: Path, cal_file: tuple[Path, dict[str, float]]) -> None:
    cal, fit = cal_file
    assert fit["samples"] == 5 and fit["max_mm"] < 0.1 and fit["linear_max_mm"] > 5.0
    assert json.loads(cal.read_text())["format"] == "cell.laser_calibration"
    proc = _cell("vision", "laser-depth", "d287.png", "--calibration", cal, "--json", cwd=images)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["depth_mm"] == pytest.approx(287.0, abs=0.3)
    assert len(out["spots_px"]) == 2 and all(len(p) == 2 for p in out["spots_px"])
    assert out["separation_px"] == pytest.approx(float(np.hypot(*np.subtract(*out["spots_px"]))))


def test_calibrate_errors_exit_1_with_one_line(images: Path) -> None:
    proc = _cell("vision", "laser-calibrate", "d200.png", "d250.png", "--depths", "200", "-o", "x.json",
                 cwd=images)
    assert proc.returncode == 1
    assert proc.stderr.strip() == ("error: 2 image(s) but 1 depth(s): give one --depths value per image, "
                                   "in the same order")
    proc = _cell("vision", "laser-calibrate", "d200.png", "d250.png", "dark.png", "--depths", "200", "250",
                 "300", "-o", "x.json", cwd=images)
    assert proc.returncode == 1 and "dark.png: found 0 laser spot(s), expected 2" in proc.stderr
    assert not (images / "x.json").exists()


def test_laser_depth_failures_are_clean(images: Path, cal_file: tuple[Path, dict[str, float]]) -> None:
    cal, _ = cal_file
    proc = _cell("vision", "laser-depth", "dark.png", "--calibration", cal, "--json", cwd=images)
    assert proc.returncode == 1
    assert json.loads(proc.stdout)["error"].startswith("dark.png: no_spot: no laser spot in the image")
    assert proc.stderr.startswith("error: dark.png: no_spot:")
    (images / "broken.json").write_text('{"format": "cell.laser_calibration",\n "version": 1,,}\n')
    proc = _cell("vision", "laser-depth", "notes.txt", "--calibration", "broken.json", cwd=images)
    assert proc.returncode == 1 and proc.stderr.startswith("broken.json:2: error: not valid JSON")
    assert "Traceback" not in proc.stderr
    proc = _cell("vision", "laser-depth", "notes.txt", "--calibration", cal, cwd=images)
    assert proc.returncode == 1 and proc.stderr.strip() == (
        "error: notes.txt: cannot read it as an image (PNG, JPEG, BMP, TIFF)")
