"""Control nodes, tick by tick, against BT.CPP 4.10's documented semantics."""

from __future__ import annotations

from pathlib import Path

import pytest
from treekit import Work, load, run, wrap

from cell.errors import SourceErrors
from cell.tree.node import NodeError


def test_sequence_resumes_running_child_without_reticking_earlier(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Sequence><Work name="a"/><Work name="b" ticks="2"/><Work name="c"/></Sequence>'))
    assert run(tree, clock) == ["RUNNING", "RUNNING", "SUCCESS"]
    assert Work.trace.of("start") == ["a", "b", "c"]
    assert Work.trace.of("halt") == []


def test_sequence_failure_resets_and_restarts_from_first(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Sequence><Work name="a"/><Work name="b" result="FAILURE"/>'
                                      '<Work name="c"/></Sequence>'))
    assert run(tree, clock) == ["FAILURE"]
    assert run(tree, clock) == ["FAILURE"]
    assert Work.trace.of("start") == ["a", "b", "a", "b"]


def test_sequence_with_memory_resumes_at_failed_child(tmp_path: Path) -> None:
    xml = wrap('<SequenceWithMemory><Work name="a"/><Flag name="f" value="{ok}"/><Work name="c"/></SequenceWithMemory>')
    tree, clock = load(tmp_path, xml, initial={"ok": False})
    assert run(tree, clock) == ["RUNNING", "FAILURE"]  # a succeeds (wake-up RUNNING), then f fails
    tree.blackboard.set("ok", True)
    assert run(tree, clock) == ["RUNNING", "SUCCESS"]
    assert Work.trace.of("start") == ["a", "c"]  # a is not run again


def test_fallback(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Fallback><Work name="a" result="FAILURE"/><Work name="b" ticks="1"/>'
                                      '<Work name="c"/></Fallback>'))
    assert run(tree, clock) == ["RUNNING", "SUCCESS"]
    assert Work.trace.of("start") == ["a", "b"]


def test_reactive_sequence_rechecks_condition_and_halts_action(tmp_path: Path) -> None:
    xml = wrap('<ReactiveSequence><Flag name="ok" value="{ok}"/><Work name="act" ticks="10"/></ReactiveSequence>')
    tree, _clock = load(tmp_path, xml, initial={"ok": True})
    assert [tree.tick().name for _ in range(3)] == ["RUNNING"] * 3
    tree.blackboard.set("ok", False)
    assert tree.tick().name == "FAILURE"
    assert Work.trace.events == [("start", "act"), ("halt", "act")]


def test_reactive_fallback_halts_action_when_condition_turns_true(tmp_path: Path) -> None:
    xml = wrap('<ReactiveFallback><Flag name="done" value="{done}"/><Work name="act" ticks="10"/></ReactiveFallback>')
    tree, _clock = load(tmp_path, xml, initial={"done": False})
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("done", True)
    assert tree.tick().name == "SUCCESS"
    assert Work.trace.events == [("start", "act"), ("halt", "act")]


def test_reactive_halts_running_branch_before_a_sibling_action_starts(tmp_path: Path) -> None:
    # BT.CPP issue #1031: when an earlier branch starts an action, the running later action must be halted
    # *before* the new one starts, never after.
    xml = wrap('<ReactiveSequence>'
               '<Fallback><Flag name="pre" value="{pre}"/><Work name="fix" ticks="3"/></Fallback>'
               '<Work name="main" ticks="10"/>'
               '</ReactiveSequence>')
    tree, _clock = load(tmp_path, xml, initial={"pre": True})
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("pre", False)
    assert tree.tick().name == "RUNNING"
    assert Work.trace.events == [("start", "main"), ("halt", "main"), ("start", "fix")]


@pytest.mark.parametrize("success,failure,results,expected", [
    (-1, 1, ["SUCCESS", "SUCCESS", "SUCCESS"], "SUCCESS"),
    (-1, 1, ["SUCCESS", "FAILURE", "SUCCESS"], "FAILURE"),
    (2, 2, ["SUCCESS", "FAILURE", "SUCCESS"], "SUCCESS"),
    (1, -1, ["FAILURE", "FAILURE", "FAILURE"], "FAILURE"),
    (3, 3, ["SUCCESS", "FAILURE", "SUCCESS"], "FAILURE"),  # can never reach 3 successes
])
def test_parallel_thresholds(tmp_path: Path, success: int, failure: int, results: list[str], expected: str) -> None:
    children = "".join(f'<Work name="w{i}" ticks="{i}" result="{r}"/>' for i, r in enumerate(results))
    tree, clock = load(tmp_path, wrap(f'<Parallel success_count="{success}" failure_count="{failure}">'
                                      f'{children}</Parallel>'))
    assert run(tree, clock)[-1] == expected


