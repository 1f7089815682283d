"""Turn a parsed script into nested Python closures, so running it does no parsing and little dispatch.

Each syntax node becomes one closure ``f(env) -> value`` specialised for its operator when the
script is compiled. The value rules (what converts to what) are in `cell.tree.script_values`; the
semantics they implement are listed in `cell.tree.script`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from cell.tree.script_env import ScriptEnv
from cell.tree.script_errors import ScriptRuntimeError
from cell.tree.script_parser import Assign, Binary, Compare, Literal, Name, Node, Ternary, Unary
from cell.tree.script_values import (
    NUMBER_TYPES,
    ValueFault,
    cast_bool,
    cast_int64,
    copy_into,
    normalize,
    parse_double_prefix,
    string_to_double,
    to_cpp_string,
    to_double,
    type_name,
)

__all__ = ["Evaluator", "build"]

Evaluator = Callable[[ScriptEnv], Any]

_PLAIN_TYPES = frozenset({int, float, bool, str, type(None)})
# BT.CPP compares doubles for equality within float's epsilon, absolutely (operators.hpp IsSame).
_EQ_EPS = 1.1920928955078125e-07
_TWO_63 = 2.0**63
_EXACT_INT = 2**53 - 1  # largest integer a double holds exactly
_INT64_MIN = -(2**63)


def _not_init(side: str, op: str) -> ValueFault:
    return ValueFault(f"The {side} operand of the operator [{op}] is not initialized")


# --- arithmetic on doubles -----------------------------------------------------------------------

def _div(a: float, b: float) -> float:
    """IEEE division, as C++ does it: x/0 is +-inf, 0/0 is NaN (BT.CPP raises nothing)."""
    if b == 0.0:
        if a == 0.0 or math.isnan(a):
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)
    return a / b


_ARITH: dict[str, Callable[[float, float], float]] = {
    "+": lambda a, b: a + b,
    "-": lambda a, b: a - b,
    "*": lambda a, b: a * b,
    "/": _div,
}
_BITWISE: dict[str, Callable[[int, int], int]] = {
    "&": lambda a, b: a & b,
    "|": lambda a, b: a | b,
    "^": lambda a, b: a ^ b,
}


# --- comparisons: written as BT.CPP's negated tests, so NaN behaves as it does there ------------

_NUM_TESTS: dict[str, Callable[[float, float], bool]] = {
    "==": lambda a, b: abs(a - b) <= _EQ_EPS,
    "!=": lambda a, b: not abs(a - b) <= _EQ_EPS,
    "<": lambda a, b: not a >= b,
    ">": lambda a, b: not a <= b,
    "<=": lambda a, b: not a > b,
    ">=": lambda a, b: not a < b,
}
_STR_TESTS: dict[str, Callable[[str, str], bool]] = {
    "==": lambda a, b: a == b,
    "!=": lambda a, b: a != b,
    "<": lambda a, b: a < b,
    ">": lambda a, b: a > b,
    "<=": lambda a, b: not a > b,
    ">=": lambda a, b: not a < b,
}


def _compare(op: str, left: Any, right: Any, env: ScriptEnv) -> bool:
    if left is None:
        raise _not_init("left", op)
    if right is None:
        raise _not_init("right", op)
    tl, tr = type(left), type(right)
    if tl in NUMBER_TYPES:
        if tr in NUMBER_TYPES:
            return _NUM_TESTS[op](to_double(left), to_double(right))
        if tr is str:
            return _NUM_TESTS[op](to_double(left), string_to_double(right, env.enums))
    elif tl is str:
        if tr is str:
            return _STR_TESTS[op](left, right)
        if tr in NUMBER_TYPES:
            return _NUM_TESTS[op](string_to_double(left, env.enums), to_double(right))
    raise ValueFault(f"Can't mix different types in Comparison. Left operand [{type_name(left)}] "
                     f"right operand [{type_name(right)}]")


def _build_compare(node: Compare) -> Evaluator:
    steps = [(op, build(operand), pos) for op, operand, pos in zip(node.ops, node.operands[1:], node.positions)]
    first = build(node.operands[0])
    if len(steps) == 1:
        op, second, pos = steps[0]
        test, str_test = _NUM_TESTS[op], _STR_TESTS[op]

        def compare_one(env: ScriptEnv) -> float:
            left = first(env)
            right = second(env)
            tl, tr = type(left), type(right)
            # The common cases inlined: plain numbers (ints that a double holds exactly compare the
            # same as their doubles), and two strings.
            if (tl is float or (tl is int and -_EXACT_INT <= left <= _EXACT_INT)) and (
                    tr is float or (tr is int and -_EXACT_INT <= right <= _EXACT_INT)):
                return 1.0 if test(left, right) else 0.0
            if tl is str and tr is str:
                return 1.0 if str_test(left, right) else 0.0
            try:
                return 1.0 if _compare(op, left, right, env) else 0.0
            except ValueFault as fault:
                raise ScriptRuntimeError(fault.message, pos) from None

        return compare_one

    def compare_chain(env: ScriptEnv) -> float:
        left = first(env)
        for op, operand, pos in steps:
            right = operand(env)  # later operands are not evaluated once one test fails
            try:
                if not _compare(op, left, right, env):
                    return 0.0
            except ValueFault as fault:
                raise ScriptRuntimeError(fault.message, pos) from None
            left = right
        return 1.0

    return compare_chain


# --- binary operators ----------------------------------------------------------------------------

def _binary_impl(op: str) -> Callable[[Any, Any], Any]:
    """The operator's value rule (BT.CPP operators.hpp ExprBinaryArithmetic), raising ValueFault."""

    def operands_ready(left: Any, right: Any) -> bool:
        """Check both are set; True when both are numbers (also checked: each converts to double)."""
        if left is None:
            raise _not_init("left", op)
        if right is None:
            raise _not_init("right", op)
        if type(left) in NUMBER_TYPES and type(right) in NUMBER_TYPES:
            to_double(left)
            to_double(right)
            return True
        return False

    if op in _ARITH:
        fn = _ARITH[op]

        def arith(left: Any, right: Any) -> Any:
            if operands_ready(left, right):
                return fn(to_double(left), to_double(right))
            if op == "+" and type(left) is str and type(right) is str:
                return left + right
            raise ValueFault("Operation not permitted")

        return arith
    if op in _BITWISE:
        bit = _BITWISE[op]

        def bitwise(left: Any, right: Any) -> Any:
            if not operands_ready(left, right):
                raise ValueFault("Operation not permitted")
            try:
                return float(bit(cast_int64(left), cast_int64(right)))
            except ValueFault:
                raise ValueFault("Binary operators are not allowed if one of the operands is not an "
                                 "integer") from None

        return bitwise
    if op in ("&&", "||"):
        both = op == "&&"

        def logical(left: Any, right: Any) -> Any:
            if type(left) is float and type(right) is float:  # e.g. two comparison results
                return 1.0 if ((left != 0.0 and right != 0.0) if both else (left != 0.0 or right != 0.0)) else 0.0
            if not operands_ready(left, right):
                raise ValueFault("Operation not permitted")
            try:
                lb, rb = cast_bool(left), cast_bool(right)
            except ValueFault:
                raise ValueFault("Logic operators are not allowed if one of the operands is not "
                                 "castable to bool") from None
            return 1.0 if ((lb and rb) if both else (lb or rb)) else 0.0

        return logical

    def concat(left: Any, right: Any) -> Any:
        if operands_ready(left, right):
            return None  # BT.CPP: ".." of two numbers falls through and yields an empty value
        if (type(left) is str or type(left) in NUMBER_TYPES) and (type(right) is str or type(right) in NUMBER_TYPES):
            return to_cpp_string(left) + to_cpp_string(right)
        raise ValueFault("Operation not permitted")

    return concat


