"""Entry point of the `cell` command.

Commands live in ``cell/cli/cmd_*.py``; each module has ``register(cli: CommandSet)`` and is found by
name, so adding a command never edits this file. A command function takes the parsed arguments and
returns the exit code. Errors: one line ``error: ...`` (or ``PATH:LINE: error: ...`` per problem) on
stderr and exit 1; with ``--json`` the same text goes to stdout as ``{"error": "..."}``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from collections.abc import Callable, Sequence

from cell.errors import CellError, ConfigError, ConfigErrors, error_lines
from devices.base import DeviceFault

Handler = Callable[[argparse.Namespace], int]


class CommandSet:
    """What a ``cmd_*`` module uses to add its commands: top-level ones and groups (``cell vision ...``)."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser
        self._top = parser.add_subparsers(dest="command", metavar="COMMAND")
        self._groups: dict[str, argparse._SubParsersAction] = {}

    def command(self, name: str, help: str, handler: Handler, *, description: str | None = None,
                group: str | None = None) -> argparse.ArgumentParser:
        subparsers = self._groups[group] if group else self._top
        p = subparsers.add_parser(name, help=help, description=description or help,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(handler=handler)
        return p

    def group(self, name: str, help: str) -> None:
        """Declare ``cell NAME SUBCOMMAND``; several modules may add subcommands to one group."""
        if name in self._groups:
            return
        p = self._top.add_parser(name, help=help, description=help)
        p.set_defaults(handler=lambda _args, _p=p: _p.print_help() or 2)
        self._groups[name] = p.add_subparsers(dest=f"{name}_command", metavar="SUBCOMMAND")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cell",
        description="A behaviour-tree sequencer for robot cells. Trees are BehaviorTree.CPP v4 XML "
                    "(editable in Groot2); stations are trees/NAME.xml + trees/NAME.toml.",
    )
    from cell import __version__
    parser.add_argument("--version", action="version", version=f"cell {__version__}")
    cli = CommandSet(parser)
    import cell.cli as package
    names = sorted(m.name for m in pkgutil.iter_modules(package.__path__) if m.name.startswith("cmd_"))
    for name in names:
        module = importlib.import_module(f"cell.cli.{name}")
        module.register(cli)
    return parser


def report_error(exc: BaseException, as_json: bool) -> None:
    lines = error_lines(exc)
    if as_json:
        print(json.dumps({"error": "\n".join(line.removeprefix("error: ") for line in lines)}))
    for line in lines:
        print(line, file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler: Handler | None = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    as_json = bool(getattr(args, "json", False))
    try:
        return int(handler(args) or 0)
    except (CellError, ConfigError, ConfigErrors, DeviceFault) as exc:
        report_error(exc, as_json)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 1


if __name__ == "__main__":
    sys.exit(main())
