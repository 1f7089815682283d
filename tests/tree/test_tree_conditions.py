"""Pre- and post-conditions (BT.CPP ``_skipIf _successIf _failureIf _while _onSuccess _onFailure
_onHalted _post``) and the blackboard rules of SubTrees."""

from __future__ import annotations

from pathlib import Path

from treekit import Work, load, run, wrap


def test_preconditions_short_circuit_without_ticking(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Sequence><Work name="a" _successIf="x == 1"/>'
                                      '<Work name="b" _skipIf="x == 1"/><Work name="c"/></Sequence>'),
                       initial={"x": 1})
    assert run(tree, clock) == ["SUCCESS"]
    assert Work.trace.of("start") == ["c"]
    tree, clock = load(tmp_path, wrap('<Sequence><Work name="a" _failureIf="x == 1"/><Work name="b"/></Sequence>'),
                       initial={"x": 1})
    assert run(tree, clock) == ["FAILURE"] and Work.trace.events == []


def test_while_halts_a_running_node_and_skips(tmp_path: Path) -> None:
    xml = wrap('<Sequence><Work name="w" ticks="10" _while="go" _onHalted="halted := true"/><Work name="next"/>'
               '</Sequence>')
    tree, clock = load(tmp_path, xml, initial={"go": True})
    tree.tick()
    tree.blackboard.set("go", False)
    assert run(tree, clock) == ["SUCCESS"]
    assert Work.trace.events == [("start", "w"), ("halt", "w"), ("start", "next"), ("done", "next")]
    assert tree.blackboard.get("halted")


def test_post_conditions_run_on_completion_only(tmp_path: Path) -> None:
    xml = wrap('<Sequence>'
               '<Work result="SUCCESS" _onSuccess="s := 1" _onFailure="f := 1" _post="p := 1"/>'
               '<ForceSuccess><Work result="FAILURE" _onFailure="f2 := 1" _post="p2 := 1"/></ForceSuccess>'
               '</Sequence>')
    tree, clock = load(tmp_path, xml)
    assert run(tree, clock) == ["SUCCESS"]
    values = tree.blackboard.to_json()
    assert values == {"s": 1, "p": 1, "f2": 1, "p2": 1}


def test_halted_node_runs_on_halted_not_post(tmp_path: Path) -> None:
    xml = wrap('<Parallel failure_count="1"><Work ticks="50" _onHalted="h := 1" _post="p := 1"/>'
               '<Work result="FAILURE"/></Parallel>')
    tree, clock = load(tmp_path, xml)
    assert run(tree, clock) == ["FAILURE"]
    assert tree.blackboard.to_json() == {"h": 1}


def test_subtree_remapping_scopes_and_root_access(tmp_path: Path) -> None:
    xml = wrap('<Sequence><Script code="outer := 5"/>'
               '<SubTree ID="Inner" inner="{outer}" literal="7" text="hi"/></Sequence>',
               '<BehaviorTree ID="Inner"><Sequence>'
               '<Script code="inner := inner + literal; private := 1; @global := text"/>'
               '</Sequence></BehaviorTree>')
    tree, clock = load(tmp_path, xml)
    assert run(tree, clock) == ["SUCCESS"]
    root = tree.blackboard.to_json()
    assert root["outer"] == 12 and root["global"] == "hi"
    assert "private" not in root and "inner" not in root
    inner_scope = tree.scopes[1]
    assert inner_scope.values["private"] == 1


def test_subtree_autoremap_excludes_underscore_keys(tmp_path: Path) -> None:
    xml = wrap('<Sequence><Script code="a := 1"/><SubTree ID="Inner" _autoremap="true"/></Sequence>',
               '<BehaviorTree ID="Inner"><Script code="a := a + 1; b := 2; _tmp := 3"/></BehaviorTree>')
    tree, clock = load(tmp_path, xml)
    run(tree, clock)
    assert tree.blackboard.to_json() == {"a": 2, "b": 2}


def test_subtree_model_default_fills_an_unmapped_port(tmp_path: Path) -> None:
    xml = wrap('<SubTree ID="Inner" result="{out}"/>',
               '<BehaviorTree ID="Inner"><Script code="result := speed * 2"/></BehaviorTree>'
               '<TreeNodesModel><SubTree ID="Inner"><input_port name="speed" default="21"/>'
               '<output_port name="result"/></SubTree></TreeNodesModel>')
    tree, clock = load(tmp_path, xml)
    assert run(tree, clock) == ["SUCCESS"]
    assert tree.blackboard.get("out") == 42


def test_typed_input_reads_blackboard_string(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Work ticks="{n}"/>'), initial={"n": "2"})
    assert run(tree, clock) == ["RUNNING", "RUNNING", "SUCCESS"]
