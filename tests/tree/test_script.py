"""Conformance of our tree-script language with BehaviorTree.CPP 4.10.0.

Written from BT.CPP's scripting semantics (operators.hpp, script_parser.cpp, script_tokenizer.cpp)
and from what its own tests/script_parser_test.cpp asserts, case by case, in our own words.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from script_kit import DictEnv

from cell.tree.script import (
    Script,
    ScriptError,
    ScriptRuntimeError,
    ScriptSyntaxError,
    compile_script,
)


def run(source: str, env: DictEnv | None = None) -> Any:
    return compile_script(source).run(env if env is not None else DictEnv())


def runtime_error(source: str, env: DictEnv | None = None) -> ScriptRuntimeError:
    script = compile_script(source)
    with pytest.raises(ScriptRuntimeError) as info:
        script.run(env if env is not None else DictEnv())
    return info.value


def syntax_error(source: str) -> ScriptSyntaxError:
    with pytest.raises(ScriptSyntaxError) as info:
        compile_script(source)
    return info.value


def same(a: Any, b: Any) -> bool:
    """Equal value and equal Python type (BT.CPP's int64 vs double matters for later conversions)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and a == b


# --- literals ------------------------------------------------------------------------------------

@pytest.mark.parametrize(("source", "expected"), [
    ("628", 628),
    ("-628", -628.0),            # unary minus: a double, as every operator result
    ("0x100", 256),
    ("0X100", 256),
    ("0x1F", 31),
    ("0xff", 255),
    ("007", 7),
    ("3.14", 3.14),
    ("-3.14", -3.14),
    ("3.14e2", 314.0),
    ("3.14e-2", 0.0314),
    ("3e2", 300.0),
    ("3E+2", 300.0),
    ("3e-2", 0.03),
    ("'hello world '", "hello world "),
    ("''", ""),
    ("'a;b:=c'", "a;b:=c"),      # no statement or operator inside quotes
    ("true", 1.0),
    ("false", 0.0),
    ("9223372036854775807", 2**63 - 1),
    ("9223372036854775808", 0),  # beyond int64: BT.CPP's from_chars leaves 0
    ("0xFFFFFFFFFFFFFFFF", 0),
])
def test_literal_values(source: str, expected: Any) -> None:
    assert same(run(source), expected)


@pytest.mark.parametrize(("source", "column"), [
    ("0X100g", 0), ("0X100.", 0), ("3foo", 0), ("65.", 0), ("65.43foo", 0), ("'hello", 0),
    ("0x", 0), ("0xG", 0), ("3e", 0), ("3e+", 0), (".5", 0), ("1.e3", 0), ("3@", 0),
    ("1e999", 0), ("1e-999", 0), ("x := 3foo", 5), ("a + #", 4), ("a $ b", 2), ("1.2.3", 3),
    ("a := 'open", 5),
])
def test_malformed_literals_and_characters_are_syntax_errors(source: str, column: int) -> None:
    assert syntax_error(source).column == column


def test_true_in_quotes_is_a_string() -> None:
    assert run(" 'true' ") == "true"


# --- statements ----------------------------------------------------------------------------------

@pytest.mark.parametrize("source", ["", "   ", "\t\n\r"])
def test_empty_script_is_a_syntax_error(source: str) -> None:
    assert syntax_error(source).message == "Empty Script"


def test_statements_separated_by_semicolons_newlines_or_nothing() -> None:
    env = DictEnv()
    assert run("a:=1;;; b:=2;;", env) == 2
    assert env.values == {"a": 1, "b": 2}
    assert run("A:=5;\nB:=6", env) == 6          # &#10; in the XML attribute
    assert run("C:=7\r\nD:=8\n", env) == 8       # a newline alone separates, as any white space
    assert run("E:=9 F:=10", env) == 10
    assert (env.values["A"], env.values["B"], env.values["C"], env.values["E"]) == (5, 6, 7, 9)


def test_the_last_statement_is_the_result() -> None:
    assert same(run("a:=10; b:=20; a+b"), 30.0)


@pytest.mark.parametrize(("source", "column"), [(";a:=1", 0), ("a:=1; ; ;)", 9), ("(1", 2), ("1 +", 3),
                                                  ("1 ? 2", 5), ("a := ", 5), (")", 0), ("1 2 )", 4)])
def test_misplaced_tokens_are_syntax_errors(source: str, column: int) -> None:
    assert syntax_error(source).column == column


def test_assignment_after_a_ternary_else_branch_is_a_syntax_error() -> None:
    # The else-branch binds tighter than assignment, and a ternary takes no assignment after it.
    syntax_error("c ? a : b := 3")


# --- names, enums, @root keys --------------------------------------------------------------------

def test_unknown_key_is_a_runtime_error_with_its_column() -> None:
    script = compile_script("1 + foo")  # compiles: foo may exist when it runs
    with pytest.raises(ScriptRuntimeError) as info:
        script.run(DictEnv())
    assert info.value.column == 4
    assert "foo" in info.value.message
    assert script.run(DictEnv({"foo": 2})) == 3.0


def test_enum_names_read_as_their_value_and_win_over_keys() -> None:
    env = DictEnv({"RED": 99}, enums={"RED": 1, "BLUE": 3, "GREEN": 5})
    run("A:=RED; B:=RED; C:=BLUE", env)
    assert same(env.values["A"], 1.0)
    assert run("A==B", env) == 1.0
    assert run("A!=C", env) == 1.0
    assert run("RED", env) == 1.0
    assert same(run("THE_ANSWER := GREEN; THE_ANSWER", env), 5.0)


def test_root_keys_pass_through_with_their_at_sign() -> None:
    env = DictEnv()
    script = compile_script(" @var3:=3; @var3 + 1 ")
    assert script.run(env) == 4.0
    assert env.values == {"@var3": 3}
    assert script.keys_written == {"@var3"}
    # '@' only starts a name: "a@b" is two statements, "a" then "@b".
    assert run("a@b", DictEnv({"a": 1, "@b": 2})) == 2


# --- assignment ----------------------------------------------------------------------------------

def test_create_assign_then_overwrite() -> None:
    env = DictEnv()
    assert same(run("x:= 3; y:=5; x+y", env), 8.0)
    assert env.values == {"x": 3, "y": 5}
    assert same(run("x := 4", env), 4)
    assert same(run("x = 6", env), 6)


def test_assign_existing_requires_the_entry() -> None:
    env = DictEnv({"a": 1})
    err = runtime_error("new_var=69", env)
    assert err.column == 7
    assert "new_var" in err.message and ":=" in err.message
    assert "new_var" not in env.values
    # The entry is checked before the value: the unknown key on the right is not what is reported.
    assert "new_var" in runtime_error("new_var = unknown", env).message
    for op in ("+=", "-=", "*=", "/="):
        assert "doesn't exist" in runtime_error(f"nothing {op} 1", env).message


def test_entry_keeps_its_type_once_it_holds_a_value() -> None:
    env = DictEnv()
    run("x:=3; f:=1.5; A:='hello'; b:=true", env)
    assert same(run("x = 4.0", env), 4)          # an integral double fits an int entry
    assert same(run("x = '7'", env), 7)          # a string spelling a number is read as one
    runtime_error("x = 3.5", env)
    runtime_error("x = A", env)
    runtime_error("x = 'msg'", env)
    runtime_error("A = 1.0", env)                # no number into a string entry
    assert same(run("A = ' world'", env), " world")
    assert same(run("f = 2", env), 2.0)          # an int into a double entry becomes a double
    assert same(run("b = false", env), 0.0)      # `true` is the double 1.0, so b is a double
    assert env.values == {"x": 7, "f": 2.0, "A": " world", "b": 0.0}


def test_string_into_a_number_entry_reads_enums_and_booleans() -> None:
    env = DictEnv({"fault_status": 0.0, "trigger": "LOW_BATTERY", "n": 1},
                  enums={"NO_FAULT": 0, "LOW_BATTERY": 2})
    assert same(run("fault_status = trigger", env), 2.0)
    assert same(run("n = 'true'", env), 1)


def test_boolean_entries_take_zero_or_one() -> None:
    env = DictEnv({"flag": True})
    assert run("flag = 0", env) is False
    assert run("flag := 1.0", env) is True
    assert run("flag = 'false'", env) is False
    runtime_error("flag = 2", env)
    runtime_error("flag = 'yes'", env)


def test_empty_entry_takes_any_value_but_cannot_be_used() -> None:
    env = DictEnv({"x": None})  # a declared port that nothing wrote yet
    for source in ("x < 0", "x == 0", "x > 0", "x + 1", "x += 1", "x && 1", "1 .. x"):
        assert "not initialized" in runtime_error(source, env).message
    runtime_error("-x", env)
    runtime_error("x ? 1 : 2", env)
    assert run("x", env) is None
    assert same(run("x = 'text'", env), "text")


def test_compound_assignment() -> None:
    env = DictEnv()
    run("x:=3", env)
    assert same(run("x+=1", env), 4)
    assert same(run("x += 1", env), 5)
    assert same(run("x-=1", env), 4)
    assert same(run("x -= 1", env), 3)
    assert same(run("x*=2", env), 6)
    assert same(run("-x", env), -6.0)
    assert same(run("x/=2", env), 3)
    runtime_error("x /= 2", env)                 # 1.5 does not fit the int entry
    assert env.values["x"] == 3
    run("f := 1.0; f /= 4", env)
    assert same(env.values["f"], 0.25)
    run("s := 'ab'; s += 'cd'", env)
    assert env.values["s"] == "abcd"
    runtime_error("s -= 'cd'", env)
    runtime_error("s += 1", env)                 # a number onto a string entry
    runtime_error("x += 'a'", env)               # text onto a number entry cannot be stored back


def test_assignment_value_and_right_associativity() -> None:
    env = DictEnv()
    assert same(run("a := b := 3", env), 3)
    assert env.values == {"a": 3, "b": 3}
    assert same(run("c := 1 + 2 * 3", env), 7.0)
    assert same(run("d := a > 2 ? 'big' : 'small'", env), "big")


@pytest.mark.parametrize("source", [" 'hello' = 'world' ", " 'hello' = 2.0 ", " 3.0 = 2.0 ", "a + b := 1", "-a := 1"])
def test_assigning_to_what_is_not_a_key_fails_when_run(source: str) -> None:
    # BT.CPP accepts these at load time and throws when they run; so do we.
    env = DictEnv({"a": 1, "b": 2})
    assert "not a blackboard entry" in runtime_error(source, env).message
    assert env.values == {"a": 1, "b": 2}


def test_parenthesised_key_is_still_a_key() -> None:
    env = DictEnv({"a": 1})
    assert run("(a) := 5", env) == 5 and env.values["a"] == 5


def test_value_with_no_value_cannot_be_assigned() -> None:
    env = DictEnv()
    err = runtime_error("y := 1 .. 2", env)
    assert "not initialized" in err.message
    assert "y" not in env.values


def test_opaque_values_copy_but_do_not_compute() -> None:
    pose = (1.0, 2.0, 3.0)
    env = DictEnv({"first_point": pose})
    assert run("other_point := first_point", env) is pose
    assert run("other_point = first_point", env) is pose
    runtime_error("first_point == 1", env)
    runtime_error("first_point + 1", env)
    runtime_error("first_point += 1", env)
    runtime_error("first_point = 1", env)


def test_refusal_by_the_scope_becomes_a_runtime_error() -> None:
    class TypedEnv(DictEnv):
        def set(self, key: str, value: Any) -> None:
            raise ValueError(f"port {key} takes a Pose")

    err = runtime_error("p := 'nonsense'", TypedEnv())
    assert err.column == 2 and "Pose" in err.message


# --- arithmetic ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("source", "expected"), [
    ("2 + 3", 5.0), ("7 / 2", 3.5), ("7 - 10", -3.0), ("1.5 * 2", 3.0),
    ("5 - 2 + 1", 4.0), ("10 - 3 - 2", 5.0), ("2 + 3 - 1", 4.0),       # BT.CPP issue 1029
    ("12 / 3 / 2", 2.0), ("12 / 3 * 2", 8.0), ("2 + 3 * 4 - 1", 13.0),
    ("(2 + 3) * 4", 20.0), ("2 * (3 + 4)", 14.0), ("-(3 + 2)", -5.0), ("10 + -3", 7.0),
    ("- -3", 3.0), ("-2 * 3", -6.0), ("2 - -2", 4.0),
    ("1 / 0", math.inf), ("-1 / 0", -math.inf), ("1 / -0.0", -math.inf), ("0 / 0", math.nan),
    ("'ab' + 'cd'", "abcd"),
])
def test_arithmetic(source: str, expected: Any) -> None:
    assert same(run(source), expected)


