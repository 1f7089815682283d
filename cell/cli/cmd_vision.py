"""``cell vision measure`` and ``cell vision locate``: the part vision run on saved images.

For commissioning a station (does the camera see the parts the way the catalog says?) and for
tests. Both take the image, the part catalog and the plane: a scale in mm per pixel, or the
station's homography file (positions in the robot base frame); ``--json``
prints the result as one JSON object, ``--overlay OUT.png`` saves a picture of what was found.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from cell.cli.main import CommandSet
from cell.errors import CellError

GROUP_HELP = "camera commissioning: run the part vision or the laser tools on saved images"


def register(cli: CommandSet) -> None:
    cli.group("vision", GROUP_HELP)
    for name, help_text, handler in (
        ("measure", "measure the part in an image (over a backlight) and judge it against the catalog",
         _measure),
        ("locate", "find every part in an image (flange camera): catalog part, position, angle", _locate),
    ):
        p = cli.command(name, help_text, handler, group="vision")
        p.add_argument("image", metavar="IMAGE", help="image file (PNG, BMP, TIFF, JPEG; mono or colour)")
        p.add_argument("--catalog", required=True, metavar="C.toml", help="part catalog (TOML)")
        plane = p.add_mutually_exclusive_group(required=True)
        plane.add_argument("--scale", metavar="MM_PER_PX",
                           help="plane scale in mm per pixel (positions are mm from the image's top-left corner)")
        plane.add_argument("--homography", metavar="PLANE.json",
                           help="image-to-robot plane map from `cell calibrate homography` (positions are mm in "
                                "the robot base frame; the image is undistorted first when the file says so)")
        p.add_argument("--json", action="store_true", help="print the result as JSON")
        p.add_argument("--overlay", metavar="OUT.png", help="save a picture of what was found")


def _inputs(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    # Imported here so `cell --help` stays fast and a broken OpenCV only breaks these commands.
    import cv2

    from catalog.parts import Catalog

    plane, undistort = _plane(args)
    catalog = Catalog.load(args.catalog)
    path = Path(args.image)
    if not path.is_file():
        raise CellError(f"{path}: no such image file")
    if path.stat().st_size == 0:
        raise CellError(f"{path}: the image file is empty")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise CellError(f"{path}: cannot read the image (not an image file, or a format OpenCV cannot decode)")
    if image.size == 0 or min(image.shape[:2]) < 2:
        raise CellError(f"{path}: the image is empty")
    if undistort is not None:
        image = undistort.image(image)
    return image, catalog, plane


def _plane(args: argparse.Namespace) -> tuple[Any, Any]:
    from algo.vision.plane import ImagePlane

    if args.homography is None:
        return ImagePlane.from_scale(_scale(args.scale)), None
    from algo.calibration.errors import CalibrationError
    from algo.calibration.plane_file import plane_from_homography_file

    path = Path(args.homography)
    if not path.is_file():
        raise CellError(f"--homography {path}: no such file")
    try:
        return plane_from_homography_file(path)
    except (CalibrationError, OSError) as exc:
        raise CellError(f"--homography: {exc}") from None


def _scale(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CellError(f"--scale: expected a positive number of mm per pixel, got {text!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise CellError(f"--scale: expected a positive number of mm per pixel, got {text!r}")
    return value


def _write_overlay(path: str, picture: Any) -> None:
    import cv2

    try:
        ok = cv2.imwrite(path, picture)
    except cv2.error as exc:
        raise CellError(f"{path}: cannot write the overlay: {exc}") from None
    if not ok:
        raise CellError(f"{path}: cannot write the overlay (check the folder and the file extension)")


def _measure(args: argparse.Namespace) -> int:
    from algo.vision.measure import measure
    from algo.vision.overlay import draw_measurement

    image, catalog, plane = _inputs(args)
    result = measure(image, catalog, plane)
    if args.overlay:
        _write_overlay(args.overlay, draw_measurement(image, result))
    if args.json:
        print(json.dumps(result.to_json()))
        return 0
    print(f"part: {result.part or '-'}   verdict: {result.verdict}"
          + (f"   ({', '.join(result.reasons)})" if result.reasons else ""))
    if result.width_mm is not None and result.height_mm is not None:
        print(f"width {result.width_mm:.3f} mm, height {result.height_mm:.3f} mm, angle {result.angle_deg:.2f} deg")
    for hole in result.holes:
        print(f"hole at ({hole.x_mm:.3f}, {hole.y_mm:.3f}) mm: diameter {hole.diameter_mm:.3f} mm")
    return 0


def _locate(args: argparse.Namespace) -> int:
    from algo.vision.locate import locate
    from algo.vision.overlay import draw_located

    image, catalog, plane = _inputs(args)
    result = locate(image, catalog, plane)
    if args.overlay:
        _write_overlay(args.overlay, draw_located(image, result))
    if args.json:
        print(json.dumps(result.to_json()))
        return 0
    if not result.parts:
        print("no parts found")
    for p in result.parts:
        print(f"{p.part or 'unknown'}: x {p.x_mm:.3f} mm, y {p.y_mm:.3f} mm, angle {p.angle_deg:.2f} deg, "
              f"score {p.score:.3f}")
    return 0
