"""Errors the cell reports to a person: one line each, ``PATH:LINE: error: MESSAGE`` for a file."""

from __future__ import annotations

from collections.abc import Iterable

from devices.params import ConfigError, ConfigErrors

__all__ = ["CellError", "ConfigError", "ConfigErrors", "SourceError", "SourceErrors", "error_lines"]


class CellError(Exception):
    """A user-facing failure with a message that says what to do; the CLI prints ``error: MESSAGE``."""


class SourceError(CellError):
    """A problem at a place in a file: ``PATH:LINE: error: MESSAGE``."""

    def __init__(self, path: str, line: int | None, message: str) -> None:
        self.path = path
        self.line = line
        self.message = message
        super().__init__(self.format())

    def format(self) -> str:
        where = f"{self.path}:{self.line}" if self.line is not None else self.path
        return f"{where}: error: {self.message}"


class SourceErrors(CellError):
    """Every problem found in one pass over one or more files; nothing starts when there is any."""

    def __init__(self, errors: Iterable[SourceError]) -> None:
        self.errors = list(errors)
        super().__init__("\n".join(e.format() for e in self.errors))


def error_lines(exc: BaseException) -> list[str]:
    """The lines to print for an error, one per problem."""
    if isinstance(exc, SourceErrors):
        return [e.format() for e in exc.errors]
    if isinstance(exc, ConfigErrors):
        return [e.format() for e in exc.errors]
    if isinstance(exc, SourceError | ConfigError):
        return [exc.format()]
    return [f"error: {exc}"]
