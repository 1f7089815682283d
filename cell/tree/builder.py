"""From a loaded `TreeDocument` to a tree of py-trees behaviours, checked before anything runs.

Three passes, every problem collected and reported as ``PATH:LINE: error: MESSAGE``:

1. every ``<BehaviorTree>`` definition, element by element (as BT.CPP's ``VerifyXML``, plus port
   checks): unknown node, child count, instance and model names, unknown attribute, missing required
   port, a literal that does not convert to the port type, a script that does not parse, a device role
   the station does not have or that does not provide the interface;
2. instantiation of the main tree (BT.CPP ``recursivelyCreateSubtree``): SubTree recursion, duplicate
   SubTree paths, SubTree model ports, blackboard scopes and remapping;
3. data flow over the built tree: a ``{key}`` input that no port, script or initial value writes, and
   a key used with two different types.

A pass-1 error does not stop passes 2 and 3; what depends on the broken element is skipped instead
(see `build_tree`), so the report has no follow-on errors.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from cell.errors import SourceError, SourceErrors
from cell.tree.blackboard import Blackboard, new_journal
from cell.tree.document import TreeDocument, model_name_problem, port_name_problem
from cell.tree.node import Binding, Conditions, Node, NodeError, TreeContext
from cell.tree.ports import REQUIRED, STR, Port, is_blackboard_pointer, strip_pointer
from cell.tree.registry import NodeRegistry, NodeSpec
from cell.tree.substitution import Rule, TestNode, TestNodeConfig, filter_matches
from cell.tree.tree import Tree
from cell.tree.xmlfile import Element

MAX_DEPTH = 256          # BT.CPP kMaxNestingDepth: per <BehaviorTree> definition
# With its SubTrees expanded a tree may nest deeper than one definition (BT.CPP's limit is per tree): up to
# MAX_TOTAL_DEPTH levels run, deeper is refused at load with one line, so `cell validate` and `cell tick`
# agree and nothing meets Python's recursion limit while building, ticking or halting.
MAX_TOTAL_DEPTH = 1024
# Nodes of one built tree, SubTrees expanded (a few SubTrees of SubTrees multiply quickly): far beyond any
# real station, refused before the build costs minutes and gigabytes (docs/tree-format.md, limits).
MAX_NODES = 100_000
# Python frames one tree level takes at most (a decorator with conditions: execute_tick twice,
# _tick_with_conditions, tick_status; halting takes three), plus room for the caller's own stack.
_FRAMES_PER_LEVEL = 6
_FRAMES_BASE = 1000
EXPLICIT_TAGS = ("Action", "Condition", "Control", "Decorator")

# A substitution replaces, at build time, a node (filter: its instance name, its node type, or a wildcard
# pattern on its BT.CPP path) with another registered node type or a TestNode: how a scenario swaps a
# skill for a scripted one without patching code (BT.CPP substitution rules, `cell.tree.substitution`).
Substitutions = Mapping[str, Rule]


@dataclass
class BuildOptions:
    context: TreeContext
    initial: Mapping[str, Any] = field(default_factory=dict)      # root blackboard values before the first tick
    device_roles: Mapping[str, type | None] | None = None         # station roles -> device class (None: not checked)
    substitutions: Substitutions = field(default_factory=dict)
    tree_id: str | None = None                                    # run this tree instead of the main one
    check_flow: bool = True                                       # pass 3 (off for rendering a tree)
    root_scope: Blackboard | None = None                          # share another tree's root blackboard


def _compile_script(text: str) -> Any:
    from cell.tree.script import compile_script

    return compile_script(text)


def _script_error_type() -> type[Exception]:
    from cell.tree.script import ScriptError

    return ScriptError


# ---------------------------------------------------------------------------------------------------------
# pass 1: every definition, element by element
# ---------------------------------------------------------------------------------------------------------
def resolve_spec(element: Element, registry: NodeRegistry) -> tuple[str, NodeSpec | None, str | None]:
    """(registration name, spec, problem) for a node element in compact or explicit form."""
    if element.tag in EXPLICIT_TAGS:
        node_id = element.get("ID")
        if not node_id:
            return element.tag, None, f"<{element.tag}> needs an ID attribute naming the node type"
        name = node_id
    elif element.tag == "SubTree":
        return "SubTree", registry.get("SubTree"), None
    else:
        if element.get("ID") is not None:
            return element.tag, None, f"<{element.tag}> takes no ID attribute (only <Action ID=...> and the like do)"
        name = element.tag
    spec = registry.get(name)
    if spec is None:
        problem = model_name_problem(name)
        if problem:
            return name, None, f"node type name: {problem}"
        return name, None, f"unknown node '{name}'{registry.suggest(name)}"
    return name, spec, None


@dataclass
class DefinitionProblems:
    """What pass 1 found: the errors, the elements they are on, and whether a broken element hides writes.

    `opaque` is true when some broken element may write blackboard keys nobody can know (a node type
    that is unknown, a script that does not compile, an attribute that is no port): then pass 3's
    "no port writes {key}" check would report follow-on errors, so it is not run.
    """

    errors: list[SourceError] = field(default_factory=list)
    broken: set[int] = field(default_factory=set)     # id() of elements with an error
    opaque: bool = False


def check_definitions(doc: TreeDocument, registry: NodeRegistry,
                      device_roles: Mapping[str, type | None] | None) -> list[SourceError]:
    return _check_definitions(doc, registry, device_roles).errors


def _check_definitions(doc: TreeDocument, registry: NodeRegistry,
                       device_roles: Mapping[str, type | None] | None) -> DefinitionProblems:
    found = DefinitionProblems()
    for tree in doc.trees.values():
        if tree.id in registry:
            # BT.CPP's VerifyXML: <SubTree ID="Sequence"> could not tell the tree from the node type.
            found.errors.append(SourceError(tree.element.source, tree.element.line,
                                            f"<BehaviorTree ID=\"{tree.id}\">: '{tree.id}' is the name of a "
                                            "registered node type; give the tree another ID"))
            found.broken.add(id(tree.element))
        _check_element(tree.element.children[0], registry, device_roles, doc, found, depth=1)
    return found


def _check_element(element: Element, registry: NodeRegistry, device_roles: Mapping[str, type | None] | None,
                   doc: TreeDocument, found: DefinitionProblems, depth: int) -> None:
    errors = found.errors
    count_before = len(errors)

    def err(message: str) -> None:
        errors.append(SourceError(element.source, element.line, message))
        found.broken.add(id(element))

    if depth > MAX_DEPTH:
        err(f"the tree is nested deeper than {MAX_DEPTH} levels")
        found.opaque = True
        return
    name, spec, problem = resolve_spec(element, registry)
    if problem:
        err(problem)
    instance = element.get("name")
    if instance is not None and any((ord(c) < 32 and c not in "\t\n\r") or ord(c) == 127 for c in instance):
        err(f"instance name {instance!r} contains a control character")
    if spec is not None:
        count = len(element.children)
        if element.tag == "SubTree":
            _check_subtree(element, doc, err)
        else:
            if count < spec.min_children or (spec.max_children is not None and count > spec.max_children):
                err(f"{name} {_children_rule(spec)}, it has {count}")
            if _check_attributes(element, spec, device_roles, err):
                found.opaque = True
    if len(errors) > count_before and (spec is None or element.tag == "SubTree"):
        found.opaque = True   # not built (or its subtree not instantiated): what it writes is unknown
    for child in element.children:
        _check_element(child, registry, device_roles, doc, found, depth + 1)


def _children_rule(spec: NodeSpec) -> str:
    lo, hi = spec.min_children, spec.max_children
    if hi == 0:
        return "takes no children"
    if hi == lo:
        return f"needs exactly {lo} {'child' if lo == 1 else 'children'}"
    if hi is None:
        return f"needs at least {lo} {'child' if lo == 1 else 'children'}"
    return f"needs {lo} to {hi} children"


def _check_subtree(element: Element, doc: TreeDocument, err: Callable[[str], None]) -> None:
    if element.children:
        err("<SubTree> takes no children: the tree it instantiates is its child")
    target = element.get("ID")
    if not target:
        err("<SubTree> needs an ID naming a <BehaviorTree>")
        return
    problem = model_name_problem(target)
    if problem:
        err(f"<SubTree ID>: {problem}")
    elif target not in doc.trees:
        err(f"<SubTree ID=\"{target}\">: no <BehaviorTree> with that ID (trees: {', '.join(doc.trees)})")
    for attr, value in element.attrib.items():
        if attr in Conditions.ATTRIBUTES:
            _check_script(attr, value, err)
        elif attr == "_autoremap":
            if value.strip() not in ("true", "false", "1", "0", "True", "False", "TRUE", "FALSE"):
                err(f"_autoremap: expected true or false, got {value!r}")
        elif attr in ("ID", "name") or attr.startswith("_"):
            continue
        else:
            problem = port_name_problem(attr)
            if problem:
                err(f"SubTree port: {problem}")


def _check_script(attr: str, text: str, err: Callable[[str], None]) -> Any:
    try:
        return _compile_script(text)
    except _script_error_type() as exc:
        err(f"{attr}: script error: {exc}")
        return None


def _check_attributes(element: Element, spec: NodeSpec, device_roles: Mapping[str, type | None] | None,
                      err: Callable[[str], None]) -> bool:
    """Check an element's attributes; true when a problem hides what it writes (see `DefinitionProblems`)."""
    ports = spec.ports
    opaque = False
    for attr, value in element.attrib.items():
        if attr in ("name",) or (attr == "ID" and element.tag in EXPLICIT_TAGS):
            continue
        if attr in Conditions.ATTRIBUTES:
            if _check_script(attr, value, err) is None:
                opaque = True
            continue
        if attr.startswith("_"):
            continue  # Groot2's own attributes (_uid, _fullpath, ...)
        port = ports.by_name.get(attr)
        if port is not None:
            if is_blackboard_pointer(value) or value.strip() == "{=}":
                key = strip_pointer(value) if value.strip() != "{=}" else attr
                if not key:
                    err(f"port '{attr}': empty blackboard key in {value!r}")
            else:   # a weakly typed port's parse only checks (LoopInt's literal queue), so run it too
                try:
                    port.type.parse(value)
                except (ValueError, TypeError) as exc:
                    err(f"port '{attr}' ({port.type.name}): {exc}")
                    opaque = opaque or port.type.name == "script"
            continue
        device = ports.device_by_name.get(attr)
        if device is not None:
            _check_device_role(spec, device.name, value.strip(), device.interface, device_roles, err)
            continue
        known = [p.name for p in ports.ports] + [d.name for d in ports.devices]
        err(f"{spec.name} has no port '{attr}'" + (f" (ports: {', '.join(known)})" if known else " (it has no ports)"))
        opaque = True   # perhaps a misspelt output port: the key it meant to write is not written
    for port in ports.ports:
        if port.required and port.name not in element.attrib:
            err(f"{spec.name}: missing required port '{port.name}' ({port.type.name}: {port.description})")
    for device in ports.devices:
        if device.name not in element.attrib and not device.optional:
            _check_device_role(spec, device.name, device.role, device.interface, device_roles, err)
    return opaque


