"""The station's trees in a recording: node statuses, the active branch, blackboard writes.

Compact by construction (BT.CPP's ``StatusChangeLogger`` idea): a status listener only appends
``(node, status)`` while the tree ticks; at the end of the tick the nodes whose status differs from
the one last recorded get one row each, and a tick where nothing changed costs one list check.

Entities, for a tree ``ID`` (``Main`` ...), mirroring the tree's own nesting:

- ``tree/ID/<root>/<child>/...``: `rr.StateChange` of each node (IDLE, RUNNING, SUCCESS, FAILURE),
  written when it changes; a lane per node in the state-timeline view, and the viewer's latest-at
  gives the status of every node at the tick under the cursor.
- ``tree/ID/active``: `rr.StateChange` with the chain of RUNNING nodes, ``shift > cycle > pick``.
- ``tree/ID/snapshot``: every node's status in node order (component ``status``; the static
  components ``paths`` and ``node_entities`` name them), every ``snapshot_s`` and at the start of
  each segment, so a tick can be rebuilt from the snapshot before it and the changes after it
  without reading from the start.
- ``log/tree``: one `rr.TextLog` line per tick with changes, every transition in order (a node
  that finished and was reset in the same tick shows ``SUCCESS`` there even though it ends IDLE).
- ``log/blackboard``: one line per blackboard entry written with a new value, from the tree's
  blackboard journal (drained each tick).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rerun as rr
from py_trees.common import Status

from cell.recording.columns import ColumnBatch
from cell.tree.blackboard import Blackboard, Journal, json_value

if TYPE_CHECKING:
    from cell.tree.node import Node
    from cell.tree.tree import Tree

STATUS_NAMES: dict[Status, str] = {Status.INVALID: "IDLE", Status.RUNNING: "RUNNING", Status.SUCCESS: "SUCCESS",
                                   Status.FAILURE: "FAILURE"}
# Groot2's colours, so the lanes read the way an integrator already knows.
STATUS_COLOURS = {"IDLE": (150, 150, 150), "RUNNING": (230, 160, 0), "SUCCESS": (40, 180, 60),
                  "FAILURE": (220, 40, 40)}
MAX_VALUE_TEXT = 400


def node_entities(tree: Tree, prefix: str) -> dict[int, str]:
    """Entity path of every node (by ``id(node)``): the tree's own nesting, each name escaped."""
    out: dict[int, str] = {}
    seen: set[str] = set()

    def visit(node: Any, parent: str) -> None:
        name = rr.escape_entity_path_part(str(node.name) or node.registration_id)
        path = f"{parent}/{name}"
        if path in seen:
            path = f"{path}#{node.uid}"
        seen.add(path)
        out[id(node)] = path
        for child in node.children:
            visit(child, path)

    visit(tree.root, prefix)
    for node in tree.nodes:  # a node outside the parent/child links (none today) still gets a name
        out.setdefault(id(node), f"{prefix}/{rr.escape_entity_path_part(node.path)}#{node.uid}")
    return out


class WatchedTree:
    """One tree and what was last recorded of it."""

    def __init__(self, tree: Tree, key: str) -> None:
        self.tree = tree
        self.key = key
        self.prefix = f"tree/{rr.escape_entity_path_part(key)}"
        self.entities = node_entities(tree, self.prefix)
        self.recorded: dict[int, str] = {}      # id(node) -> status last written
        self.active = ""
        self.changed_since_snapshot = True

    def statuses(self) -> list[str]:
        return [STATUS_NAMES.get(node.status, "IDLE") for node in self.tree.nodes]

    def active_text(self) -> str:
        return " > ".join(str(node.name) for node in self.tree.active_path())