def _build_binary(node: Binary) -> Evaluator:
    left_f, right_f, pos = build(node.left), build(node.right), node.pos
    impl = _binary_impl(node.op)
    fast = _ARITH.get(node.op)

    if fast is not None:
        def arith(env: ScriptEnv) -> Any:
            left = left_f(env)
            right = right_f(env)
            tl, tr = type(left), type(right)
            if (tl is float or (tl is int and -_EXACT_INT <= left <= _EXACT_INT)) and (
                    tr is float or (tr is int and -_EXACT_INT <= right <= _EXACT_INT)):
                return fast(float(left), float(right))
            try:
                return impl(left, right)
            except ValueFault as fault:
                raise ScriptRuntimeError(fault.message, pos) from None

        return arith

    def binary(env: ScriptEnv) -> Any:
        # Both sides are always evaluated, && and || included: BT.CPP does not short-circuit.
        left = left_f(env)
        right = right_f(env)
        try:
            return impl(left, right)
        except ValueFault as fault:
            raise ScriptRuntimeError(fault.message, pos) from None

    return binary


# --- unary operators, ternary --------------------------------------------------------------------

def _unary_impl(op: str, value: Any) -> Any:
    if type(value) in NUMBER_TYPES:
        rv = to_double(value)
        if op == "-":
            return -rv
        if op == "!":
            return 1.0 if rv == 0.0 else 0.0
        if rv > _TWO_63 or rv < -_TWO_63:
            raise ValueFault("Number out of range for bitwise operation")
        # C++'s double -> int64 cast truncates; NaN and 2^63 (let through by BT.CPP's bound)
        # give INT64_MIN on x86-64, which is what BT.CPP then complements.
        as_int = _INT64_MIN if (math.isnan(rv) or rv >= _TWO_63) else int(rv)
        return float(~as_int)
    if type(value) is str:
        raise ValueFault("Invalid operator for std::string")
    raise ValueFault("ExprUnaryArithmetic: undefined")


def _build_unary(node: Unary) -> Evaluator:
    operand, op, pos = build(node.operand), node.op, node.pos

    def unary(env: ScriptEnv) -> Any:
        value = operand(env)
        try:
            return _unary_impl(op, value)
        except ValueFault as fault:
            raise ScriptRuntimeError(fault.message, pos) from None

    return unary