def test_arithmetic_on_variables_and_booleans() -> None:
    env = DictEnv({"x": 3, "y": 5, "flag": True})
    assert same(run("y/2", env), 2.5)
    assert same(run("y*2", env), 10.0)
    assert same(run("y-x", env), 2.0)
    assert same(run("flag + 1", env), 2.0)       # a boolean is an integer


@pytest.mark.parametrize("source", ["'3' + 4", "4 + '3'", "'a' - 'b'", "'a' * 2", "'a' / 'b'"])
def test_arithmetic_refuses_strings(source: str) -> None:
    assert runtime_error(source).message == "Operation not permitted"


def test_large_integers_do_not_lose_precision_silently() -> None:
    env = DictEnv({"big": 2**60})
    runtime_error("big + 1", env)
    assert run("big", env) == 2**60
    assert run("big == big", DictEnv({"big": 2**53 - 1})) == 1.0


def test_runtime_error_column_is_the_operator() -> None:
    err = runtime_error("1 + 2 * 'x'")
    assert err.column == 6
    assert str(err) == "Operation not permitted (column 6)"


# --- bitwise -------------------------------------------------------------------------------------

@pytest.mark.parametrize(("source", "expected"), [
    ("5 & 3", 1.0), ("5 | 3", 7.0), ("5 ^ 3", 6.0), ("6 | 3 & 5", 7.0), ("6 ^ 3 | 1", 5.0), ("1 | 6 ^ 3", 4.0), ("1 ^ 6 & 3", 3.0),
    ("5.0 & 3", 1.0), ("~0", -1.0), ("~5", -6.0), ("~3.7", -4.0), ("~-3.7", 2.0), ("0x0F & 0xFC", 12.0),
    ("1 + 2 & 3", 3.0), ("true && (6 | 0)", 1.0),
])
def test_bitwise(source: str, expected: float) -> None:
    assert same(run(source), expected)


