"""BehaviorTree.CPP 4.x's script language, for Script, ScriptCondition, Precondition and ``_skipIf`` & co.

Compile a script once when the tree loads (`compile_script`, which raises `ScriptSyntaxError`), run
it on every tick (`Script.run`, which raises `ScriptRuntimeError`). The semantics follow
BehaviorTree.CPP 4.10.0 (its ``scripting/operators.hpp``, ``script_parser.cpp`` and
``script_tokenizer.cpp``); this is our own parser and evaluator, never Python ``eval``.

Syntax
    Statements are expressions, separated by ``;`` or just by white space (newlines too, ``&#10;``
    in XML); extra ``;`` between and after statements are fine, but not before the first one. The
    result of a script is the value of its last statement. An empty or blank script is a syntax
    error ("Empty Script"), as BT.CPP refuses it when the tree is created. Operators, loosest first:
    ``:= = += -= *= /=`` (right operand a whole expression), ``? :``, ``||``, ``&&``, comparisons
    ``== != < > <= >=`` (chainable: ``1 < x < 3``), ``| ^``, ``&``, ``+ - ..``, ``* /``, prefix
    ``- ! ~``; all binary levels left-associative (so ``'a' .. 1 + 2`` is ``('a' .. 1) + 2``);
    parentheses group. Literals: integers (``42``), hex (``0x1F``), reals (``3.14``, ``1e3``; not
    ``.5`` nor ``5.``), strings in single quotes with no escapes, ``true``/``false``. ``-1`` is unary
    minus on 1, so ``A!=-1`` works (BT.CPP issue 832). Identifiers are ASCII letters, digits and
    ``_``; ``@key`` names the root blackboard and is passed to the environment as written.

Values (Python stands for BT.CPP's ``Any``: int for int64, bool for bool, which BT.CPP also keeps
as an integer, float for double, str, None for an entry with no value, anything else opaque)
    Literals: integers are ints (beyond int64 they read as 0: BT.CPP's ``from_chars`` fails and
    leaves 0), reals floats, ``true``/``false`` the floats 1.0/0.0. An identifier is first looked
    up in the enum table (its value, as a float), then in the blackboard; an unknown key is a
    runtime error. Every operator yields what BT.CPP computes, so numbers come out as floats:
    ``2 + 3`` is 5.0, ``7 / 2`` is 3.5, ``-3`` is -3.0, a comparison or ``&& || !`` gives 1.0 or
    0.0. We store those floats as BT.CPP stores its doubles, not as Python bools; numerically they
    are the same, and a later assignment converts to the entry's type the way BT.CPP does.

Operators
    ``+ - * /`` need two numbers (``+`` also joins two strings); arithmetic is in doubles and
    division by zero gives inf or NaN, not an error. ``& | ^`` need integral numbers (3.0 is fine,
    3.5 is an error). ``&& ||`` need numbers castable to bool: a double is true when non-zero, an
    integer must be 0 or 1 (``2 && 1`` is an error, ``2.0 && 1`` is not); both sides are always
    evaluated, there is no short-circuit. ``!`` and ``-`` take any number, ``~`` truncates to int64
    (``~3.7`` is -4.0). Integers beyond 2^53 take part in none of these: BT.CPP refuses to convert
    them to double with a loss of precision. ``..`` joins strings and numbers as text (integers as
    ``42``, doubles as C's ``%f`` writes them, ``3.500000``); ``..`` of two numbers yields no value
    (BT.CPP's quirk), which fails when used.

    Comparisons: two numbers compare as doubles, ``==`` within 1.19e-7 (float epsilon, absolute);
    two strings compare byte-wise; a string against a number is read as a number: ``'true'`` and
    ``'false'`` are 1 and 0, an enum name is its value, otherwise the leading number of the text
    counts (``'3'``, ``'3abc'``, ``'.5'``, ``'inf'``, ``'nan'``; not ``' 3'`` nor ``'+3'``), and a
    string that does not start with a number is an error, as is comparing any other mix of types.
    Each test is BT.CPP's negation of its opposite (``a < b`` is "not a >= b"), so NaN is "less"
    than anything and equal to nothing, and ``inf == inf`` is false (inf - inf is NaN). A chain
    stops at its first false test without evaluating the rest. ``c ? a : b`` reads ``c`` as a
    double (a string must start with a number: ``'abc' ? 1 : 2`` and ``'true' ? 1 : 2`` are errors)
    and evaluates only the branch taken. Conditions (`Script.run_bool`) cast the result to bool as
    ``&&`` does: an integer other than 0/1, a string, no value or an opaque value is an error.

Assignment
    ``key := v`` creates the entry or overwrites it; ``key = v`` overwrites an existing entry and is
    an error (before ``v`` is evaluated) when there is none. Once an entry holds a value it keeps
    its type: a number assigned to an int entry must be integral (``x := 3; x = 3.5`` is an error;
    ``x := 3; x = 4.0`` stores 4), an int assigned to a float entry becomes a float, a string
    assigned to a number entry is read as a number as in comparisons (so a string holding an enum
    name works), a number assigned to a string entry is an error, an opaque entry takes only a value
    of its own type. A string assigned to an entry with no value or an opaque value is passed to
    the environment as it is: the scope converts it with the port's type (BT.CPP's per-entry string
    converter) or refuses it. ``+= -= *= /=`` need an existing entry with a value and compute in
    doubles, converted back to the entry's type (``x := 6; x /= 4`` fails: 1.5 is no int);
    ``s += 'txt'`` appends to a string entry. Assigning to what is not a key (``1 := 2``) compiles
    and fails when run, as in BT.CPP. An assignment's value is the value stored.

Where we differ from BT.CPP, on purpose
    - A failing ``x := expr`` creates nothing; BT.CPP creates ``x`` empty before it evaluates ``expr``
      and leaves it behind.
    - An integer stored into a boolean entry must be 0 or 1 (BT.CPP stores it and fails on the next
      read as bool).
    - A string stored into a number entry keeps the entry's type (int, float or bool), as BT.CPP
      does for port-typed entries; for script-created ints BT.CPP would switch the entry to double.
    - A failing ``env.set`` (TypeError, ValueError, KeyError: the scope refusing a value for its
      port type) becomes a `ScriptRuntimeError` at the assignment's column.
    - Columns count characters, BT.CPP's positions count bytes; they differ only after non-ASCII text.
    - Nesting is limited to 100 levels (a run of 100 operators such as ``a + b + ...`` counts as
      100 levels), to stay clear of Python's recursion limit; BT.CPP has no limit. Deeper is a
      syntax error.

`keys_read` is every identifier read as a value (enum names included: the compiler does not know
the enum table, filter with it) plus the targets of compound assignments; `keys_written` every
assignment target. Both include ``@`` where written. Errors carry `message` and `column`.
"""