def _check_device_role(spec: NodeSpec, port: str, role: str, interface: type,
                       device_roles: Mapping[str, type | None] | None, err: Callable[[str], None]) -> None:
    if device_roles is None:
        return
    if role not in device_roles:
        err(f"{spec.name}: device '{port}' names role '{role}', which the station does not have "
            f"(roles: {', '.join(sorted(device_roles)) or 'none'})")
        return
    cls = device_roles[role]
    if cls is not None and isinstance(cls, type) and not _provides(cls, interface):
        err(f"{spec.name}: device '{port}': role '{role}' ({cls.__name__}) is not a {interface.__name__}")


def _provides(cls: type, interface: type) -> bool:
    if issubclass(cls, interface) if not _is_protocol(interface) else False:
        return True
    if _is_protocol(interface):
        members = [m for m in dir(interface) if not m.startswith("_") and callable(getattr(interface, m, None))]
        return all(callable(getattr(cls, m, None)) for m in members)
    return False


def _is_protocol(cls: type) -> bool:
    return bool(getattr(cls, "_is_protocol", False))


# ---------------------------------------------------------------------------------------------------------
# pass 2: instantiation
# ---------------------------------------------------------------------------------------------------------
class _Builder:
    def __init__(self, doc: TreeDocument, registry: NodeRegistry, options: BuildOptions,
                 broken: set[int] | None = None) -> None:
        self.doc = doc
        # Elements pass 1 already reported: their problems are not reported twice, and pass 3 does not
        # check what their nodes read.
        self.broken: set[int] = broken if broken is not None else set()
        self.broken_nodes: set[int] = set()
        self.registry = registry
        self.options = options
        self.ctx = options.context
        self.errors: list[SourceError] = []
        self.nodes: list[Node] = []
        self.subtree_paths: set[str] = set()
        self.scopes: list[Blackboard] = []
        self.ancestors: list[str] = []
        self.too_big = False          # a size limit was hit: build nothing more, report it once

    def err(self, element: Element, message: str) -> None:
        if id(element) not in self.broken:
            self.errors.append(SourceError(element.source, element.line, message))

    def build(self, tree_id: str, root_scope: Blackboard) -> Node | None:
        self.scopes.append(root_scope)
        return self._subtree(tree_id, "", root_scope, None, 0)

    def _subtree(self, tree_id: str, prefix: str, scope: Blackboard, at: Element | None,
                 total: int) -> Node | None:
        if tree_id in self.ancestors:
            chain = " -> ".join([*self.ancestors, tree_id])
            element = at if at is not None else self.doc.trees[tree_id].element
            self.err(element, f"SubTree recursion: {chain}")
            return None
        self.ancestors.append(tree_id)
        try:
            definition = self.doc.trees[tree_id]
            return self._node(definition.element.children[0], prefix, scope, 1, total + 1)
        finally:
            self.ancestors.pop()

    def _node(self, element: Element, prefix: str, scope: Blackboard, depth: int, total: int) -> Node | None:
        if depth > MAX_DEPTH:
            self.err(element, f"the tree is nested deeper than {MAX_DEPTH} levels")
            return None
        if self.too_big:
            return None
        if total > MAX_TOTAL_DEPTH:
            self.too_big = True
            self.err(element, f"with its SubTrees expanded the tree is nested deeper than {MAX_TOTAL_DEPTH} "
                              "levels (see docs/tree-format.md, limits)")
            return None
        if len(self.nodes) >= MAX_NODES:
            self.too_big = True
            self.err(element, f"with its SubTrees expanded the tree has more than {MAX_NODES} nodes "
                              "(see docs/tree-format.md, limits)")
            return None
        name, spec, problem = resolve_spec(element, self.registry)
        if spec is None:
            self.err(element, problem or f"unknown node '{name}'")
            return None
        instance = element.get("name") or (element.get("ID") if element.tag == "SubTree" else name) or name
        uid = len(self.nodes) + 1
        path = prefix + instance
        if element.get("name") is None:
            path += f"::{uid}"
        rule = self._substitute(spec, instance, path)
        if isinstance(rule, TestNodeConfig):
            return self._test_node(rule, spec, element, instance, path, scope)
        if rule is not None:
            spec = rule
        node = spec.cls(instance)
        node.registration_id = spec.name
        node.uid = uid
        node.path = path
        node.source = element.source
        node.line = element.line
        node.ctx = self.ctx
        node.scope = scope
        node.attributes = dict(element.attrib)
        self.nodes.append(node)
        if id(element) in self.broken:
            self.broken_nodes.add(id(node))
        self._conditions(node, element)
        if element.tag == "SubTree":
            child = self._instantiate_subtree(node, element, prefix, scope, total)
            if child is not None:
                node.add_child(child)  # type: ignore[attr-defined]
            return node
        self._bind_ports(node, spec, element, scope)
        self._bind_devices(node, spec, element)
        for child_element in element.children:
            child = self._node(child_element, prefix, scope, depth + 1, total + 1)
            full = spec.max_children is not None and len(node.children) >= spec.max_children
            if child is not None and not full:  # a child too many was reported by pass 1; built, not attached
                node.add_child(child)  # type: ignore[attr-defined]
        return node

    def _substitute(self, spec: NodeSpec, instance: str, path: str) -> NodeSpec | TestNodeConfig | None:
        """The first substitution rule matching this node (BT.CPP ``instantiateTreeNode``), or None."""
        for pattern, replacement in self.options.substitutions.items():
            if filter_matches(pattern, instance, spec.name, path):
                if isinstance(replacement, TestNodeConfig):
                    return replacement
                other = self.registry.get(replacement)
                if other is None:
                    raise SourceErrors([SourceError("<substitution>", None,
                                                    f"substitution {pattern!r}: unknown node '{replacement}'"
                                                    f"{self.registry.suggest(replacement)}")])
                return other
        return None

    def _test_node(self, config: TestNodeConfig, spec: NodeSpec, element: Element, instance: str, path: str,
                   scope: Blackboard) -> Node:
        """A TestNode in the place of `element`: it keeps the node's ports (so the data flow is checked as
        before) and, as a leaf, drops what was under it (a substituted Sequence is one stand-in)."""
        node = TestNode(instance, config)
        node.registration_id = "TestNode"
        node.uid = len(self.nodes) + 1
        node.path = path
        node.source = element.source
        node.line = element.line
        node.ctx = self.ctx
        node.scope = scope
        node.attributes = dict(element.attrib)
        self.nodes.append(node)
        self._conditions(node, element)
        if element.tag != "SubTree":
            self._bind_ports(node, spec, element, scope)
        return node

    def _conditions(self, node: Node, element: Element) -> None:
        cond: Conditions | None = None
        for attr, slot in Conditions.ATTRIBUTES.items():
            text = element.get(attr)
            if text is None:
                continue
            script = _check_script(attr, text, lambda m: self.err(element, m))
            if script is None:
                continue
            if cond is None:
                cond = Conditions()
            setattr(cond, slot, script)
        node.conditions = cond

    def _bind_ports(self, node: Node, spec: NodeSpec, element: Element, scope: Blackboard) -> None:
        for port in spec.ports.ports:
            raw = element.get(port.name)
            binding: Binding | None = None
            if raw is not None:
                text = raw.strip()
                if text == "{=}":
                    text = "{" + port.name + "}"
                if is_blackboard_pointer(text):
                    key = strip_pointer(text)
                    binding = Binding(port, scope, key=key)
                    self._declare(node, element, scope, key, port)
                else:
                    try:
                        value = port.type.parse(raw) if (port.type.strong or port.type.name == "script") else raw
                    except (ValueError, TypeError) as exc:
                        self.err(element, f"port '{port.name}' ({port.type.name}): {exc}")
                        continue
                    binding = Binding(port, scope, literal=value)
            elif port.default is not REQUIRED:
                default = port.default
                if isinstance(default, str) and is_blackboard_pointer(default):
                    key = strip_pointer(default)
                    binding = Binding(port, scope, key=key)
                    self._declare(node, element, scope, key, port)
                elif port.reads:
                    binding = Binding(port, scope, literal=default)
            if binding is None:
                continue
            if port.reads:
                node.inputs[port.name] = binding
            if port.writes and not binding.is_literal:
                node.outputs[port.name] = binding

    def _declare(self, node: Node, element: Element, scope: Blackboard, key: str, port: Port) -> None:
        problem = scope.declare(key, port.type)
        if problem:
            self.err(element, f"{node.registration_id} port '{port.name}': {problem}")

    def _bind_devices(self, node: Node, spec: NodeSpec, element: Element) -> None:
        devices = self.ctx.devices
        for device in spec.ports.devices:
            role = (element.get(device.name) or device.role).strip()
            if role in devices:
                node.device[device.name] = devices[role]
            # A role the station lacks was reported by pass 1; without devices (validation) nothing binds.

    def _instantiate_subtree(self, node: Node, element: Element, prefix: str, scope: Blackboard,
                             total: int) -> Node | None:
        target = element.get("ID") or ""
        if target not in self.doc.trees:
            self.err(element, f"<SubTree ID=\"{target}\">: no <BehaviorTree> with that ID")
            return None
        node.subtree_id = target  # type: ignore[attr-defined]
        autoremap = (element.get("_autoremap") or "false").strip() in ("true", "1", "True", "TRUE")
        child_scope = Blackboard(scope, autoremap=autoremap, name=target)
        self.scopes.append(child_scope)
        remapping: dict[str, str] = {}
        for attr, value in element.attrib.items():
            if attr in ("ID", "name") or attr.startswith("_") or attr in Conditions.ATTRIBUTES:
                continue
            if port_name_problem(attr) is not None:
                continue
            remapping[attr] = "{" + attr + "}" if value.strip() == "{=}" else value
        model = self.doc.subtree_models.get(target)
        if model is not None:
            for port_name, port in model.ports.items():
                if port_name in remapping or autoremap:
                    continue
                if port.default is None:
                    self.err(element, f"<SubTree ID=\"{target}\">: its model declares port '{port_name}' "
                                      "with no default, and this SubTree does not remap it")
                else:
                    remapping[port_name] = port.default
        for attr, value in remapping.items():
            if is_blackboard_pointer(value):
                child_scope.add_remapping(attr, strip_pointer(value))
            else:
                child_scope.set_local(attr, _literal(value))
        subtree_path = prefix + (element.get("name") or f"{target}::{node.uid}")
        if subtree_path in self.subtree_paths:
            self.err(element, f"duplicate SubTree path '{subtree_path}': SubTree siblings need distinct names "
                              "(or no name, for automatic ones)")
            return None
        self.subtree_paths.add(subtree_path)
        return self._subtree(target, subtree_path + "/", child_scope, element, total)