@pytest.mark.parametrize("source", ["5 ^ 5.1", "5.5 & 1", "'a' & 1", "1 | 'a'", "~'a'", "~1e300", "1 & (1 / 0)"])
def test_bitwise_needs_integers(source: str) -> None:
    runtime_error(source)


# --- logical -------------------------------------------------------------------------------------

@pytest.mark.parametrize(("source", "expected"), [
    ("true && false", 0.0), ("true || false", 1.0), ("!true", 0.0), ("!false", 1.0), ("!!true", 1.0),
    ("!5", 0.0), ("!0", 1.0), ("!0.0", 1.0), ("2.0 && 1", 1.0), ("0.5 || 0", 1.0),
    ("false || true && true", 1.0), ("false && true || true", 1.0), ("true || true && false", 1.0),
    ("1 && 0", 0.0), ("(0/0) && 1", 1.0),   # NaN is true, as in C++
])
def test_logical(source: str, expected: float) -> None:
    assert same(run(source), expected)


def test_logical_on_variables() -> None:
    env = DictEnv()
    run("v1:= true; v2:= false", env)
    assert same(env.values["v1"], 1.0)
    assert run(" v2 = true ", env) == 1.0
    assert run(" v2 = !false ", env) == 1.0
    assert run(" v2 = !v2 ", env) == 0.0
    assert run("v1 && v2", env) == 0.0
    assert run("v1 || v2", env) == 1.0


