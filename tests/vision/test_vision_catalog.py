"""The part catalog: reading, the errors a bad one gets, and the derived nominal figures."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from catalog.parts import Catalog, HoleSpec, PartGeometry
from devices.params import ConfigError, ConfigErrors

ROOT = Path(__file__).resolve().parents[2]

GOOD = """\
[parts.bracket]
outline_mm = [[0, 0], [60, 0], [60, 40], [0, 40]]
holes = [{ x_mm = 15, y_mm = 20, diameter_mm = 10 }, { x_mm = 45, y_mm = 20, diameter_mm = 10 }]
tolerance_mm = 0.5
hole_tolerance_mm = 0.3
"""


def error_of(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        Catalog.from_text(text, "parts.toml")
    return info.value


def test_the_issue_example_reads_with_derived_figures() -> None:
    spec = Catalog.from_text(GOOD)["bracket"]
    assert spec.width_mm == pytest.approx(60.0)
    assert spec.height_mm == pytest.approx(40.0)
    assert spec.area_mm2 == pytest.approx(2400.0)
    assert spec.tolerance_mm == 0.5 and spec.hole_tolerance_mm == 0.3
    assert spec.holes[1] == HoleSpec(45.0, 20.0, 10.0)
    assert spec.symmetry_order == 2           # the two equal holes sit symmetrically


def test_the_station_example_catalog_reads_and_has_the_traps() -> None:
    cat = Catalog.load(ROOT / "trees" / "qc_parts.toml")
    assert set(cat) == {"bracket", "plate", "disc", "l_part"}
    # Near-identical areas: size alone cannot tell these apart.
    assert abs(cat["plate"].area_mm2 / cat["l_part"].area_mm2 - 1) < 0.01
    assert abs(cat["plate"].area_mm2 / cat["bracket"].area_mm2 - 1) < 0.02
    assert cat["disc"].symmetry_order == 4 and cat["disc"].isotropic
    assert cat["bracket"].symmetry_order == 1
    # The L's principal axes are its diagonals: width and height are not its arm lengths.
    assert math.degrees(cat["l_part"].reference_angle) == pytest.approx(-45.0)
    assert cat["l_part"].width_mm == pytest.approx(60 * math.sqrt(2))


@pytest.mark.parametrize(("text", "key", "words"), [
    (GOOD.replace("[[0, 0], [60, 0], [60, 40], [0, 40]]", "[[0, 0], [60, 0]]"), "parts.bracket.outline_mm",
     "open polygon"),
    (GOOD.replace("[[0, 0], [60, 0], [60, 40], [0, 40]]", "[[0, 0], [30, 0], [60, 0]]"),
     "parts.bracket.outline_mm", "open polygon"),
    (GOOD.replace("[[0, 0], [60, 0], [60, 40], [0, 40]]", "[[0, 0], [60, 40], [60, 0], [0, 40]]"),
     "parts.bracket.outline_mm", "crosses itself"),
    (GOOD.replace("[[0, 0], [60, 0], [60, 40], [0, 40]]", "[[0, 0], [60, 0], [60, 'x']]"),
     "parts.bracket.outline_mm", "[x, y]"),
    (GOOD.replace("diameter_mm = 10 }, {", "diameter_mm = -10 }, {"), "parts.bracket.holes[0].diameter_mm",
     "positive"),
    (GOOD.replace("x_mm = 45", "x_mm = 75"), "parts.bracket.holes[1]", "outside the outline"),
    (GOOD.replace("x_mm = 45", "x_mm = 57"), "parts.bracket.holes[1]", "past the edge"),
    (GOOD.replace("x_mm = 45", "x_mm = 20"), "parts.bracket.holes[1]", "overlaps holes[0]"),
    (GOOD.replace("tolerance_mm = 0.5\n", ""), "parts.bracket.tolerance_mm", "missing"),
    (GOOD.replace("hole_tolerance_mm = 0.3\n", ""), "parts.bracket.hole_tolerance_mm", "missing"),
    (GOOD.replace("tolerance_mm = 0.5", "tolerance_mm = 0"), "parts.bracket.tolerance_mm", "positive"),
    (GOOD + "colour = 'red'\n", "parts.bracket.colour", "unknown key"),
    (GOOD.replace("outline_mm = [[0, 0], [60, 0], [60, 40], [0, 40]]", "circle_diameter_mm = -80"),
     "parts.bracket.circle_diameter_mm", "positive"),
    (GOOD.replace("outline_mm = [[0, 0], [60, 0], [60, 40], [0, 40]]", ""), "parts.bracket",
     "outline_mm"),
    (GOOD + "circle_diameter_mm = 80\n", "parts.bracket.circle_diameter_mm", "not both"),
])
def test_a_bad_catalog_names_the_part_the_key_and_the_line(text: str, key: str, words: str) -> None:
    err = error_of(text)
    assert err.path == "parts.toml"
    assert err.line is not None and err.line >= 1
    assert err.message.startswith(key + ":"), err.message
    assert words in err.message, err.message
    assert str(err).startswith(f"parts.toml:{err.line}: error: {key}")


def test_a_disc_hole_outside_the_disc_is_named() -> None:
    text = """[parts.disc]