def test_parallel_halts_the_others_when_it_finishes(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Parallel success_count="1"><Work name="fast" ticks="1"/>'
                                      '<Work name="slow" ticks="50"/></Parallel>'))
    assert run(tree, clock) == ["RUNNING", "SUCCESS"]
    assert ("halt", "slow") in Work.trace.events


def test_parallel_with_too_few_children_is_an_error(tmp_path: Path) -> None:
    tree, _clock = load(tmp_path, wrap('<Parallel success_count="3"><Work/><Work/></Parallel>'))
    with pytest.raises(NodeError, match="never succeed"):
        tree.tick()


def test_parallel_all_counts_failures(tmp_path: Path) -> None:
    body = '<ParallelAll max_failures="2"><Work result="FAILURE"/><Work ticks="2"/><Work result="FAILURE"/></ParallelAll>'
    tree, clock = load(tmp_path, wrap(body))
    assert run(tree, clock) == ["RUNNING", "RUNNING", "FAILURE"]
    tree, clock = load(tmp_path, wrap(body.replace('max_failures="2"', 'max_failures="3"')))
    assert run(tree, clock)[-1] == "SUCCESS"


def test_if_then_else_does_not_recheck_condition_while_branch_runs(tmp_path: Path) -> None:
    xml = wrap('<IfThenElse><Flag value="{c}"/><Work name="then" ticks="2"/><Work name="else"/></IfThenElse>')
    tree, clock = load(tmp_path, xml, initial={"c": True})
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("c", False)
    assert run(tree, clock) == ["RUNNING", "SUCCESS"]
    assert Work.trace.of("start") == ["then"]
    tree, clock = load(tmp_path, wrap('<IfThenElse><Flag value="{c}"/><Work name="then"/></IfThenElse>'),
                       initial={"c": False})
    assert run(tree, clock) == ["FAILURE"]


def test_while_do_else_switches_branch_and_halts_the_other(tmp_path: Path) -> None:
    xml = wrap('<WhileDoElse><Flag value="{c}"/><Work name="do" ticks="10"/><Work name="else" ticks="10"/></WhileDoElse>')
    tree, _clock = load(tmp_path, xml, initial={"c": True})
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("c", False)
    assert tree.tick().name == "RUNNING"
    assert Work.trace.events == [("start", "do"), ("halt", "do"), ("start", "else")]


def test_switch_selects_case_and_default(tmp_path: Path) -> None:
    xml = wrap('<Switch3 variable="{mode}" case_1="pick" case_2="2" case_3="place">'
               '<Work name="one"/><Work name="two"/><Work name="three"/><Work name="default"/></Switch3>')
    for mode, chosen in (("pick", "one"), (2, "two"), ("place", "three"), ("other", "default")):
        tree, clock = load(tmp_path, xml, initial={"mode": mode})
        assert run(tree, clock) == ["SUCCESS"]
        assert Work.trace.of("start") == [chosen]


def test_switch_change_halts_the_running_case(tmp_path: Path) -> None:
    xml = wrap('<Switch2 variable="{mode}" case_1="a" case_2="b"><Work name="A" ticks="5"/><Work name="B" ticks="5"/>'
               '<Work name="D"/></Switch2>')
    tree, _clock = load(tmp_path, xml, initial={"mode": "a"})
    tree.tick()
    tree.blackboard.set("mode", "b")
    tree.tick()
    assert Work.trace.events == [("start", "A"), ("halt", "A"), ("start", "B")]