@pytest.mark.parametrize("source", ["2 && 1", "1 || 2", "'a' && 1", "'a' || 'b'", "!'a'"])
def test_logical_needs_bool_castable_numbers(source: str) -> None:
    runtime_error(source)


def test_logical_operators_do_not_short_circuit() -> None:
    runtime_error("false && unknown")
    env = DictEnv()
    assert run("true || (z := 1)", env) == 1.0
    assert env.values == {"z": 1}


# --- comparison ----------------------------------------------------------------------------------

def test_comparisons_of_numbers_and_strings() -> None:
    env = DictEnv({"x": 3, "y": 5})
    assert run("x < y", env) == 1.0
    assert run("y > x", env) == 1.0
    assert run("y != x", env) == 1.0
    assert run("y == x", env) == 0.0
    assert run("x > y", env) == 0.0
    assert run("y <= 5", env) == 1.0 and run("y >= 6", env) == 0.0
    assert run(" 'hello' == 'hello'") == 1.0
    assert run(" 'hello' != 'world'") == 1.0
    assert run(" 'hello' < 'world'") == 1.0
    assert run(" 'hello' > 'world'") == 0.0
    assert run(" 'ab' < 'abc'") == 1.0 and run("'B' < 'a'") == 1.0     # byte order
    assert run(" y == x  &&  x == 3 ", env) == 0.0
    assert run(" y == x  ||  x == 3 ", env) == 1.0
    assert run("(y == x) && (x == 3)", env) == 0.0


