"""A station file that is not valid TOML: the error names the file and the line, also when tomllib only
says "at end of document" (a value missing on the last line)."""

from __future__ import annotations

from pathlib import Path

import pytest

from devices.params import ConfigError, TomlSource


@pytest.mark.parametrize(("text", "line"), [
    ('[station]\nname = "x"\nfoo = ', 3),
    ('[station]\nname = "x"\n\nfoo = \n', 4),
    ('[station]\nname = = "x"\n', 2),
])
def test_a_syntax_error_names_its_line(tmp_path: Path, text: str, line: int) -> None:
    path = tmp_path / "station.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        TomlSource(path)
    assert str(info.value).startswith(f"{path}:{line}: error: not valid TOML"), str(info.value)


def test_a_misspelt_device_kind_is_named_also_under_sim(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The simulated world stands in for every device under --sim, but the file must run on real ones too.
    from cell.cli.main import main

    assert main(["new", "demo", "--dir", str(tmp_path / "trees")]) == 0
    toml = tmp_path / "trees" / "demo.toml"
    toml.write_text(toml.read_text(encoding="utf-8").replace('kind = "ur_rtde"', 'kind = "ur_rdte"'), encoding="utf-8")
    capsys.readouterr()
    assert main(["run", str(toml), "--sim", "--parts", "1", "--quiet", "--db", str(tmp_path / "p.sqlite")]) == 1
    err = capsys.readouterr().err
    assert "devices.robot.kind: unknown device kind 'ur_rdte' (installed:" in err and "ur_rtde" in err
    assert f"{toml}:" in err
