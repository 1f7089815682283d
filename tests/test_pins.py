"""A fresh machine must resolve what CI tested: every package the install pulls in is locked."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement

ROOT = Path(__file__).resolve().parents[1]


def _locked() -> dict[str, str]:
    pins: dict[str, str] = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"constraints.txt: {line!r} is not an exact pin"
            pins[_norm(name)] = version
    return pins


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def test_test_tools_are_pinned_exactly() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for spec in project["optional-dependencies"]["test"]:
        assert Requirement(spec).specifier and all(s.operator == "==" for s in Requirement(spec).specifier), spec


def test_every_installed_requirement_is_locked() -> None:
    # Walk cell's requirements (test extra included) through the installed metadata: each one the
    # install resolved must be in constraints.txt, at the version that is installed.
    pins = _locked()
    todo = [Requirement(r) for r in metadata.requires("cell") or []]
    seen: set[str] = set()
    missing, drift = [], []
    while todo:
        req = todo.pop()
        name = _norm(req.name)
        if name in seen or (req.marker and not req.marker.evaluate({"extra": "test"})):
            continue
        seen.add(name)
        try:
            installed = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            continue
        if name not in pins:
            missing.append(name)
        elif pins[name] != installed:
            drift.append(f"{name} {installed} (locked {pins[name]})")
        extras = set(req.extras)
        for sub in metadata.requires(req.name) or []:
            sub_req = Requirement(sub)
            if sub_req.marker is None or any(sub_req.marker.evaluate({"extra": e}) for e in extras | {""}):
                todo.append(sub_req)
    assert not missing, f"not in constraints.txt: {missing}"
    assert not drift, f"installed versions differ from constraints.txt: {drift}"


def test_the_build_backend_is_pinned_exactly_and_the_license_is_an_spdx_expression() -> None:
    # pip builds the editable install in an isolated environment that constraints.txt does not reach, so
    # the backend's version is pinned where pip reads it; setuptools 77 took SPDX strings and announced an
    # end date for the old `license = {text = ...}` table.
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    for spec in pyproject["build-system"]["requires"]:
        assert all(s.operator == "==" for s in Requirement(spec).specifier) and Requirement(spec).specifier, spec
    assert isinstance(pyproject["project"]["license"], str)