def test_double_equality_within_float_epsilon() -> None:
    assert run("0.1 + 0.2 == 0.3") == 1.0
    assert run("1 == 1.0000001") == 1.0
    assert run("1 == 1.000001") == 0.0
    assert run("1 != 1.0000001") == 0.0
    assert run("(1/0) == (1/0)") == 0.0      # inf - inf is NaN: never within epsilon
    assert run("(0/0) < 1") == 1.0           # BT.CPP tests "not (a >= b)"


@pytest.mark.parametrize(("source", "expected"), [
    ("'3' == 3", 1.0), ("3 == '3'", 1.0), ("'3' != 4", 1.0), ("'3abc' == 3", 1.0), ("'2.5' < 3", 1.0),
    ("'true' == 1", 1.0), ("'false' == 0", 1.0), ("'RED' == 1", 1.0), ("'-1e2' == -100", 1.0),
    ("'inf' > 1e300", 1.0), ("'0x1A' == 0", 1.0), ("'nan' == 0", 0.0), ("'NaN' != 0", 1.0), ("'.5' == 0.5", 1.0),
])
def test_strings_compared_with_numbers_are_read_as_numbers(source: str, expected: float) -> None:
    assert run(source, DictEnv(enums={"RED": 1})) == expected


def test_string_and_number_variables_compare_as_numbers() -> None:
    env = DictEnv()
    assert run(" par1:='3'; par2:=3; par1==par2", env) == 1.0
    assert run(" par1:='3'; par2:=4; par1!=par2", env) == 1.0


@pytest.mark.parametrize("source", ["'abc' == 3", "3 < 'abc'", "'' == 0", "' 3' == 3", "'+3' == 3",
                                    "'1e999' == 1", "B == 'ok'"])
def test_strings_that_are_no_number_cannot_be_compared_with_numbers(source: str) -> None:
    runtime_error(source, DictEnv({"B": 1}))


