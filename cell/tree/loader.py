"""The one way from a tree file to a checked, built tree.

Every builder of a runnable tree goes through `load_tree`: ``cell tick`` and ``cell render`` here,
the station (`cell.station.trees.build_station_tree`, so also ``cell validate``, the daemon's
acting trees and its reload, the scenario runner) with its device roles and ``[blackboard]`` on top.
`cell.tree.builder.build_tree` is the loader's engine (its three passes); only its own tests call it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cell.errors import SourceError, SourceErrors
from cell.tree.blackboard import Blackboard
from cell.tree.builder import BuildOptions, build_tree, is_library
from cell.tree.document import TreeDocument, load_document
from cell.tree.node import TreeContext
from cell.tree.registry import NodeRegistry
from cell.tree.substitution import Rule
from cell.tree.tree import Tree


def load_tree(source: str | Path | TreeDocument, registry: NodeRegistry, context: TreeContext, *,
              initial: Mapping[str, Any] | None = None,
              device_roles: Mapping[str, type | None] | None = None,
              substitutions: Mapping[str, Rule] | None = None,
              tree_id: str | None = None, root_scope: Blackboard | None = None,
              check_flow: bool = True) -> Tree:
    """Load `source` (a file and its includes, or a document already read), check everything, build the
    main tree (or `tree_id`). `device_roles` None: device ports are not checked (no station); a
    `root_scope` shares another tree's root blackboard; `check_flow` False skips the data-flow pass
    (drawing a tree, or one whose inputs another tree writes).

    Raises `cell.errors.SourceErrors` listing every problem as ``PATH:LINE: error: MESSAGE``.
    """
    doc = source if isinstance(source, TreeDocument) else load_document(source)
    return build_tree(doc, registry, BuildOptions(
        context=context, initial=dict(initial or {}), device_roles=device_roles,
        substitutions=dict(substitutions or {}), tree_id=tree_id, check_flow=check_flow, root_scope=root_scope))


def check_tree_file(path: str | Path, registry: NodeRegistry, context: TreeContext) -> None:
    """``cell validate`` of a tree file on its own: `load_tree` of its main tree; of a subtree library
    (several trees, no main one), of every tree in it.

    A library's trees read what their callers remap into them, so their data flow is not checked alone
    (pass 3 runs where they are used); every definition and every instantiation is. Each problem is
    reported once, however many trees share the element.
    """
    doc = load_document(path)
    if not is_library(doc):
        load_tree(doc, registry, context)
        return
    lines: dict[str, SourceError] = {}
    for tree_id in doc.trees:
        try:
            load_tree(doc, registry, context, tree_id=tree_id, check_flow=False)
        except SourceErrors as exc:
            for error in exc.errors:
                lines.setdefault(error.format(), error)
    if lines:
        raise SourceErrors(lines.values())
