"""Scripted nodes: what a scenario puts in place of a skill, at build time (BT.CPP's TestNode and its
substitution rules).

A substitution names nodes by BT.CPP path or node type (fnmatch patterns) and says what they do
instead, one `ScriptedResult` per activation (the last one repeats): stay RUNNING for a while, write
output ports, end with SUCCESS or FAILURE. The scripted node takes the ports of the node it replaces,
so the tree is checked exactly as before (every output still has its writer) and the rest of the tree
cannot tell. A substitution may also name another registered node type (``"AlwaysFailure"``).

`plan_substitutions` finds what each pattern matches in every tree of the station's file (a pattern
that matches nothing is an error at its line: a renamed node would otherwise silently stop being
replaced), registers one scripted type per replaced node type, and returns the station's
substitutions: exact paths to those types.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

from cell.clock import SimClock
from cell.errors import SourceErrors
from cell.scenario.model import ScriptedResult, Substitution
from cell.scenario.times import EPS_S
from cell.tree.document import TreeDocument
from cell.tree.loader import load_tree
from cell.tree.node import NodeError, TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.skill import Skill
from cell.tree.status import RUNNING, SUCCESS, Status
from cell.tree.substitution import Rule, filter_matches


class ScriptedNode(Skill):
    """Plays back its `RESULTS`, one per activation; the last repeats."""

    RESULTS: ClassVar[tuple[ScriptedResult, ...]] = (ScriptedResult(),)
    REPLACES: ClassVar[str] = ""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.activations = 0
        self.started = 0.0
        self.current = self.RESULTS[0]

    def initialise(self) -> None:
        super().initialise()
        self.current = self.RESULTS[min(self.activations, len(self.RESULTS) - 1)]
        self.activations += 1
        self.started = self.clock.now()

    def update(self) -> Status:
        result = self.current
        if self.clock.now() - self.started < result.delay_s - EPS_S:
            return RUNNING
        for port, value in result.outputs:
            if port not in self.outputs:
                raise NodeError(self, f"scripted {self.REPLACES}: output port '{port}' is not connected in the "
                                      f"tree (connected outputs: {', '.join(self.outputs) or 'none'})")
            self.set_output(port, value)
        if result.status == "SUCCESS":
            return SUCCESS
        return self.fail(result.reason or f"scripted failure of {self.REPLACES} (activation {self.activations})")


def _escape(path: str) -> str:
    """An fnmatch pattern matching exactly `path`."""
    return "".join(f"[{c}]" if c in "*?[]" else c for c in path)


def _nodes(doc: TreeDocument, registry: NodeRegistry) -> list[tuple[str, str, str]]:
    """(path, node type, instance name) of every node of every tree in `doc`, as the station will build them."""
    found: list[tuple[str, str, str]] = []
    for tree_id in doc.trees:
        try:
            tree = load_tree(doc, registry, TreeContext(clock=SimClock()), tree_id=tree_id, check_flow=False)
        except SourceErrors:
            continue   # the station's own build reports it, with every problem
        found.extend((node.path, node.registration_id, node.name) for node in tree.nodes)
    return found


def plan_substitutions(substitutions: list[Substitution], doc: TreeDocument,
                       registry: NodeRegistry) -> dict[str, Rule]:
    """Register the scripted node types in `registry`; the station's substitutions (pattern -> type, or a
    BT.CPP TestNodeConfig from a rules file)."""
    nodes = _nodes(doc, registry)
    planned: dict[str, Rule] = {}
    for number, sub in enumerate(substitutions, start=1):
        matched = [(path, kind) for path, kind, name in nodes if filter_matches(sub.pattern, name, kind, path)]
        if not matched:
            sample = ", ".join(sorted({p for p, _, _ in nodes})[:12])
            raise SourceErrors([sub.where.error(f"matches no node of {Path(doc.path).name} (node paths include: "
                                                f"{sample})")])
        if sub.config is not None:
            planned[sub.pattern] = sub.config
            continue
        if sub.node is not None:
            if registry.get(sub.node) is None:
                raise SourceErrors([sub.where.error(f"unknown node type '{sub.node}'{registry.suggest(sub.node)}")])
            planned[sub.pattern] = sub.node
            continue
        for kind in sorted({k for _, k in matched}):
            spec = registry.get(kind)
            assert spec is not None
            name = f"Scripted{number}_{kind}"
            attrs: dict[str, Any] = {"RESULTS": sub.results, "REPLACES": kind, "PORTS": tuple(spec.ports.ports),
                                     "DEVICES": tuple(spec.ports.devices),
                                     "__doc__": f"{kind}, scripted by a scenario ({sub.pattern})."}
            cls = type(name, (ScriptedNode,), attrs)
            registry.register(cls, name, origin="scenario")
            for path, node_kind in matched:
                if node_kind == kind:
                    planned[_escape(path)] = name
    return planned