circle_diameter_mm = 50
holes = [{ x_mm = 0, y_mm = 0, diameter_mm = 5 },
         { x_mm = 30, y_mm = 0, diameter_mm = 5 }]
tolerance_mm = 0.5
hole_tolerance_mm = 0.3
"""
    err = error_of(text)
    assert err.message.startswith("parts.disc.holes[1]: ")
    assert err.line == 4                      # the line of the second inline table


def test_every_bad_part_is_reported_at_once() -> None:
    text = GOOD + GOOD.replace("bracket", "other").replace("tolerance_mm = 0.5\n", "") \
        + GOOD.replace("bracket", "third").replace("[60, 40], [0, 40]", "")
    with pytest.raises(ConfigErrors) as info:
        Catalog.from_text(text, "parts.toml")
    keys = sorted(e.message.split(":")[0] for e in info.value.errors)
    assert keys == ["parts.other.tolerance_mm", "parts.third.outline_mm"]


def test_an_empty_catalog_is_an_error() -> None:
    assert "no parts" in error_of("[parts]\n").message


@pytest.mark.parametrize(("holes", "order"), [
    ("", 4),
    ("holes = [{ x_mm = 20, y_mm = 20, diameter_mm = 6 }]", 4),
    ("holes = [{ x_mm = 10, y_mm = 20, diameter_mm = 6 }, { x_mm = 30, y_mm = 20, diameter_mm = 6 }]", 2),
    ("holes = [{ x_mm = 10, y_mm = 20, diameter_mm = 6 }, { x_mm = 30, y_mm = 20, diameter_mm = 5 }]", 1),
])
def test_symmetry_order_of_a_square_plate(holes: str, order: int) -> None:
    text = f"""[parts.square]
outline_mm = [[0, 0], [40, 0], [40, 40], [0, 40]]
{holes}
tolerance_mm = 0.5
hole_tolerance_mm = 0.3
"""
    assert Catalog.from_text(text)["square"].symmetry_order == order


def test_a_plain_disc_has_no_defined_angle() -> None:
    text = "[parts.d]\ncircle_diameter_mm = 30\ntolerance_mm = 0.5\n"
    spec = Catalog.from_text(text)["d"]
    assert spec.symmetry_order == 0
    assert spec.width_mm == pytest.approx(30.0) and spec.height_mm == pytest.approx(30.0)


@settings(max_examples=40, deadline=None)
@given(dw=st.floats(-1.5, 1.5), dh=st.floats(-1.5, 1.5), name=st.sampled_from(["bracket", "plate", "l_part"]))
def test_resized_parts_have_exactly_the_asked_extents(dw: float, dh: float, name: str) -> None:
    spec = Catalog.load(ROOT / "trees" / "qc_parts.toml")[name]
    part = spec.nominal.resized(spec.width_mm + dw, spec.height_mm + dh)
    w, h = part.extents()
    assert w == pytest.approx(spec.width_mm + dw, abs=1e-9)
    assert h == pytest.approx(spec.height_mm + dh, abs=1e-9)
    assert part.holes[0].diameter_mm == spec.holes[0].diameter_mm
    assert math.cos(part.axis_angle() - spec.reference_angle) > 0.999


def test_defects_change_the_truth_they_name() -> None:
    spec = Catalog.from_text(GOOD)["bracket"]
    g = spec.nominal
    assert len(g.without_hole(0).holes) == 1
    assert g.with_hole_diameter(1, 10.7).holes[1].diameter_mm == 10.7
    assert len(g.with_extra_hole(HoleSpec(30, 30, 4)).holes) == 3
    odd = PartGeometry.unknown([[0, 0], [50, 0], [25, 40]])
    assert odd.name is None and odd.spec is None
    assert odd.centroid() == pytest.approx((25.0, 40.0 / 3.0))
    assert np.isclose(odd.outline_moments().area, 1000.0)