@pytest.mark.parametrize(("source", "expected"), [
    ("1 < 2 < 3", 1.0), ("3 > 2 > 1", 1.0), ("1 < 2 > 3", 0.0), ("5 == 5 == 5", 1.0),
    ("5 == 5 != 3", 1.0), ("1 <= 2 <= 3", 1.0), ("3 >= 2 >= 1", 1.0), ("3 > 2 > 2", 0.0),
    ("1 + 1 == 2", 1.0), ("2 == 1 + 1", 1.0), ("1 < 2 == 1", 0.0), ("(1 < 2) == 1", 1.0),
])
def test_chained_comparisons(source: str, expected: float) -> None:
    assert run(source) == expected


def test_chain_stops_at_the_first_false_test() -> None:
    assert run("1 > 2 > unknown") == 0.0
    runtime_error("1 < 2 < unknown")


@pytest.mark.parametrize(("a", "expected"), [(0, {"!=": 1.0, "==": 0.0, ">": 1.0, "<": 0.0}),
                                             (-1, {"!=": 0.0, "==": 1.0, ">": 0.0, "<": 0.0})])
def test_compare_with_a_negative_literal_issue_832(a: int, expected: dict[str, float]) -> None:
    for op, value in expected.items():
        assert run(f"A:={a}; A{op}-1") == value
    compile_script("A:=0; A!=-1")
    assert compile_script("A!=-1").run_bool(DictEnv({"A": 0})) is True


def test_comparing_other_types_is_an_error() -> None:
    err = runtime_error("p == 'x'", DictEnv({"p": [1, 2]}))
    assert "Can't mix different types" in err.message and err.column == 2


# --- ternary -------------------------------------------------------------------------------------

@pytest.mark.parametrize(("source", "expected"), [
    ("true ? 1 : 2", 1), ("false ? 1 : 2", 2), ("true ? 2 + 3 : 10", 5.0), ("false ? 10 : 2 + 3", 5.0),
    ("3 > 2 ? 'yes' : 'no'", "yes"), ("3 < 2 ? 'yes' : 'no'", "no"),
    ("false ? 1 : true ? 2 : 3", 2), ("true ? false ? 1 : 2 : 3", 2), ("0 || 1 ? 'a' : 'b'", "a"),
    ("'1' ? 1 : 2", 1), ("'0' ? 1 : 2", 2), ("'2.5x' ? 1 : 2", 1), ("0.0 ? 1 : 2", 2),
    ("true ? 1 : unknown", 1), ("false ? unknown : 'ok'", "ok"), ("(true ? 1 : 2) + 1", 2.0),
    ("1 + (false ? 1 : 2)", 3.0), ("true ? 1 : 2 + 10", 1), ("false ? 1 : 2 + 10", 12.0),
])
def test_ternary(source: str, expected: Any) -> None:
    assert same(run(source), expected)


@pytest.mark.parametrize("source", ["'abc' ? 1 : 2", "'true' ? 1 : 2", "'' ? 1 : 2", "(1 .. 2) ? 1 : 2"])
def test_ternary_condition_must_read_as_a_number(source: str) -> None:
    runtime_error(source)


def test_ternary_on_variables() -> None:
    env = DictEnv({"x": 3, "y": 5})
    assert run("y == x ? 'T' : 'F'", env) == "F"
    assert run("y != x ? 'T' : 'F'", env) == "T"


# --- concatenation -------------------------------------------------------------------------------

@pytest.mark.parametrize(("source", "expected"), [
    ("'a' .. 'b'", "ab"), ("'n=' .. 3", "n=3"), ("3 .. '!'", "3!"), ("'x' .. 1.5", "x1.500000"),
    ("'t' .. true", "t1.000000"), ("'v' .. -2", "v-2.000000"), ("'a' .. (1 + 2)", "a3.000000"),
    ("'a' .. ' ' .. 'b'", "a b"), ("'inf' .. 1/0", "infinf"),
])
def test_concatenation(source: str, expected: str) -> None:
    assert run(source) == expected


