"""`cell calibrate ...` as a user runs it: files written on success, a clear error and no file on bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from calib_kit import BOARD

from algo.calibration.files import load_camera, load_homography, load_rigid, load_stereo
from algo.calibration.undistort import Undistorter
from worlds.imaging.calibration_boards import RenderedView


def cell(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "cell", *args], capture_output=True, text=True, timeout=300,
                          cwd=cwd)


@pytest.fixture(scope="module")
def camera_file(image_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "camera.json"
    proc = cell("calibrate", "camera", str(image_dir), "--board", "9x6", "--square-mm", "15", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "wrote" in proc.stdout and "no board" in proc.stdout and "rejected" in proc.stdout
    return out


def test_camera_writes_the_file_and_prints_residuals(camera_file: Path, calib_views: list[RenderedView]) -> None:
    cal = load_camera(camera_file)
    assert len(cal.views) == len(calib_views)
    assert cal.rms_px < 0.05
    assert cal.camera_matrix[0, 0] == pytest.approx(600.0, rel=5e-4)


def test_camera_json_output(image_dir: Path, tmp_path: Path) -> None:
    images = sorted(image_dir.iterdir())[:5]
    out = tmp_path / "cam.json"
    proc = cell("calibrate", "camera", *map(str, images), "--board", "9x6", "--square-mm", "15", "-o", str(out),
                "--json", "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["file"] == str(out) and len(data["views"]) == 5
    assert np.array(data["camera_matrix"]).shape == (3, 3)
    assert out.is_file()


def test_board_in_no_image_is_an_error_and_writes_nothing(calib_views: list[RenderedView], tmp_path: Path) -> None:
    empty = next(v for v in calib_views if not v.has_board)
    paths = []
    for i in range(2):
        p = tmp_path / f"empty{i}.png"
        cv2.imwrite(str(p), empty.image)
        paths.append(str(p))
    out = tmp_path / "cam.json"
    proc = cell("calibrate", "camera", *paths, "--board", "9x6", "--square-mm", "15", "-o", str(out))
    assert proc.returncode == 1
    assert "error: board (9x6 inner corners, 15 mm squares) not found in any of the 2 images" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    proc = cell("calibrate", "camera", *paths, "--board", "9x6", "--square-mm", "15", "-o", str(out), "--json")
    assert proc.returncode == 1 and "not found in any" in json.loads(proc.stdout)["error"]
    assert not out.exists()


@pytest.mark.parametrize(("args", "message"), [
    (["--board", "9x9", "--square-mm", "15"], "different numbers of inner corners"),
    (["--board", "nine", "--square-mm", "15"], "expected COLSxROWS"),
    (["--board", "9x6", "--square-mm", "-3"], "square size must be a positive number"),
    (["--board", "9x6", "--square-mm", "15", "--model", "fisheye"], "distortion model 'fisheye'"),
])
def test_bad_camera_options(image_dir: Path, tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "cam.json"
    proc = cell("calibrate", "camera", str(image_dir), *args, "-o", str(out))
    assert proc.returncode == 1 and message in proc.stderr, proc.stderr
    assert not out.exists()


def test_unreadable_image_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "shot.png"
    bad.write_text("not an image")
    proc = cell("calibrate", "camera", str(bad), "--board", "9x6", "--square-mm", "15", "-o", str(tmp_path / "c.json"))
    assert proc.returncode == 1 and f"{bad}: cannot read it as an image" in proc.stderr
    proc = cell("calibrate", "camera", str(tmp_path / "nope.png"), "--board", "9x6", "--square-mm", "15",
                "-o", str(tmp_path / "c.json"))
    assert proc.returncode == 1 and "no such image file or folder" in proc.stderr
    assert not (tmp_path / "c.json").exists()


def _plane_csv(path: Path, rows: list[str]) -> Path:
    path.write_text("\n".join(rows) + "\n")
    return path


def _plane_rows(camera: Path | None = None) -> list[str]:
    """Marks on a 4 x 3 grid; with `camera`, their raw image positions carry that camera's distortion."""
    h = np.array([[0.2, 0.01, -60.0], [-0.005, 0.21, -45.0], [1e-6, 2e-6, 1.0]])
    ideal = np.array([(u, v) for u in (60.0, 240.0, 400.0, 580.0) for v in (50.0, 240.0, 430.0)])
    raw = Undistorter.from_file(camera).distort_points(ideal) if camera else ideal
    rows = ["# marks touched with the TCP", "u,v,x,y"]
    for (u, v), (ru, rv) in zip(ideal, raw):
        x, y, w = h @ [u, v, 1.0]
        rows.append(f"{ru:.4f},{rv:.4f},{x / w:.4f},{y / w:.4f}")
    return rows


