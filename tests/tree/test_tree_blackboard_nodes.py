"""SetBlackboard and UnsetBlackboard, against BT.CPP 4.x's SetBlackboardNode / UnsetBlackboardNode."""

from __future__ import annotations

from pathlib import Path

import pytest
from treekit import load, run, wrap

from algo.geometry import Pose
from cell.tree.node import NodeError


def test_literal_is_text_unless_another_port_types_the_entry(tmp_path: Path) -> None:
    # BT.CPP stores the literal as a string; an entry a typed port created is parsed into that type.
    tree, clock = load(tmp_path, wrap('<Sequence><SetBlackboard value="2" output_key="n"/>'
                                      '<SetBlackboard value="42" output_key="label"/>'
                                      '<Work name="w" ticks="{n}"/></Sequence>'))
    assert run(tree, clock) == ["RUNNING", "RUNNING", "SUCCESS"]  # two ticks of RUNNING: ticks == 2
    assert tree.blackboard.get("n") == 2 and isinstance(tree.blackboard.get("n"), int)
    assert tree.blackboard.get("label") == "42"


def test_literal_that_does_not_convert_to_the_entry_type_is_an_error(tmp_path: Path) -> None:
    tree, _clock = load(tmp_path, wrap('<Sequence><SetBlackboard name="set" value="many" output_key="n"/>'
                                       '<Work ticks="{n}"/></Sequence>'))
    with pytest.raises(NodeError, match=r"^set \(SetBlackboard, .*tree\.xml:1\): output_key 'n': cannot write"):
        tree.tick()


@pytest.mark.parametrize("value", [7, 2.5, True, Pose(1.0, 2.0, 3.0, 0.0, 0.0, 0.1)])
def test_copy_keeps_value_and_type(tmp_path: Path, value: object) -> None:
    tree, clock = load(tmp_path, wrap('<SetBlackboard value="{src}" output_key="dst"/>'), initial={"src": value})
    assert run(tree, clock) == ["SUCCESS"]
    copied = tree.blackboard.get("dst")
    assert copied == value and type(copied) is type(value)


def test_copy_of_an_entry_without_value_fails(tmp_path: Path) -> None:
    # The tree names {x}, so BT.CPP has created the entry at build time, empty until the Script runs.
    tree, clock = load(tmp_path, wrap('<Fallback><SetBlackboard value="{x}" output_key="y"/>'
                                      '<Script code="x := 1"/></Fallback>'))
    assert run(tree, clock) == ["SUCCESS"]
    assert not tree.blackboard.contains("y") and tree.blackboard.get("x") == 1
    assert run(tree, clock) == ["SUCCESS"]
    assert tree.blackboard.get("y") == 1


def test_copy_of_an_unset_entry_is_an_error(tmp_path: Path) -> None:
    tree, _clock = load(tmp_path, wrap('<Sequence><UnsetBlackboard key="x"/>'
                                       '<SetBlackboard name="copy" value="{x}" output_key="y"/></Sequence>'),
                        initial={"x": 1})
    with pytest.raises(NodeError, match=r"copy .*no blackboard entry 'x'"):
        tree.tick()


def test_write_in_a_subtree_follows_the_remapping(tmp_path: Path) -> None:
    xml = wrap('<Sequence><SubTree ID="S" out="{result}"/><SubTree ID="A" _autoremap="true"/></Sequence>',
               '<BehaviorTree ID="S"><SetBlackboard value="done" output_key="out"/></BehaviorTree>'
               '<BehaviorTree ID="A"><Sequence><SetBlackboard value="shared" output_key="seen"/>'
               '<SetBlackboard value="mine" output_key="_private"/></Sequence></BehaviorTree>')
    tree, clock = load(tmp_path, xml)
    assert run(tree, clock) == ["SUCCESS"]
    assert tree.blackboard.to_json() == {"result": "done", "seen": "shared"}


def test_unset_removes_the_entry_and_a_missing_key_is_success(tmp_path: Path) -> None:
    tree, clock = load(tmp_path, wrap('<Sequence><UnsetBlackboard key="x"/><UnsetBlackboard key="x"/>'
                                      '<UnsetBlackboard key="never"/></Sequence>'), initial={"x": 1, "keep": 2})
    assert run(tree, clock) == ["SUCCESS"]
    assert tree.blackboard.to_json() == {"keep": 2}


def test_unset_then_a_script_reading_it_fails_at_that_node(tmp_path: Path) -> None:
    tree, _clock = load(tmp_path, wrap('<Sequence><UnsetBlackboard key="x"/>'
                                       '<ScriptCondition name="check" code="x == 1"/></Sequence>'),
                        initial={"x": 1})
    with pytest.raises(NodeError, match=r"^check .*script error"):
        tree.tick()