class TreeLog:
    """Watches every tree of a station; the recorder calls `on_tick` after each tick."""

    def __init__(self, batch: ColumnBatch) -> None:
        self.batch = batch
        self.trees: list[WatchedTree] = []
        self._by_node: dict[int, WatchedTree] = {}
        self._pending: list[tuple[Node, Status]] = []
        self._current: dict[int, str] = {}       # id(node) -> latest status seen (for transition text)
        self._journals: list[Journal] = []
        self._bb_last: dict[tuple[int, str], str] = {}
        self.enabled = True

    # -- watching -----------------------------------------------------------------------------------
    def watch(self, tree: Tree, key: str) -> WatchedTree:
        """Record `tree` under ``tree/KEY``; a tree already recorded under that key (before a reload)
        is no longer followed."""
        watched = WatchedTree(tree, key)
        self.trees = [w for w in self.trees if w.key != key]
        self.trees.append(watched)
        for node in tree.nodes:
            self._by_node[id(node)] = watched
            self._current[id(node)] = STATUS_NAMES.get(node.status, "IDLE")
        tree.add_status_listener(self._on_status)
        journal = tree.blackboard.journal
        if journal is not None and all(journal is not j for j in self._journals):
            journal.clear()  # writes before recording started are in the segment's full state instead
            self._journals.append(journal)
        return watched

    def _on_status(self, node: Node, status: Status) -> None:
        if self.enabled:
            self._pending.append((node, status))

    # -- per tick -----------------------------------------------------------------------------------
    def on_tick(self, tick: int, t: float) -> None:
        if self._pending:
            self._record_changes(tick, t)
        for journal in self._journals:
            if journal:
                self._record_blackboard(journal, tick, t)
                journal.clear()

    def _record_changes(self, tick: int, t: float) -> None:
        pending, self._pending = self._pending, []
        final: dict[int, tuple[Node, str]] = {}
        steps: list[str] = []
        current = self._current
        for node, status in pending:
            name = STATUS_NAMES.get(status, "IDLE")
            key = id(node)
            steps.append(f"{node.path}: {current.get(key, 'IDLE')} -> {name}")
            current[key] = name
            final[key] = (node, name)
        touched: set[int] = set()
        for key, (_node, name) in final.items():
            watched = self._by_node.get(key)
            if watched is None or watched.recorded.get(key) == name:
                continue
            watched.recorded[key] = name
            watched.changed_since_snapshot = True
            touched.add(id(watched))
            self.batch.state(watched.entities[key]).add(tick, t, name)
        self.batch.text_log("log/tree").add(tick, t, f"tick {tick}: " + "; ".join(steps), "DEBUG")
        for watched in self.trees:
            if id(watched) in touched:
                self._record_active(watched, tick, t)

    def _record_active(self, watched: WatchedTree, tick: int, t: float) -> None:
        active = watched.active_text()
        if active != watched.active:
            watched.active = active
            self.batch.state(f"{watched.prefix}/active").add(tick, t, active)

    def _record_blackboard(self, journal: Iterable[tuple[Blackboard, str]], tick: int, t: float) -> None:
        seen: set[tuple[int, str]] = set()
        for scope, key in journal:
            ident = (id(scope), key)
            if ident in seen:
                continue
            seen.add(ident)
            text = value_text(scope.values[key]) if key in scope.values else "<unset>"
            if self._bb_last.get(ident) == text:
                continue
            self._bb_last[ident] = text
            self.batch.text_log("log/blackboard").add(tick, t, f"{scope_name(scope)}{key} = {text}", "DEBUG")

    # -- snapshots and segment starts ---------------------------------------------------------------
    def snapshot(self, tick: int, t: float, *, force: bool = False) -> None:
        """One row per tree with every node's status (only trees that changed, unless `force`)."""
        for watched in self.trees:
            if force or watched.changed_since_snapshot:
                self.batch.text_list(f"{watched.prefix}/snapshot", "status").add(tick, t, watched.statuses())
                watched.changed_since_snapshot = False

    def full_state(self, tick: int, t: float, trees: Iterable[WatchedTree] | None = None) -> None:
        """Everything a new segment needs to stand alone: each node's status, the active branch, the
        snapshot and the blackboard's current values (of every tree, or of `trees`)."""
        chosen = list(self.trees if trees is None else trees)
        for watched in chosen:
            for node in watched.tree.nodes:
                name = STATUS_NAMES.get(node.status, "IDLE")
                watched.recorded[id(node)] = name
                self.batch.state(watched.entities[id(node)]).add(tick, t, name)
            watched.active = watched.active_text()
            self.batch.state(f"{watched.prefix}/active").add(tick, t, watched.active)
            self.batch.text_list(f"{watched.prefix}/snapshot", "status").add(tick, t, watched.statuses())
            watched.changed_since_snapshot = False
        scopes: dict[int, Blackboard] = {}
        for watched in chosen:
            for scope in [watched.tree.blackboard, *watched.tree.scopes]:
                scopes.setdefault(id(scope), scope)
        for scope in scopes.values():
            for key, value in scope.values.items():
                text = value_text(value)
                self._bb_last[(id(scope), key)] = text
                self.batch.text_log("log/blackboard").add(tick, t, f"{scope_name(scope)}{key} = {text}", "DEBUG")

    def log_static(self, rec: rr.RecordingStream, trees: Iterable[WatchedTree] | None = None) -> None:
        """Per segment: the outline of each tree, the node names of its snapshots, the status colours."""
        config = rr.StateConfiguration(values=list(STATUS_COLOURS), colors=list(STATUS_COLOURS.values()))
        for watched in self.trees if trees is None else trees:
            rec.log(watched.prefix, rr.TextDocument(outline(watched.tree), media_type="text/markdown"), static=True)
            nodes = watched.tree.nodes
            rec.log(f"{watched.prefix}/snapshot", rr.AnyValues(
                paths=[n.path for n in nodes], node_entities=[watched.entities[id(n)] for n in nodes]), static=True)
            for node in watched.tree.nodes:
                rec.log(watched.entities[id(node)], config, static=True)


def outline(tree: Tree) -> str:
    """The tree as an indented markdown list: what each node is and where it is defined."""
    lines = [f"### Tree `{tree.tree_id}`", ""]

    def visit(node: Any, depth: int) -> None:
        where = f" ({Path(node.source).name}:{node.line})" if getattr(node, "line", 0) else ""
        lines.append(f"{'  ' * depth}- **{node.name}** `{node.registration_id}`{where}")
        for child in node.children:
            visit(child, depth + 1)

    visit(tree.root, 0)
    return "\n".join(lines)


def scope_name(scope: Blackboard) -> str:
    return f"{scope.name}." if scope.name else ""


def value_text(value: Any) -> str:
    """A blackboard value as short JSON text (numbers, strings, poses as lists; other objects as text)."""
    try:
        text = json.dumps(json_value(value), separators=(",", ":"), sort_keys=True)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= MAX_VALUE_TEXT else text[:MAX_VALUE_TEXT - 3] + "..."