def _truth_of_condition(value: Any) -> bool:
    """A ternary's condition as BT.CPP reads it: ``cast<double>() != 0`` (a string must spell a number)."""
    if type(value) in NUMBER_TYPES:
        return to_double(value) != 0.0
    if type(value) is str:
        return parse_double_prefix(value) != 0.0
    if value is None:
        raise ValueFault("Any::cast failed because it is empty")
    raise ValueFault(f"[Any::convert]: no known safe conversion between [{type_name(value)}] and [double]")


def _build_ternary(node: Ternary) -> Evaluator:
    cond, then, otherwise, pos = build(node.condition), build(node.then), build(node.otherwise), node.pos

    def ternary(env: ScriptEnv) -> Any:
        try:
            truth = _truth_of_condition(cond(env))
        except ValueFault as fault:
            raise ScriptRuntimeError(fault.message, pos) from None
        return then(env) if truth else otherwise(env)

    return ternary


# --- names and assignment ------------------------------------------------------------------------

def _build_name(node: Name) -> Evaluator:
    key, pos = node.key, node.pos

    def name(env: ScriptEnv) -> Any:
        enums = env.enums
        if key in enums:  # an enum name wins over a key of the same name, as in BT.CPP
            return float(enums[key])
        try:
            value = env.get(key)
        except KeyError:
            raise ScriptRuntimeError(f"Variable not found: {key}", pos) from None
        return value if type(value) in _PLAIN_TYPES else normalize(value)

    return name


def _read_entry(env: ScriptEnv, key: str) -> Any:
    """The entry's current value, or None when it has none or does not exist."""
    # contains() first: a KeyError raised and caught on every fresh ':=' would cost more than the lookup.
    return normalize(env.get(key)) if env.contains(key) else None


def _store(env: ScriptEnv, key: str, value: Any, pos: int) -> Any:
    try:
        env.set(key, value)
    except (TypeError, ValueError, KeyError) as exc:  # the scope refused it (e.g. its port type)
        raise ScriptRuntimeError(f"Error assigning a value to entry [{key}]: {exc}", pos) from exc
    return value


def _assigned_value(env: ScriptEnv, key: str, value: Any) -> Any:
    """What ``:=`` / ``=`` store: `value` converted to the type the entry already holds."""
    dst = _read_entry(env, key)
    if dst is None:
        return value
    if type(value) is str and type(dst) is not str:
        if type(dst) in NUMBER_TYPES:
            return copy_into(string_to_double(value, env.enums), dst)
        return value  # a non-scalar entry: the scope converts the string with its port type
    return copy_into(value, dst)


def _compound_value(env: ScriptEnv, key: str, op: str, value: Any) -> Any:
    """What ``+= -= *= /=`` store (BT.CPP ExprAssignment)."""
    dst = _read_entry(env, key)
    if dst is None:
        raise _not_init("left", op)
    if type(value) in NUMBER_TYPES:
        if type(dst) not in NUMBER_TYPES:
            raise ValueFault("This Assignment operator can't be used with a non-numeric type")
        result = _ARITH[op[0]](to_double(dst), to_double(value))
        return copy_into(result, dst)
    if type(value) is str:
        if op != "+=":
            raise ValueFault("Operator not supported for strings")
        return copy_into(to_cpp_string(dst) + value, dst)
    return dst  # BT.CPP leaves the entry as it is for any other right operand


def _build_assign(node: Assign) -> Evaluator:
    op, pos = node.op, node.pos
    if not isinstance(node.target, Name):
        def not_a_key(env: ScriptEnv) -> Any:
            raise ScriptRuntimeError("Assignment left operand not a blackboard entry", pos)

        return not_a_key
    key = node.target.key
    rhs = build(node.value)

    def assign(env: ScriptEnv) -> Any:
        if op != ":=" and not env.contains(key):
            raise ScriptRuntimeError(
                f"The blackboard entry [{key}] doesn't exist, yet. If you want to create a new one, "
                "use the operator [:=] instead of [=]", pos)
        value = rhs(env)
        try:
            if value is None:
                raise _not_init("right", op)
            if op == ":=" or op == "=":
                new = _assigned_value(env, key, value)
            else:
                new = _compound_value(env, key, op, value)
        except ValueFault as fault:
            raise ScriptRuntimeError(f"Error assigning a value to entry [{key}]: {fault.message}", pos) from None
        return _store(env, key, new, pos)

    return assign


def build(node: Node) -> Evaluator:
    """The closure that evaluates `node`."""
    if isinstance(node, Literal):
        constant = node.value

        def literal(env: ScriptEnv) -> Any:
            return constant

        return literal
    if isinstance(node, Name):
        return _build_name(node)
    if isinstance(node, Compare):
        return _build_compare(node)
    if isinstance(node, Binary):
        return _build_binary(node)
    if isinstance(node, Unary):
        return _build_unary(node)
    if isinstance(node, Ternary):
        return _build_ternary(node)
    return _build_assign(node)
