"""Tree commands: `cell tick`, `cell nodes`, `cell render` (`cell validate` is cmd_validate.py)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cell.cli.main import CommandSet
from cell.clock import SimClock
from cell.errors import CellError, SourceErrors, error_lines

# The tree runtime (py_trees) is imported where it is used: `cell --help` must not pay for it.
if TYPE_CHECKING:
    from cell.tree.registry import NodeRegistry


def register(cli: CommandSet) -> None:
    p = cli.command("tick", "tick a tree's main tree on the simulated clock, without devices", cmd_tick,
                    description="Tick the main tree on the simulated clock (MS per tick) until it stops "
                                "RUNNING or N ticks pass, then print the result. This is how a tree is "
                                "tried without any device.")
    p.add_argument("tree", metavar="TREE.xml")
    p.add_argument("--max-ticks", type=int, default=10000, metavar="N")
    p.add_argument("--tick-ms", type=float, default=10.0, metavar="MS")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="initial root blackboard entry; JSON values (numbers, true/false, \"text\") are typed, "
                        "anything else is a string")
    p.add_argument("--tree-id", help="tick this <BehaviorTree> instead of the main one")
    p.add_argument("--substitute", metavar="RULES.json",
                   help="BT.CPP substitution rules (TestNodeConfigs, SubstitutionRules): put TestNodes or other "
                        "node types in the place of the nodes they match, when the tree is built")
    p.add_argument("--json", action="store_true", help="print {status, ticks, blackboard} as JSON")

    p = cli.command("nodes", "print the TreeNodesModel of every registered node (Groot2's palette)", cmd_nodes,
                    description="Print a TreeNodesModel (BT.CPP v4 XML) of every built-in and registered skill "
                                "with its ports, types, defaults and descriptions: load it in Groot2 to get the "
                                "palette. --into FILE.xml refreshes the <TreeNodesModel> inside a tree file "
                                "(registered skills plus the file's own SubTree models), keeping the rest.")
    p.add_argument("--into", metavar="FILE.xml", help="refresh the model inside this tree file")
    p.add_argument("--no-builtin", action="store_true", help="leave out BT.CPP's built-in nodes")
    p.add_argument("--used", action="store_true",
                   help="with --into: only the skills that file uses, not every registered one")

    p = cli.command("render", "draw a tree: text in the terminal, or a .txt/.dot/.svg/.png file", cmd_render,
                    description="Draw the main tree with its SubTrees expanded: as text, or as a Graphviz graph "
                                "(svg/png need Graphviz's dot program).")
    p.add_argument("tree", metavar="TREE.xml")
    p.add_argument("-o", "--output", metavar="FILE", help="write FILE.txt, .dot, .svg or .png instead of printing")
    p.add_argument("--tree-id", help="draw this <BehaviorTree> instead of the main one")
    p.add_argument("--layout", choices=("tb", "lr"), default="tb",
                   help="a picture's direction: tb top to bottom (default), lr left to right (a long Sequence "
                        "stacks its steps, so a 10-step cycle fits a screen)")
    p.add_argument("--no-ports", action="store_true", help="leave the ports out: node type and name only")


def _print_errors(exc: BaseException) -> None:
    for line in error_lines(exc):
        print(line, file=sys.stderr)


def parse_set(items: list[str]) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CellError(f"--set {item!r}: expected KEY=VALUE")
        try:
            value = json.loads(text)
            if isinstance(value, dict | list):
                value = text
        except ValueError:
            value = text
        values[key] = value
    return values


def cmd_tick(args: argparse.Namespace) -> int:
    from cell.tree.loader import load_tree
    from cell.tree.node import NodeError, TreeContext
    from cell.tree.registry import NodeRegistry
    from cell.tree.status import RUNNING, TickResult, status_name
    from cell.tree.substitution import read_rules

    if args.max_ticks < 1:
        raise CellError("--max-ticks must be at least 1")
    if not args.tick_ms > 0:
        raise CellError("--tick-ms must be a positive number")
    clock = SimClock(args.tick_ms / 1000.0)
    context = TreeContext(clock=clock)
    registry = NodeRegistry.default()
    rules = read_rules(args.substitute) if args.substitute else {}
    try:
        tree = load_tree(args.tree, registry, context, initial=parse_set(args.set), device_roles={},
                         tree_id=args.tree_id, substitutions=rules)
    except SourceErrors as exc:
        raise _needs_devices(Path(args.tree), exc) or exc from None
    status: TickResult = RUNNING
    try:
        for _ in range(args.max_ticks):
            status = tree.tick()
            if status is not RUNNING:
                break
            clock.advance()
    except NodeError as exc:
        # The error names the node (its path, type and FILE:LINE): scripts that fail while running
        # arrive here too, wrapped by the node that ran them.
        tree.halt()
        raise CellError(f"tick {tree.ticks + 1}: {exc}") from None
    blackboard = tree.blackboard.to_json()
    result = {"status": status_name(status), "ticks": tree.ticks, "blackboard": blackboard}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{result['status']} after {tree.ticks} ticks ({clock.now():.3f} s simulated)")
        for key, value in blackboard.items():
            print(f"  {key} = {json.dumps(value)}")
    return 0


def _needs_devices(tree: Path, exc: SourceErrors) -> CellError | None:
    """`cell tick` on a station's tree: every problem is a device role it has not got (it ticks without
    devices). One line saying so and what runs it, instead of a line per node."""
    import re

    roles = [re.search(r"names role '([^']+)', which the station does not have", e.message) for e in exc.errors]
    if not roles or not all(roles):
        return None
    names = ", ".join(dict.fromkeys(m.group(1) for m in roles if m is not None))
    station = tree.with_suffix(".toml")
    how = f"cell run {station} --sim" if station.is_file() else "cell run STATION --sim (a station whose " \
                                                                   "[devices] has them)"
    return CellError(f"{tree}: this tree uses devices ({names}); cell tick runs a tree without devices, "
                     f"on the simulated clock. Run it on its simulated cell: {how}")


def cmd_nodes(args: argparse.Namespace) -> int:
    from cell.tree.model import nodes_model_document, refresh_model_in_file
    from cell.tree.registry import NodeRegistry

    registry = NodeRegistry.default()
    if args.used and not args.into:
        raise CellError("--used goes with --into FILE.xml (the skills that file uses)")
    if args.into:
        if args.used:
            registry = _used_skills(Path(args.into), registry)
        count = refresh_model_in_file(Path(args.into), registry)
        print(f"{args.into}: TreeNodesModel refreshed ({count} skill models)")
        return 0
    sys.stdout.write(nodes_model_document(registry, include_builtin=not args.no_builtin))
    return 0


def _used_skills(path: Path, registry: NodeRegistry) -> NodeRegistry:
    """A registry of the skills the tree file `path` uses (its node elements' types), for its model."""
    from cell.tree.document import load_document
    from cell.tree.registry import NodeRegistry

    doc = load_document(path)
    used = {element.tag for tree in doc.trees.values() for element in tree.element.iter()}
    subset = NodeRegistry()
    for spec in registry.specs():
        if spec.name in used and not spec.builtin:
            subset.register(spec.cls, spec.name, origin=spec.origin)
    return subset


def cmd_render(args: argparse.Namespace) -> int:
    from cell.tree.loader import load_tree
    from cell.tree.node import TreeContext
    from cell.tree.registry import NodeRegistry
    from cell.tree.render import render_text, write_render

    tree = load_tree(args.tree, NodeRegistry.default(), TreeContext(clock=SimClock()), tree_id=args.tree_id,
                     check_flow=False)
    layout, ports = args.layout.upper(), not args.no_ports
    if args.output:
        write_render(tree, Path(args.output), layout=layout, ports=ports)
        print(f"wrote {args.output}")
    else:
        sys.stdout.write(render_text(tree, ports=ports))
    return 0
