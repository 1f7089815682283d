"""The register map: the paper's defaults, the angle encoding, and clear configuration errors."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from devices.modbus.registers import FC_READ_DISCRETE_INPUTS, FC_READ_INPUT_REGISTERS, RegisterMap
from devices.params import ConfigError, TomlSource


def test_defaults_are_the_papers_addresses() -> None:
    regs = RegisterMap()
    # Paper 002 section V: FC16 from data address 0x0001, three registers; FC06 to 0x0004.
    assert regs.angles_address == 1
    assert regs.type_address == 4
    assert regs.angle_scale == 100.0
    assert regs.status.function == FC_READ_INPUT_REGISTERS
    assert regs.proximity.function == FC_READ_DISCRETE_INPUTS


@pytest.mark.parametrize(("degrees", "registers"), [
    ((0.0, 0.0, 0.0), [0, 0, 0]),
    ((180.0, -180.0, -0.01), [18000, 0x10000 - 18000, 0xFFFF]),
    ((10.5, -20.25, 90.0), [1050, 0x10000 - 2025, 9000]),
    ((0.004, 0.005, -0.006), [0, 0, 0xFFFF]),      # round(deg * 100), Python's round half to even
])
def test_angles_are_hundredths_in_twos_complement(degrees: tuple[float, float, float],
                                                  registers: list[int]) -> None:
    assert RegisterMap().encode_angles(degrees) == registers


@given(st.lists(st.floats(min_value=-180.0, max_value=180.0), min_size=3, max_size=3))
def test_angle_encoding_round_trips_to_a_hundredth(degrees: list[float]) -> None:
    regs = RegisterMap()
    words = regs.encode_angles(degrees)
    assert all(0 <= w <= 0xFFFF for w in words)
    for sent, back in zip(degrees, regs.decode_angles(words), strict=True):
        assert abs(sent - back) <= 0.005 + 1e-9


@pytest.mark.parametrize("bad", [180.01, -180.5, float("nan"), float("inf")])
def test_angles_outside_the_range_are_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="joint 2"):
        RegisterMap().encode_angles((0.0, bad, 0.0))


def test_type_is_one_ascii_character() -> None:
    regs = RegisterMap()
    assert regs.encode_type("A") == 0x41
    assert regs.decode_type(0x41) == "A"
    assert regs.decode_type(0) is None
    for bad in ("", "AB", "é", "\n"):
        with pytest.raises(ValueError, match="object type"):
            regs.encode_type(bad)


def _from_toml(text: str) -> RegisterMap:
    source = TomlSource.from_text(text, path="station.toml")
    return RegisterMap.from_params(source.params().table("registers"))


def test_a_table_overrides_the_defaults() -> None:
    regs = _from_toml("[registers]\ntype_address = 10\nstatus = { function = 3, address = 20, mask = 4 }\n")
    assert regs.type_address == 10
    assert (regs.status.function, regs.status.address, regs.status.mask) == (3, 20, 4)
    assert regs.angles_address == 1


@pytest.mark.parametrize(("text", "line", "message"), [
    ("[registers]\ntype_address = 2\n", 2, "registers.type_address: register 2 is one of the joint-angle"),
    ("[registers]\n\nstatus = { function = 5 }\n", 3, "registers.status.function: expected 2"),
    ("[registers]\ntype_adress = 4\n", 2, "registers.type_adress: unknown key"),
    ("[registers]\nangle_scale = 1000\n", 2, "does not fit a signed 16-bit register"),
    ("[registers]\nproximity = { function = 3, address = 2 }\n", 2, "already the joint angles"),
])
def test_bad_tables_name_file_line_and_key(text: str, line: int, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        _from_toml(text)
    assert str(info.value).startswith(f"station.toml:{line}: error: ")
    assert message in str(info.value)
