"""Imports flow one way between the layers (see the working agreement's "Layers").

- ``devices/`` imports nothing from ``cell``, ``skills``, ``worlds`` or ``catalog``: a device kind's
  simulator sits beside its adapter and needs no world;
- the core ``cell/`` never imports ``skills`` or ``worlds``, the command line included (``cell calibrate``,
  ``cell laser``, ``cell vision`` run the algorithms of ``algo/``); skills and worlds reach the core only
  through the ``cell.skills`` / ``cell.services`` / ``cell.worlds`` / ``cell.devices`` entry points, which
  name them in pyproject.toml and are loaded by name, not imported;
- ``algo/`` (pure algorithms) imports neither ``skills``, ``worlds`` nor the core, but for the core's error
  types (``cell.errors``, a module that imports nothing), so skills and the CLI can share it;
- ``catalog/`` (parts, boards, grip points: data) imports neither ``skills``, ``worlds`` nor the core, and
  of ``devices`` only its file reading (``devices.params``), so skills, worlds and algorithms can read it;
- ``worlds/`` (simulated physics) imports neither ``skills`` nor the core: a world is what the cell runs
  against, not part of it;
- ``skills/`` never imports the applications ``cell.cli`` or the daemon ``cell.daemon``, nor ``worlds``
  (a skill runs the same on real devices).

Every import counts: at module level, inside functions, under ``TYPE_CHECKING``, relative ones, and a
string given to ``importlib.import_module`` / ``importlib.util.find_spec`` / ``__import__``.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

DYNAMIC_IMPORTS = {"import_module", "find_spec", "__import__"}


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, root: Path = ROOT) -> Iterator[tuple[int, str]]:
    """(line, absolute module name) of every import in a source file under `root`."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module_name(path, root).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            yield node.lineno, target
            for alias in node.names:  # `from cell import cli` imports cell.cli
                yield node.lineno, f"{target}.{alias.name}"
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            if name in DYNAMIC_IMPORTS:
                yield node.lineno, node.args[0].value


def within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def violations(folder: str, forbidden: tuple[str, ...], *, exempt: tuple[str, ...] = ()) -> list[str]:
    found = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        name = module_name(path)
        if any(within(name, e) for e in exempt):
            continue
        for line, target in imported_modules(path):
            if any(within(target, f) for f in forbidden):
                found.append(f"{path.relative_to(ROOT)}:{line}: imports {target}")
    return sorted(set(found))


ERRORS = ("imports cell.errors", "imports cell.errors.CellError", "imports cell.errors.SourceError")


def test_devices_import_nothing_from_cell_skills_worlds_or_catalog() -> None:
    assert violations("devices", ("cell", "skills", "worlds", "catalog")) == []


def test_the_core_never_imports_skills_or_worlds() -> None:
    assert violations("cell", ("skills", "worlds")) == []


def test_algorithms_import_neither_skills_worlds_nor_the_core() -> None:
    found = violations("algo", ("skills", "worlds", "cell"))
    assert [v for v in found if not v.endswith(ERRORS)] == []


def test_catalogs_import_only_algorithms_and_the_file_reading_of_devices() -> None:
    found = violations("catalog", ("skills", "worlds", "cell", "devices"))
    assert [v for v in found if not v.endswith(ERRORS) and "imports devices.params" not in v] == []


def test_worlds_import_neither_skills_nor_the_core() -> None:
    assert violations("worlds", ("skills", "cell")) == []


def test_skills_never_import_the_cli_the_daemon_or_worlds() -> None:
    assert violations("skills", ("cell.cli", "cell.daemon", "worlds")) == []


def test_every_layer_is_checked() -> None:
    """A new top-level package gets a rule here before it gets code."""
    packages = {p.parent.name for p in ROOT.glob("*/__init__.py")}
    assert packages == {"cell", "skills", "devices", "algo", "catalog", "worlds"}


@pytest.mark.parametrize("source,expected", [
    ("import algo.vision\n", ["algo.vision"]),
    ("def f():\n    from skills.io import DigitalOut\n", ["skills.io", "skills.io.DigitalOut"]),
    ("from cell import daemon\n", ["cell", "cell.daemon"]),
    ("import importlib\nimportlib.import_module('skills.zone')\n", ["importlib", "skills.zone"]),
    ("from ..cli import main\n", ["skills.cli", "skills.cli.main"]),  # relative to skills/pkg/mod.py
])
def test_every_kind_of_import_is_seen(tmp_path: Path, source: str, expected: list[str]) -> None:
    path = tmp_path / "skills" / "pkg" / "mod.py"
    path.parent.mkdir(parents=True)
    path.write_text(source, encoding="utf-8")
    assert [target for _line, target in imported_modules(path, tmp_path)] == expected