def test_concatenation_of_variables() -> None:
    env = DictEnv()
    assert run("A:='hello'; B:=' world'; A .. B", env) == "hello world"
    assert run("A .. ' ' .. B", env) == "hello  world"
    assert run("A:='65'; B:='66'; A..B", env) == "6566"


def test_concatenation_of_two_numbers_has_no_value() -> None:
    # "65..66" is 65 .. 66, and BT.CPP's ".." of two numbers yields an empty value.
    assert run("65..66") is None
    runtime_error("(1 .. 2) == 1")
    runtime_error("'a' .. 1 + 2")  # same level as +, left first: ('a' .. 1) + 2 adds text and a number
    runtime_error("'a' .. p", DictEnv({"p": object()}))


# --- conditions (run_bool) -----------------------------------------------------------------------

@pytest.mark.parametrize(("source", "values", "expected"), [
    ("A > 3 && B == 'ok'", {"A": 5, "B": "ok"}, True),
    ("A > 3 && B == 'ok'", {"A": 2, "B": "ok"}, False),
    ("skip", {"skip": True}, True),
    ("skip", {"skip": False}, False),
    ("find_enemy==0", {"find_enemy": 0}, True),
    ("value < 25", {"value": 50}, False),
    ("!isLowBattery", {"isLowBattery": True}, False),
    ("n", {"n": 1}, True),
    ("d", {"d": 0.25}, True),
    ("variable != 'test'", {"variable": "test"}, False),
])
def test_conditions(source: str, values: dict[str, Any], expected: bool) -> None:
    assert compile_script(source).run_bool(DictEnv(values)) is expected


@pytest.mark.parametrize(("source", "values"), [("n", {"n": 2}), ("s", {"s": "false"}), ("s", {"s": "true"}),
                                                ("1 .. 2", {}), ("e", {"e": None})])
def test_conditions_that_do_not_cast_to_bool(source: str, values: dict[str, Any]) -> None:
    with pytest.raises(ScriptRuntimeError):
        compile_script(source).run_bool(DictEnv(values))


# --- keys, errors, nesting -----------------------------------------------------------------------

@pytest.mark.parametrize(("source", "read", "written"), [
    ("A > 3 && B == 'ok'", {"A", "B"}, set()),
    ("x := y + 1; z = x", {"x", "y"}, {"x", "z"}),
    ("count += step", {"count", "step"}, {"count"}),
    ("@total := @total + RED", {"@total", "RED"}, {"@total"}),
    ("c ? a : b", {"a", "b", "c"}, set()),
    ("'x' .. -(k) < ~j", {"j", "k"}, set()),
    ("a := b := 1", set(), {"a", "b"}),
])
def test_keys_read_and_written(source: str, read: set[str], written: set[str]) -> None:
    script = compile_script(source)
    assert script.keys_read == read
    assert script.keys_written == written
    assert isinstance(script.keys_read, frozenset) and isinstance(script.keys_written, frozenset)


def test_script_keeps_its_source_and_runs_repeatedly() -> None:
    script = compile_script("n := n + 1")
    env = DictEnv({"n": 0})
    for _ in range(3):
        script.run(env)
    assert isinstance(script, Script)
    assert script.source == "n := n + 1"
    assert env.values["n"] == 3


def test_errors_share_a_base_and_carry_a_column() -> None:
    err = syntax_error("a := (1 + ")
    assert isinstance(err, ScriptError) and err.column == 10
    assert str(err).endswith("(column 10)")
    assert issubclass(ScriptRuntimeError, ScriptError)


def test_deep_nesting_is_refused_at_compile_time() -> None:
    assert run("(" * 50 + "1" + ")" * 50) == 1
    assert run("-" * 50 + "1") == 1.0
    syntax_error("(" * 150 + "1" + ")" * 150)
    syntax_error("!" * 150 + "1")
    syntax_error(" + ".join(["1"] * 150))
    assert run(" < ".join(str(i) for i in range(150))) == 1.0  # a chain is one flat node