def test_try_catch_runs_catch_and_returns_failure(tmp_path: Path) -> None:
    xml = wrap('<TryCatch><Work name="t1"/><Work name="t2" result="FAILURE"/><Work name="catch" ticks="1"/></TryCatch>')
    tree, clock = load(tmp_path, xml)
    assert run(tree, clock) == ["RUNNING", "FAILURE"]
    assert Work.trace.of("start") == ["t1", "t2", "catch"]
    tree, clock = load(tmp_path, wrap('<TryCatch><Work name="t1"/><Work name="catch"/></TryCatch>'))
    assert run(tree, clock) == ["SUCCESS"]
    assert Work.trace.of("start") == ["t1"]


def test_try_catch_on_halt(tmp_path: Path) -> None:
    xml = wrap('<ReactiveSequence><Flag value="{go}"/><TryCatch catch_on_halt="true"><Work name="t" ticks="9"/>'
               '<Work name="cleanup"/></TryCatch></ReactiveSequence>')
    tree, _clock = load(tmp_path, xml, initial={"go": True})
    tree.tick()
    tree.blackboard.set("go", False)
    assert tree.tick().name == "FAILURE"
    assert Work.trace.events == [("start", "t"), ("halt", "t"), ("start", "cleanup"), ("done", "cleanup")]


def test_all_children_skipped_gives_skipped(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Sequence><Work _skipIf="true"/><Work _skipIf="true"/></Sequence>'))
    assert run(tree, clock) == ["SKIPPED"]
    assert Work.trace.events == []


def test_a_skipped_control_is_idle_afterwards(tmp_path: Path) -> None:
    # Found by the property test: BT.CPP leaves the inner Sequence marked RUNNING after returning SKIPPED.
    tree, clock = load(tmp_path, wrap('<SequenceWithMemory><Sequence name="inner"><Work ticks="1" _skipIf="true"/>'
                                      '</Sequence><AlwaysFailure/></SequenceWithMemory>'))
    assert run(tree, clock) == ["FAILURE"]
    assert all(node.status.name == "INVALID" for node in tree.nodes)


@pytest.mark.parametrize("cases", [4, 5, 6])
def test_switch_n_selects_each_case_then_default(tmp_path: Path, cases: int) -> None:
    ports = " ".join(f'case_{i}="{i * 10}"' for i in range(1, cases + 1))
    children = "".join(f'<Work name="c{i}"/>' for i in range(1, cases + 1)) + '<Work name="default"/>'
    xml = wrap(f'<Switch{cases} variable="{{mode}}" {ports}>{children}</Switch{cases}>')
    # BT.CPP compares as strings, then integers, then reals: "40.0" selects case "40".
    choices = [(str(i * 10), f"c{i}") for i in range(1, cases + 1)]
    choices += [(f"{cases * 10}.0", f"c{cases}"), (cases * 10, f"c{cases}"), ("other", "default"), ("", "default")]
    for mode, chosen in choices:
        tree, clock = load(tmp_path, xml, initial={"mode": mode})
        assert run(tree, clock) == ["SUCCESS"], mode
        assert Work.trace.of("start") == [chosen], mode


@pytest.mark.parametrize("cases", [4, 5, 6])
def test_switch_n_change_of_case_halts_the_running_child(tmp_path: Path, cases: int) -> None:
    ports = " ".join(f'case_{i}="{i}"' for i in range(1, cases + 1))
    children = "".join(f'<Work name="c{i}" ticks="5"/>' for i in range(1, cases + 1)) + '<Work name="d" ticks="5"/>'
    tree, _clock = load(tmp_path, wrap(f'<Switch{cases} variable="{{mode}}" {ports}>{children}</Switch{cases}>'),
                        initial={"mode": str(cases)})
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("mode", "none")
    assert tree.tick().name == "RUNNING"
    tree.blackboard.set("mode", "1")
    assert tree.tick().name == "RUNNING"
    assert Work.trace.events == [("start", f"c{cases}"), ("halt", f"c{cases}"), ("start", "d"), ("halt", "d"),
                                 ("start", "c1")]


@pytest.mark.parametrize("cases", [4, 5, 6])
def test_switch_n_needs_cases_plus_default_children(tmp_path: Path, cases: int) -> None:
    children = "<Work/>" * cases  # the default child is missing
    with pytest.raises(SourceErrors, match=f"Switch{cases} needs exactly {cases + 1} children, it has {cases}"):
        load(tmp_path, wrap(f'<Switch{cases} variable="x">{children}</Switch{cases}>'))