_FULL_INT = re.compile(r"-?[0-9]+")
_FULL_REAL = re.compile(r"-?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|-?inf(?:inity)?|-?nan",
                        re.IGNORECASE)


def _literal(text: str) -> Any:
    """A SubTree literal port keeps its numeric type, as BT.CPP 4.10 does: an integer when the whole text is
    one as ``std::from_chars`` reads it (no '.', 'e' or 'E'; int64), else a double likewise read in full,
    else the text. So ``"1_000"``, ``" 7"``, ``"+5"`` and ``"1e400"`` (out of range) stay text."""
    if not text:
        return text
    if "." not in text and "e" not in text and "E" not in text and _FULL_INT.fullmatch(text):
        value = int(text)
        if -(2**63) <= value < 2**63:
            return value
    if _FULL_REAL.fullmatch(text):
        real = float(text)
        if not (math.isinf(real) and "inf" not in text.lower()):
            return real
    return text


# ---------------------------------------------------------------------------------------------------------
# pass 3: data flow
# ---------------------------------------------------------------------------------------------------------
def written_keys(node: Node) -> Iterable[str]:
    """Keys a node writes besides its output ports: scripts and key-name ports."""
    cond = node.conditions
    if cond is not None:
        for slot in ("on_success", "on_failure", "on_halted", "post", "failure_if", "success_if", "skip_if",
                     "while_"):
            script = getattr(cond, slot)
            if script is not None:
                yield from script.keys_written
    if isinstance(node, TestNode):
        for script in (node.config.return_status_script, node.config.success_script, node.config.failure_script,
                       node.config.post_script):
            if script is not None:
                yield from script.keys_written
    for binding in node.inputs.values():
        # a script port (Script and ScriptCondition's code, Precondition's if) writes what it assigns
        if binding.is_literal and binding.port.type.name == "script" and hasattr(binding.literal, "keys_written"):
            yield from binding.literal.keys_written
    if node.registration_id == "SetBlackboard" or type(node).__name__ == "SetBlackboard":
        raw = node.attributes.get("output_key")
        if raw is not None:
            yield strip_pointer(raw) if is_blackboard_pointer(raw) else raw.strip()


