"""Errors of the tree script language (see `cell.tree.script` for the language itself).

Kept in their own module so the lexer, parser, value rules and evaluator can raise them without
importing the public facade.
"""

from __future__ import annotations

__all__ = ["ScriptError", "ScriptRuntimeError", "ScriptSyntaxError"]


class ScriptError(Exception):
    """A script that cannot be compiled or run.

    `message` is the bare reason; `column` the 0-based character offset in the script text where it
    happened (None when no single place is to blame). `str()` gives both, for a one-line report.
    """

    def __init__(self, message: str, column: int | None = None) -> None:
        self.message = message
        self.column = column
        super().__init__(message if column is None else f"{message} (column {column})")


class ScriptSyntaxError(ScriptError):
    """The text is not a script: raised by `compile_script`, i.e. when the tree is loaded."""


class ScriptRuntimeError(ScriptError):
    """The script failed while running (unknown key, type mismatch, ...): raised by `Script.run`.

    BehaviorTree.CPP throws at the same point; the tree turns it into an error of the tick.
    """