def test_homography_from_csv(camera_file: Path, tmp_path: Path) -> None:
    csv = _plane_csv(tmp_path / "plane.csv", _plane_rows(camera_file))
    out = tmp_path / "plane.json"
    proc = cell("calibrate", "homography", str(csv), "-o", str(out), "--camera", str(camera_file), "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["points"] == 12 and data["inliers"] == 12
    assert data["rms_mm"] < 0.01
    cal, cam = load_homography(out)
    assert cal.undistorted and cam is not None
    assert (out.parent / cam).resolve() == camera_file.resolve()     # relative to the homography file
    # Without the camera file the lens distortion stays in the points and the fit is visibly worse;
    # the text form lists each line's residual.
    raw_out = tmp_path / "raw.json"
    proc = cell("calibrate", "homography", str(csv), "-o", str(raw_out), "--image-size", "640x480",
                "--ransac-mm", "50")
    assert proc.returncode == 0, proc.stderr
    assert f"{csv}:3" in proc.stdout and "RMS" in proc.stdout
    raw, _ = load_homography(raw_out)
    assert not raw.undistorted and raw.rms_mm > 10 * cal.rms_mm


@pytest.mark.parametrize(("edit", "message"), [
    (lambda r: [*r[:4], "100,200,5", *r[4:]], "expected 4 values (u, v, x, y), got 3"),
    (lambda r: [*r[:4], "100,200,5,nan", *r[4:]], "y: 'nan' is not a finite number"),
    (lambda r: [*r[:4], "100,2oo,5,6", *r[4:]], "v: '2oo' is not a number"),
    (lambda r: r[:5], "3 point pairs; need at least 4"),
    (lambda r: r[:2], "no point pairs in the file, only a header"),
])
def test_bad_point_files(tmp_path: Path, edit: object, message: str) -> None:
    csv = _plane_csv(tmp_path / "plane.csv", edit(_plane_rows()))  # type: ignore[operator]
    out = tmp_path / "plane.json"
    proc = cell("calibrate", "homography", str(csv), "-o", str(out))
    assert proc.returncode == 1 and message in proc.stderr, proc.stderr
    if "values" in message or "number" in message:
        assert f"{csv}:5: error:" in proc.stderr          # the file and the line of the bad row
    assert not out.exists()


def test_rigid_from_csv(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    r = cv2.Rodrigues(np.array([0.1, -0.2, 2.0]))[0]
    src = rng.uniform([-100, -80, 250], [100, 80, 450], size=(8, 3))
    dst = src @ r.T + [350.0, -120.0, 40.0]
    csv = tmp_path / "pairs.csv"
    csv.write_text("x_from,y_from,z_from,x_to,y_to,z_to\n"
                   + "\n".join(",".join(f"{v:.5f}" for v in (*a, *b)) for a, b in zip(src, dst)) + "\n")
    out = tmp_path / "rigid.json"
    proc = cell("calibrate", "rigid", str(csv), "--from", "stereo", "--to", "robot", "-o", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["rms_mm"] < 1e-3
    fit = load_rigid(out)
    assert np.allclose(fit.rotation, r, atol=1e-6) and fit.from_frame == "stereo"


def test_stereo_from_image_pairs(stereo_pairs: list[tuple[RenderedView, RenderedView]], tmp_path: Path) -> None:
    left, right = [], []
    for i, (a, b) in enumerate(stereo_pairs[:7]):
        for side, view, names in (("left", a, left), ("right", b, right)):
            p = tmp_path / f"{side}{i}.png"
            cv2.imwrite(str(p), view.image)
            names.append(str(p))
    out = tmp_path / "rig.json"
    proc = cell("calibrate", "stereo", *left[:3], "--right", *right[:2], "--board", "9x6", "--square-mm", "15",
                "-o", str(out))
    assert proc.returncode == 1 and "3 left images and 2 right images" in proc.stderr
    assert not out.exists()
    proc = cell("calibrate", "stereo", *left, "--right", *right, "--board", "9x6", "--square-mm", "15",
                "-o", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["baseline_mm"] == pytest.approx(60.0, abs=0.5)
    assert load_stereo(out).baseline_mm == pytest.approx(60.0, abs=0.5)


def test_report_renders_the_map(camera_file: Path, tmp_path: Path) -> None:
    png = tmp_path / "map.png"
    proc = cell("calibrate", "report", str(camera_file), "-o", str(png), "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["kind"] == "camera" and data["maps"][0]["units"] == "px"
    assert data["maps"][0]["samples"] > 10 * BOARD.cols * BOARD.rows
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] == 960
    bad = tmp_path / "bad.json"
    bad.write_text('{"kind": "camera", "format": 1}')
    proc = cell("calibrate", "report", str(bad), "-o", str(tmp_path / "bad.png"))
    assert proc.returncode == 1 and "camera_matrix: missing" in proc.stderr
    assert not (tmp_path / "bad.png").exists()


def test_laser_alias_checks_its_input(tmp_path: Path) -> None:
    out = tmp_path / "laser.json"
    proc = cell("calibrate", "laser", "a.png", "b.png", "--depths", "200", "-o", str(out))
    assert proc.returncode == 1 and "2 image(s) but 1 depth(s)" in proc.stderr
    assert not out.exists()
