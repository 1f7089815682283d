"""Property tests of the tree-script language.

1. Any text either compiles or raises ScriptSyntaxError, and a compiled script either runs or raises
   ScriptRuntimeError: nothing else escapes, whatever the input.
2. Random expression trees rendered with the fewest parentheses the grammar needs evaluate to what
   an evaluator written here, directly over the tree, says BehaviorTree.CPP computes (value or
   error), and to the same as the fully parenthesised rendering.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from script_kit import DictEnv

from cell.tree.script import ScriptRuntimeError, ScriptSyntaxError, compile_script

ENV_VALUES: dict[str, Any] = {"i": 3, "j": 0, "k": 1, "f": 2.5, "z": 0.0, "t": True, "s": "3", "w": "a"}
ENUMS = {"RED": 1, "BLUE": 3}


# --- 1: arbitrary text ---------------------------------------------------------------------------

SCRIPT_CHARS = "0123456789xXeE.+-*/&|^~!<>=:?();'@_ \n\tabciftrue"
TOKENS = ["1", "0x1F", "2.5", "1e3", "'s'", "'3'", "true", "false", "i", "f", "s", "@r", "RED", "missing",
          "+", "-", "*", "/", "..", "&", "|", "^", "~", "!", "&&", "||", "==", "!=", "<", "<=", ">", ">=",
          ":=", "=", "+=", "-=", "*=", "/=", "?", ":", "(", ")", ";", "\n"]
any_text = st.one_of(
    st.text(max_size=60),
    st.text(alphabet=SCRIPT_CHARS, max_size=60),
    st.lists(st.sampled_from(TOKENS), max_size=25).map(" ".join),
    st.lists(st.sampled_from(TOKENS), max_size=25).map("".join),
)


@settings(max_examples=600, deadline=None)
@given(any_text)
def test_any_text_compiles_or_raises_a_syntax_error_and_runs_or_raises_a_runtime_error(text: str) -> None:
    try:
        script = compile_script(text)
    except ScriptSyntaxError as err:
        assert err.column is None or 0 <= err.column <= len(text)
        return
    for as_condition in (False, True):
        env = DictEnv(ENV_VALUES | {"@r": 2, "e": None}, ENUMS)
        try:
            result = script.run_bool(env) if as_condition else script.run(env)
        except ScriptRuntimeError as err:
            assert err.column is None or 0 <= err.column <= len(text)
            continue
        if as_condition:
            assert type(result) is bool
    assert all(key in text for key in script.keys_read | script.keys_written)


# --- 2: expression trees against a reference evaluator -------------------------------------------
# A tree is a tuple: ("lit", text, value) | ("var", name) | ("un", op, x) | ("bin", op, x, y)
# | ("cmp", (op, ...), (x, y, ...)) | ("tern", c, a, b).

BIN_PREC = {"||": 6, "&&": 8, "|": 12, "^": 12, "&": 14, "+": 16, "-": 16, "..": 16, "*": 18, "/": 18}
CMP_PREC, TERN_PREC, UNARY_PREC, ATOM_PREC = 10, 4, 20, 100


def render(node: tuple[Any, ...], full: bool = False) -> tuple[str, int]:
    """The text of `node` and its precedence; `full` parenthesises every operation."""
    kind = node[0]
    if kind == "lit":
        return node[1], ATOM_PREC
    if kind == "var":
        return node[1], ATOM_PREC

    def sub(child: tuple[Any, ...], needs_parens: bool) -> str:
        text, _ = render(child, full)
        return f"({text})" if needs_parens or (full and child[0] not in ("lit", "var")) else text

    if kind == "un":
        return node[1] + sub(node[2], render(node[2])[1] < UNARY_PREC), UNARY_PREC
    if kind == "bin":
        prec = BIN_PREC[node[1]]
        # Left-associative: a same-level operator needs parentheses on the right only.
        left = sub(node[2], render(node[2])[1] < prec)
        right = sub(node[3], render(node[3])[1] <= prec)
        return f"{left} {node[1]} {right}", prec
    if kind == "cmp":
        parts = [sub(node[2][0], render(node[2][0])[1] <= CMP_PREC)]
        for op, operand in zip(node[1], node[2][1:]):
            parts += [op, sub(operand, render(operand)[1] <= CMP_PREC)]
        return " ".join(parts), CMP_PREC
    # Ternary: the condition is parenthesised when it is itself a ternary; then- and else-branches
    # take any expression (below assignment) as they are.
    cond = sub(node[1], render(node[1])[1] <= TERN_PREC)
    return f"{cond} ? {sub(node[2], False)} : {sub(node[3], False)}", TERN_PREC


def variables(node: tuple[Any, ...]) -> set[str]:
    if node[0] == "var":
        return {node[1]}
    if node[0] == "lit":
        return set()
    children: list[tuple[Any, ...]] = []
    for part in node[1:]:
        if isinstance(part, tuple) and part and isinstance(part[0], tuple):
            children += part
        elif isinstance(part, tuple) and part and part[0] in ("lit", "var", "un", "bin", "cmp", "tern"):
            children.append(part)
    return set().union(*(variables(c) for c in children))


class RefError(Exception):
    """BehaviorTree.CPP would throw here."""


STRINGS = ["3", "2.5", "4x", "0", "-1e1", "a", "b", "", "true", "inf", "nan"]
EPS = 1.1920928955078125e-07  # std::numeric_limits<float>::epsilon()


def is_num(v: Any) -> bool:
    return type(v) in (int, float, bool)


def text_as_number(s: str, in_comparison: bool) -> float:
    if in_comparison and s in ("true", "false"):
        return 1.0 if s == "true" else 0.0
    if in_comparison and s in ENUMS:
        return float(ENUMS[s])
    return leading_number(s)


def leading_number(s: str) -> float:
    """What std::from_chars(double) reads at the start of `s`: [-]digits[.digits][e[+-]digits], inf, nan."""
    digits = "0123456789"
    i = 1 if s.startswith("-") else 0
    sign = -1.0 if i else 1.0
    rest = s[i:].lower()
    if rest.startswith("inf"):
        return sign * math.inf
    if rest.startswith("nan"):
        return math.nan
    j = i
    while j < len(s) and s[j] in digits:
        j += 1
    whole = j - i
    if j < len(s) and s[j] == ".":
        j += 1
        while j < len(s) and s[j] in digits:
            j += 1
    if whole == 0 and j - i <= 1:
        raise RefError(f"{s!r} does not start with a number")
    k = j
    if k < len(s) and s[k] in "eE":
        k += 1
        if k < len(s) and s[k] in "+-":
            k += 1
        if k < len(s) and s[k] in digits:
            while k < len(s) and s[k] in digits:
                k += 1
            j = k
    value = float(s[:j])
    if math.isinf(value):
        raise RefError("out of range")
    return value


def bool_of(v: Any) -> bool:
    if type(v) is float:
        return v != 0.0
    if v in (0, 1):
        return bool(v)
    raise RefError("int not 0/1")


def as_text(v: Any) -> str:
    return v if type(v) is str else (f"{v:f}" if type(v) is float else str(int(v)))


def num_test(op: str, a: float, b: float) -> bool:
    # As BehaviorTree.CPP writes them: each test is the negation of its opposite.
    return {"==": abs(a - b) <= EPS, "!=": not abs(a - b) <= EPS, "<": not a >= b, ">": not a <= b,
            "<=": not a > b, ">=": not a < b}[op]


def str_test(op: str, a: str, b: str) -> bool:
    return {"==": a == b, "!=": a != b, "<": a < b, ">": a > b, "<=": a <= b, ">=": a >= b}[op]


def integral(v: Any) -> int:
    x = float(v)
    if not (math.isfinite(x) and x.is_integer() and -(2.0**63) <= x < 2.0**63):
        raise RefError("not an integer")
    return int(x)


def reference(node: tuple[Any, ...], env: Mapping[str, Any]) -> Any:
    kind = node[0]
    if kind == "lit":
        return node[2]
    if kind == "var":
        if node[1] in ENUMS:
            return float(ENUMS[node[1]])
        if node[1] not in env:
            raise RefError("unknown key")
        return env[node[1]]
    if kind == "un":
        v = reference(node[2], env)
        if not is_num(v):
            raise RefError("unary on non-number")
        x = float(v)
        if node[1] == "-":
            return -x
        if node[1] == "!":
            return 0.0 if x != 0.0 else 1.0
        if x > 2.0**63 or x < -(2.0**63):
            raise RefError("out of range")
        return float(~(-(2**63) if (math.isnan(x) or x == 2.0**63) else math.trunc(x)))
    if kind == "bin":
        op = node[1]
        a, b = reference(node[2], env), reference(node[3], env)  # never short-circuited
        if a is None or b is None:
            raise RefError("no value")
        if is_num(a) and is_num(b):
            if op in ("+", "-", "*", "/"):
                with np.errstate(all="ignore"):
                    x, y = np.float64(a), np.float64(b)
                    return float({"+": x + y, "-": x - y, "*": x * y, "/": x / y}[op])
            if op in ("&", "|", "^"):
                p, q = integral(a), integral(b)
                return float({"&": p & q, "|": p | q, "^": p ^ q}[op])
            if op in ("&&", "||"):
                p_, q_ = bool_of(a), bool_of(b)
                return 1.0 if ((p_ and q_) if op == "&&" else (p_ or q_)) else 0.0
            return None  # ".." of two numbers: no value
        if op == "+" and type(a) is str and type(b) is str:
            return a + b
        if op == ".." and (type(a) is str or is_num(a)) and (type(b) is str or is_num(b)):
            return as_text(a) + as_text(b)
        raise RefError("operation not permitted")
    if kind == "cmp":
        left = reference(node[2][0], env)
        for op, operand in zip(node[1], node[2][1:]):
            right = reference(operand, env)
            if left is None or right is None:
                raise RefError("no value")
            if is_num(left) and is_num(right):
                ok = num_test(op, float(left), float(right))
            elif type(left) is str and type(right) is str:
                ok = str_test(op, left, right)
            elif type(left) is str and is_num(right):
                ok = num_test(op, text_as_number(left, True), float(right))
            elif is_num(left) and type(right) is str:
                ok = num_test(op, float(left), text_as_number(right, True))
            else:
                raise RefError("mixed types")
            if not ok:
                return 0.0
            left = right
        return 1.0
    cond = reference(node[1], env)
    if cond is None:
        raise RefError("no value")
    truth = float(cond) != 0.0 if is_num(cond) else text_as_number(cond, False) != 0.0
    return reference(node[2] if truth else node[3], env)


ints = st.integers(0, 20).flatmap(lambda n: st.sampled_from([("lit", str(n), n), ("lit", f"0x{n:X}", n)]))
reals = st.sampled_from(["0.5", "2.5", "1e1", "3.0", "0.0", "1.25e-1", "7.75"]).map(lambda t: ("lit", t, float(t)))
bools = st.sampled_from([("lit", "true", 1.0), ("lit", "false", 0.0)])
strings = st.sampled_from(STRINGS).map(lambda s: ("lit", f"'{s}'", s))
names = st.sampled_from([*sorted(ENV_VALUES), "missing", "RED"]).map(lambda n: ("var", n))


def operations(children: st.SearchStrategy[tuple[Any, ...]], binary_ops: list[str],
               unary_ops: list[str]) -> st.SearchStrategy[tuple[Any, ...]]:
    cmp_ops = st.sampled_from(["==", "!=", "<", ">", "<=", ">="])
    return st.one_of(
        st.tuples(st.just("un"), st.sampled_from(unary_ops), children),
        st.tuples(st.just("bin"), st.sampled_from(binary_ops), children, children),
        st.tuples(children, st.lists(st.tuples(cmp_ops, children), min_size=1, max_size=3)).map(
            lambda fr: ("cmp", tuple(op for op, _ in fr[1]), (fr[0], *(c for _, c in fr[1])))),
        st.tuples(st.just("tern"), children, children, children),
    )


any_expr = st.recursive(
    st.one_of(ints, reals, bools, strings, names),
    lambda c: operations(c, list(BIN_PREC), ["-", "!", "~"]),
    max_leaves=14,
)
# Doubles only, so && || and comparisons mostly yield values rather than type errors.
numeric_expr = st.recursive(
    st.one_of(reals, bools, st.sampled_from([("var", "f"), ("var", "z")])),
    lambda c: operations(c, ["+", "-", "*", "/", "&&", "||"], ["-", "!"]),
    max_leaves=14,
)


def same(a: Any, b: Any) -> bool:
    if type(a) is float and type(b) is float and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


def check_against_reference(tree: tuple[Any, ...]) -> None:
    minimal, _ = render(tree)
    full, _ = render(tree, full=True)
    try:
        expected: Any = reference(tree, ENV_VALUES)
        failed = False
    except RefError:
        failed = True
    for text in (minimal, full):
        script = compile_script(text)
        assert script.keys_read == variables(tree), text
        assert script.keys_written == frozenset()
        env = DictEnv(ENV_VALUES, ENUMS)
        if failed:
            try:
                got = script.run(env)
            except ScriptRuntimeError:
                continue
            raise AssertionError(f"{text!r} gave {got!r}; BehaviorTree.CPP throws")
        got = script.run(env)
        assert same(got, expected), f"{text!r}: got {got!r}, expected {expected!r}"
        assert env.values == ENV_VALUES


@settings(max_examples=500, deadline=None)
@given(any_expr)
def test_expression_trees_evaluate_as_the_reference(tree: tuple[Any, ...]) -> None:
    check_against_reference(tree)


@settings(max_examples=300, deadline=None)
@given(numeric_expr)
def test_numeric_expression_trees_evaluate_as_the_reference(tree: tuple[Any, ...]) -> None:
    check_against_reference(tree)


def test_rendering_uses_minimal_parentheses() -> None:
    # The renderer itself, on trees whose text is known: what the properties above rely on.
    one, two, three = ("lit", "1", 1), ("lit", "2", 2), ("lit", "3", 3)
    assert render(("bin", "-", ("bin", "-", one, two), three))[0] == "1 - 2 - 3"
    assert render(("bin", "-", one, ("bin", "-", two, three)))[0] == "1 - (2 - 3)"
    assert render(("bin", "*", ("bin", "+", one, two), three))[0] == "(1 + 2) * 3"
    assert render(("un", "-", ("bin", "+", one, two)))[0] == "-(1 + 2)"
    assert render(("cmp", ("<",), (("cmp", ("<",), (one, two)), three)))[0] == "(1 < 2) < 3"
    assert render(("tern", ("tern", one, two, three), one, ("tern", two, three, one)))[0] == "(1 ? 2 : 3) ? 1 : 2 ? 3 : 1"