from __future__ import annotations

from typing import Any

from cell.tree.script_env import ScriptEnv
from cell.tree.script_errors import ScriptError, ScriptRuntimeError, ScriptSyntaxError
from cell.tree.script_eval import Evaluator, build
from cell.tree.script_parser import Assign, Binary, Compare, Name, Node, Ternary, Unary, parse_statements
from cell.tree.script_values import ValueFault, cast_bool

__all__ = ["Script", "ScriptEnv", "ScriptError", "ScriptRuntimeError", "ScriptSyntaxError", "compile_script"]


def _collect_keys(node: Node, read: set[str], written: set[str]) -> None:
    if isinstance(node, Name):
        read.add(node.key)
    elif isinstance(node, Assign):
        if isinstance(node.target, Name):
            written.add(node.target.key)
            if node.op not in (":=", "="):
                read.add(node.target.key)
        else:
            _collect_keys(node.target, read, written)
        _collect_keys(node.value, read, written)
    elif isinstance(node, Unary):
        _collect_keys(node.operand, read, written)
    elif isinstance(node, Binary):
        _collect_keys(node.left, read, written)
        _collect_keys(node.right, read, written)
    elif isinstance(node, Compare):
        for operand in node.operands:
            _collect_keys(operand, read, written)
    elif isinstance(node, Ternary):
        for part in (node.condition, node.then, node.otherwise):
            _collect_keys(part, read, written)


class Script:
    """A compiled script: run it as many times as needed against a blackboard scope."""

    __slots__ = ("_evaluators", "_last", "_last_column", "keys_read", "keys_written", "source")

    def __init__(self, source: str, statements: list[Node]) -> None:
        self.source = source
        read: set[str] = set()
        written: set[str] = set()
        for statement in statements:
            _collect_keys(statement, read, written)
        self.keys_read: frozenset[str] = frozenset(read)
        self.keys_written: frozenset[str] = frozenset(written)
        evaluators = [build(s) for s in statements]
        self._evaluators: tuple[Evaluator, ...] = tuple(evaluators[:-1])
        self._last: Evaluator = evaluators[-1]
        last = statements[-1]
        self._last_column = last.positions[0] if isinstance(last, Compare) else last.pos

    def __repr__(self) -> str:
        return f"Script({self.source!r})"

    def run(self, env: ScriptEnv) -> Any:
        """Execute every statement in order; the last one's value (None: no value, see module doc)."""
        try:
            for evaluate in self._evaluators:
                evaluate(env)
            return self._last(env)
        except RecursionError:  # only when called from a very deep stack: the nesting is bounded
            raise ScriptRuntimeError("script too deeply nested for the current stack") from None

    def run_bool(self, env: ScriptEnv) -> bool:
        """Run as a condition: the result cast to bool the way BT.CPP casts it (see module doc)."""
        result = self.run(env)
        if type(result) is float:
            return result != 0.0
        try:
            return cast_bool(result)
        except ValueFault as fault:
            raise ScriptRuntimeError(f"the script's result can't be used as a condition: {fault.message}",
                                     self._last_column) from None


def compile_script(source: str) -> Script:
    """Parse `source` once (at tree load time); raises `ScriptSyntaxError` for anything that is not a script."""
    try:
        statements = parse_statements(source)
        if not statements:
            raise ScriptSyntaxError("Empty Script", 0)
        return Script(source, statements)
    except RecursionError:  # only when called from a very deep stack: the nesting is bounded
        raise ScriptSyntaxError("script too deeply nested for the current stack") from None
