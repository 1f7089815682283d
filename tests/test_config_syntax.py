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
