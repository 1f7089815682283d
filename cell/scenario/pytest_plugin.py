"""The pytest plugin: every ``*.scenario.toml`` file pytest meets is a test.

Installed through the ``pytest11`` entry point (pyproject.toml), so ``pytest`` runs a repository's
scenario library with its other tests, and an integrator's own ``tests/`` folder of scenario files
works the same way. Each file is one item named after the file; it fails with the first broken
expectation (tick, time, signals, the events before it), or with the ``FILE:LINE: error: ...`` of a
file that cannot run. A scenario with a ``known_failure`` is xfail while it fails and a failure once
it passes (strict: the fix should be noticed). Items carry the ``scenario`` marker: ``pytest -m
scenario`` runs only them, ``-m "not scenario"`` everything else.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cell.errors import CellError, ConfigError, ConfigErrors, error_lines
from cell.scenario.loader import SUFFIX


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "scenario: a scenario file (cell.scenario) run on its simulated station")


def pytest_collect_file(file_path: Path, parent: pytest.Collector) -> pytest.Collector | None:
    if file_path.name.endswith(SUFFIX):
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


# Process-wide threads of third-party runtimes that live on by design (as tests/conftest.py allows).
_ALLOWED_THREADS = ("rerun", "pydevd", "asyncio_")


def _leaked(before: set[threading.Thread], grace_s: float = 2.0) -> list[str]:
    """Threads started during the run that are still alive after a short grace (a sequencer that runs
    for months cannot leak; a leaking scenario would also break the leak check of later tests)."""
    deadline = time.monotonic() + grace_s
    while True:
        leaked = sorted(t.name for t in set(threading.enumerate()) - before
                        if t.is_alive() and not t.name.startswith(_ALLOWED_THREADS))
        if not leaked or time.monotonic() >= deadline:
            return leaked
        time.sleep(0.02)


class ScenarioFailed(Exception):
    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text


class ScenarioFile(pytest.File):
    def collect(self) -> Iterator[pytest.Item]:
        item = ScenarioItem.from_parent(self, name=self.path.name.removesuffix(SUFFIX))
        item.add_marker("scenario")
        yield item


class ScenarioItem(pytest.Item):
    def runtest(self) -> None:
        from cell.scenario.loader import load_scenario
        from cell.scenario.report import failure_text
        from cell.scenario.runner import run_scenario

        before = set(threading.enumerate())
        result = run_scenario(load_scenario(self.path))
        leaked = _leaked(before)
        if leaked:
            raise ScenarioFailed(f"{self.path}: the run left threads running: {', '.join(leaked)}")
        if result.outcome == "xfail":
            pytest.xfail(f"known failure: {result.known_failure}")
        if result.outcome == "xpass":
            raise ScenarioFailed(f"{result.path}: passes now, though it is known to fail ({result.known_failure}): "
                                 "remove known_failure from its [scenario] table")
        if not result.passed:
            raise ScenarioFailed(failure_text(result))

    def repr_failure(self, excinfo: pytest.ExceptionInfo[BaseException], style: Any = None) -> str:
        error = excinfo.value
        if isinstance(error, ScenarioFailed):
            return error.text
        if isinstance(error, CellError | ConfigError | ConfigErrors):
            return "\n".join(error_lines(error))
        return str(super().repr_failure(excinfo))

    def reportinfo(self) -> tuple[Path, int, str]:
        return self.path, 0, f"scenario {self.name}"