def check_data_flow(nodes: list[Node], skip_reads: set[int] | None = None) -> list[SourceError]:
    """Inputs that read a key nothing writes; the nodes whose id() is in `skip_reads` are not checked."""
    errors: list[SourceError] = []
    written: set[tuple[int, str]] = set()
    for node in nodes:
        assert node.scope is not None
        for binding in node.outputs.values():
            assert binding.owner is not None
            written.add((id(binding.owner), binding.owner_key))
        for key in written_keys(node):
            owner, k = node.scope.resolve(key)
            written.add((id(owner), k))
    for node in nodes:
        if skip_reads and id(node) in skip_reads:
            continue
        for name, binding in node.inputs.items():
            if binding.is_literal or binding.port.direction != "in":
                continue
            reader = binding.owner
            assert reader is not None
            if binding.owner_key in reader.values or (id(reader), binding.owner_key) in written:
                continue
            errors.append(SourceError(node.source, node.line,
                                      f"{node.registration_id} port '{name}' reads {{{binding.key}}}, which no port "
                                      "or script writes and no initial value sets"))
    return errors


# ---------------------------------------------------------------------------------------------------------
def expanded_size(doc: TreeDocument, tree_id: str) -> int:
    """Nodes of `tree_id` with its SubTrees expanded, counted without building (a recursion counts once)."""
    sizes: dict[str, int] = {}
    own: dict[str, tuple[int, list[str]]] = {}
    for tid, definition in doc.trees.items():
        elements = list(definition.element.children[0].iter())
        targets = [e.get("ID") or "" for e in elements if e.tag == "SubTree"]
        own[tid] = (len(elements), [t for t in targets if t in doc.trees])
    pending: list[tuple[str, bool]] = [(tree_id, False)]
    visiting: set[str] = set()
    while pending:   # post-order without recursion: a chain of thousands of trees is fine
        tid, children_done = pending.pop()
        if tid in sizes:
            continue
        count, targets = own[tid]
        if children_done:
            visiting.discard(tid)
            sizes[tid] = count + sum(sizes.get(t, 0) for t in targets)
            continue
        visiting.add(tid)
        pending.append((tid, True))
        pending.extend((t, False) for t in targets if t not in sizes and t not in visiting)
    return sizes[tree_id]


