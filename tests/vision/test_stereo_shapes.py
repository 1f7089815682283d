"""Shape and size classification (paper 002 sections IV and VI) of the paper's three objects.

The objects are the example catalog's (trees/sorting_objects.toml), rendered by the simulated rig at
both sizes, turned and moved over the table; each must land in its own threshold windows (the
paper's) and its own size class.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from algo.vision.shape_class import Catalog, measure_shape
from algo.vision.stereo import StereoRig, locate_objects, mm_per_px, object_blobs, object_mask
from devices.params import ConfigError, TomlSource
from worlds.imaging.stereo import (
    Optics,
    Scene,
    SceneObject,
    outline,
    outline_from_table,
    paper_rig,
    render_stereo,
    render_view,
)

CATALOG = Path(__file__).resolve().parents[2] / "trees" / "sorting_objects.toml"


def test_the_catalog_holds_the_papers_windows() -> None:
    catalog = Catalog.load(CATALOG)
    windows = {o.name: (o.compactness, o.fullness) for o in catalog.objects}
    assert windows == {"object_1": ((17.0, 19.0), (1.6, 1.7)), "object_2": ((23.5, 25.5), (1.4, 1.6)),
                       "object_3": ((36.0, 38.0), (3.1, 3.3))}
    assert (catalog.perimeter, catalog.rectangle) == ("contour_pixels", "min_area")
    assert [o.conveyor for o in catalog.objects] == [1, 2, 3]


def test_measures_of_a_pixel_rectangle() -> None:
    mask = np.zeros((40, 60), bool)
    mask[10:30, 5:45] = True                          # 40 x 20 pixels
    m = measure_shape(mask)
    assert m.area_px == 800
    assert m.perimeter_px == 2 * 40 + 2 * 20 - 4     # boundary pixels, each once
    assert m.fullness == pytest.approx(1.0)
    assert m.compactness == pytest.approx(116 ** 2 / 800)
    assert measure_shape(mask, rectangle="upright").fullness == pytest.approx(1.0)


def test_the_upright_rectangle_depends_on_the_turn_and_the_min_area_one_does_not() -> None:
    left, _ = paper_rig()
    rng = np.random.default_rng(0)
    plate = outline("rectangle", 30.0, aspect=0.5)
    fullness = {}
    for turn in (0.0, math.radians(30.0)):
        image = render_view(left, Scene([SceneObject("r", plate, 0.0, 0.0, turn, 10.0)]), Optics(), rng)
        (blob,) = object_blobs(object_mask(image))
        fullness[turn] = (measure_shape(blob.mask).fullness, measure_shape(blob.mask, rectangle="upright").fullness)
    assert fullness[0.0][0] == pytest.approx(fullness[math.radians(30.0)][0], abs=0.03)
    assert fullness[math.radians(30.0)][1] > fullness[0.0][1] + 0.3


@pytest.mark.parametrize("name", ["object_1", "object_2", "object_3"])
def test_each_paper_object_is_recognised_at_both_sizes_any_turn(name: str) -> None:
    catalog = Catalog.load(CATALOG)
    obj = catalog.object(name)
    left, right = paper_rig()
    rig = StereoRig(600.0, 319.5, 239.5, 60.0, *left.robot_from_camera())
    rng = np.random.default_rng(sum(map(ord, name)))
    for size in catalog.sizes:
        assert size.sim_radius_mm is not None
        shape = outline_from_table(obj.outline, size.sim_radius_mm)
        for k in range(3):
            plate = SceneObject(name, shape, float(rng.uniform(0, 60)), float(rng.uniform(-30, 30)),
                                float(rng.uniform(0, 2 * math.pi / 3)) + 2 * math.pi * k / 3,
                                float(rng.uniform(5, 15)))      # plates 5..15 mm thick on the table
            pair = render_stereo(left, right, Scene([plate]), rng)
            (found,) = locate_objects(pair.left, pair.right, rig)
            for blob in (found.left, found.right):     # both views: two samples of the pixel grid
                result = catalog.classify(blob.mask, mm_per_px(found, rig))
                assert result.object is not None and result.object.name == name, (result, plate.yaw_rad)
                assert result.size is not None and result.size.name == size.name, result


def test_a_shape_outside_every_window_is_unknown_with_a_reason() -> None:
    catalog = Catalog.load(CATALOG)
    left, right = paper_rig()
    rig = StereoRig(600.0, 319.5, 239.5, 60.0, *left.robot_from_camera())
    rng = np.random.default_rng(9)
    pair = render_stereo(left, right, Scene([SceneObject("disc", outline("circle", 25.0), 30.0, 0.0)]), rng)
    (found,) = locate_objects(pair.left, pair.right, rig)
    result = catalog.classify(found.left.mask, mm_per_px(found, rig))
    assert result.object is None and result.size is None
    assert "no catalog object has c = " in result.reason


def _catalog(text: str) -> Catalog:
    return Catalog.from_params(TomlSource.from_text(text, "objects.toml").params())


GOOD = ('[sizes.small]\ncode = "S"\n[sizes.large]\ncode = "L"\n'
        '[objects.a]\ncode = "A"\ncompactness = [17, 19]\nfullness = [1.6, 1.7]\n'
        'area_mm2 = { small = [0, 100], large = [100, 200] }\n')


def test_a_minimal_catalog() -> None:
    catalog = _catalog(GOOD)
    assert catalog.size_of(catalog.object("a"), 150.0) == catalog.size("large")
    assert catalog.size_of(catalog.object("a"), 250.0) is None


@pytest.mark.parametrize(("text", "line", "message"), [
    (GOOD.replace("[17, 19]", "[19, 17]"), 7, "objects.a.compactness: expected [low, high] with low < high"),
    (GOOD.replace('code = "A"', 'code = "AB"'), 6, "objects.a.code: expected one printable ASCII"),
    (GOOD.replace("large = [100, 200]", "large = [90, 200]"), 9, "objects.a.area_mm2.large: overlaps size"),
    (GOOD.replace("small = [0, 100], ", ""), 9, "objects.a.area_mm2.small: missing (required)"),
    (GOOD + '[objects.b]\ncode = "A"\ncompactness = [1, 2]\nfullness = [1, 2]\n'
            'area_mm2 = { small = [0, 1], large = [1, 2] }\n', 11, "code 'A' is already object 'a'"),
    ("[measure]\nperimeter = \"arc\"\n" + GOOD, 2, "measure.perimeter: expected one of"),
])
def test_catalog_errors_name_file_line_and_key(text: str, line: int, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        _catalog(text)
    assert str(info.value).startswith(f"objects.toml:{line}: error: "), str(info.value)
    assert message in str(info.value)