def _ensure_stack_for(levels: int) -> None:
    """Let Python recurse through a tree of `levels` levels: building, ticking and halting are recursive.

    Python's default of 1000 frames is less than a 256-level BT.CPP tree needs. Calls between Python
    functions do not use the C stack (CPython >= 3.11), so a higher limit costs only memory when used.
    """
    needed = levels * _FRAMES_PER_LEVEL + _FRAMES_BASE
    if sys.getrecursionlimit() < needed:
        sys.setrecursionlimit(needed)


def build_tree(doc: TreeDocument, registry: NodeRegistry, options: BuildOptions) -> Tree:
    """Check and instantiate the main tree of `doc`; raise `SourceErrors` listing every problem.

    An element with a pass-1 error does not stop the later passes: they run over the rest of the tree,
    skipping what depends on the broken element (its own pass-2 checks, the reads of its node, and the
    whole of pass 3 when a broken element may write keys nobody can know), so one `cell validate`
    lists a bad literal and an unwritten ``{key}`` together, without follow-on errors.
    """
    _ensure_stack_for(MAX_TOTAL_DEPTH)
    found = _check_definitions(doc, registry, options.device_roles)
    errors = list(found.errors)
    tree_id = options.tree_id or doc.main_tree()
    if tree_id not in doc.trees:
        errors.append(SourceError(doc.path, None, f"no <BehaviorTree ID=\"{tree_id}\"> in the file"))
        raise SourceErrors(errors)
    size = expanded_size(doc, tree_id)
    if size > MAX_NODES:
        # refused before pass 2 builds a hundred thousand nodes only to stop there
        element = doc.trees[tree_id].element
        errors.append(SourceError(element.source, element.line,
                                  f"with its SubTrees expanded the tree has more than {MAX_NODES} nodes ({size}; "
                                  "see docs/tree-format.md, limits)"))
        raise SourceErrors(errors)
    enums = dict(registry.enums)
    enums.update(options.context.enums)
    options.context.enums = enums
    if options.root_scope is not None:
        root_scope = options.root_scope
    else:
        root_scope = Blackboard(name="", enums=enums)
        root_scope.journal = new_journal()
    assert root_scope.journal is not None
    for key, value in options.initial.items():
        root_scope.set(key, value)
    builder = _Builder(doc, registry, options, broken=found.broken)
    root = builder.build(tree_id, root_scope)
    errors.extend(builder.errors)
    # Pass 3 needs the whole tree: after a pass-2 error (a part not instantiated) or a broken element
    # that may write unknown keys, its "nothing writes {key}" would be a follow-on error.
    if options.check_flow and root is not None and not builder.errors and not found.opaque:
        errors.extend(check_data_flow(builder.nodes, skip_reads=builder.broken_nodes))
    if errors or root is None:
        raise SourceErrors(errors)
    root_scope.journal.clear()
    return Tree(root=root, nodes=builder.nodes, blackboard=root_scope, scopes=builder.scopes, document=doc,
                tree_id=tree_id, context=options.context)


def is_library(doc: TreeDocument) -> bool:
    """A subtree library: several ``<BehaviorTree>`` and no ``main_tree_to_execute`` (trees/qc_subtrees.xml).
    BT.CPP registers such a file without complaint; other files include it or run one tree by ID."""
    return not doc.main_id and len(doc.trees) > 1


__all__ = ["STR", "BuildOptions", "DefinitionProblems", "NodeError", "build_tree", "check_data_flow",
           "check_definitions", "is_library"]
