"""Every loader error names the file and line, and all problems are reported in one pass."""

from __future__ import annotations

from pathlib import Path

import pytest
from treekit import load, registry, wrap

from cell.clock import SimClock
from cell.errors import SourceErrors
from cell.tree.builder import BuildOptions, build_tree
from cell.tree.document import load_document
from cell.tree.node import TreeContext


def errors_of(tmp_path: Path, xml: str, *, device_roles: dict[str, type | None] | None = None,
              same_file: bool = True) -> list[str]:
    path = tmp_path / "t.xml"
    path.write_text(xml, encoding="utf-8")
    with pytest.raises(SourceErrors) as info:
        doc = load_document(path)
        build_tree(doc, registry(), BuildOptions(context=TreeContext(clock=SimClock()), device_roles=device_roles))
    lines = [e.format() for e in info.value.errors]
    for line in lines:
        assert line.startswith(f"{path}:") or not same_file, line
    return lines


def one(lines: list[str]) -> str:
    assert len(lines) == 1, lines
    return lines[0]


CASES = [
    # (xml, line, fragment)
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n  <Sequnce/>\n</BehaviorTree>\n</root>', 3,
     "unknown node 'Sequnce' (did you mean 'Sequence'?)"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Work ticks="many"/>\n</BehaviorTree>\n</root>', 3,
     "port 'ticks' (int): expected an integer, got 'many'"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Work tiks="1"/>\n</BehaviorTree>\n</root>', 3,
     "Work has no port 'tiks'"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Flag/>\n</BehaviorTree>\n</root>', 3,
     "missing required port 'value'"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Inverter>\n<Work/><Work/>\n</Inverter>\n</BehaviorTree>\n</root>',
     3, "Inverter needs exactly 1 child, it has 2"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence/>\n</BehaviorTree>\n</root>', 3,
     "Sequence needs at least 1 child, it has 0"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Script code="a := := 1"/>\n</BehaviorTree>\n</root>', 3,
     "script"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Work _skipIf="(("/>\n</BehaviorTree>\n</root>', 3,
     "_skipIf: script error"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Flag value="{never}"/>\n</BehaviorTree>\n</root>', 3,
     "reads {never}, which no port or script writes"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<SubTree ID="Nope"/>\n</BehaviorTree>\n</root>', 3,
     "no <BehaviorTree> with that ID"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<IfThenElse><Work/></IfThenElse>\n</BehaviorTree>\n</root>', 3,
     "IfThenElse needs 2 to 3 children, it has 1"),
    ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Action ID="Work" ticks="1"/>\n</BehaviorTree>\n</root>', None, ""),
]


@pytest.mark.parametrize("xml,line,fragment", CASES[:-1])
def test_error_has_file_line_and_reason(tmp_path: Path, xml: str, line: int, fragment: str) -> None:
    message = one(errors_of(tmp_path, xml))
    assert f"t.xml:{line}: error: " in message
    assert fragment in message


def test_explicit_form_loads(tmp_path: Path) -> None:
    tree, _ = load(tmp_path, CASES[-1][0])
    assert tree.root.registration_id == "Work"


def test_all_problems_reported_at_once(tmp_path: Path) -> None:
    xml = ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence>\n<Nope/>\n<Work ticks="x"/>\n'
           '<Work bad="1"/>\n</Sequence>\n</BehaviorTree>\n</root>')
    lines = errors_of(tmp_path, xml)
    assert [int(line.split(":")[1]) for line in lines] == [4, 5, 6]


def test_groot_attributes_are_ignored(tmp_path: Path) -> None:
    tree, _ = load(tmp_path, '<root BTCPP_format="4"><BehaviorTree ID="M" _fullpath="x">'
                             '<Work _uid="7" _fullpath="M/Work"/></BehaviorTree></root>')
    assert tree.root.registration_id == "Work"


def test_type_clash_on_one_key(tmp_path: Path) -> None:
    xml = ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence>\n<Work count="{k}"/>\n<Flag value="{k}"/>\n'
           '</Sequence>\n</BehaviorTree>\n</root>')
    assert "used as int by one port and as bool by another" in one(errors_of(tmp_path, xml))


def test_device_role_checked_against_the_station(tmp_path: Path) -> None:
    from cell.tree.registry import NodeRegistry
    from skills.io import register

    reg = NodeRegistry.with_builtins()
    register(reg)
    path = tmp_path / "t.xml"
    path.write_text('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<WaitForDigitalInput io="plc"/>\n'
                    '</BehaviorTree>\n</root>')
    with pytest.raises(SourceErrors) as info:
        build_tree(load_document(path), reg, BuildOptions(context=TreeContext(clock=SimClock()),
                                                          device_roles={"robot": None}))
    assert "names role 'plc', which the station does not have (roles: robot)" in info.value.errors[0].format()


@pytest.mark.parametrize("xml,fragment", [
    ('<?xml version="1.0"?>\n<!DOCTYPE root [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>\n'
     '<root BTCPP_format="4"><BehaviorTree ID="M"><Script code="x := \'&b;\'"/></BehaviorTree></root>',
     "DOCTYPE declarations are not allowed"),
    ('<?xml version="1.0"?>\n<!DOCTYPE root [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n'
     '<root BTCPP_format="4"><BehaviorTree ID="M"><Script code="x := \'&e;\'"/></BehaviorTree></root>',
     "DOCTYPE declarations are not allowed"),
    ('<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence></BehaviorTree></root>', "not well-formed XML"),
    ('<tree/>', "document element must be <root"),
])
def test_unsafe_or_broken_xml_is_refused(tmp_path: Path, xml: str, fragment: str) -> None:
    assert fragment in one(errors_of(tmp_path, xml))


def test_include_relative_and_cycle(tmp_path: Path) -> None:
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "lib.xml").write_text('<root BTCPP_format="4"><include path="../t.xml"/>'
                                 '<BehaviorTree ID="Lib"><Work/></BehaviorTree></root>')
    lines = errors_of(tmp_path, '<root BTCPP_format="4" main_tree_to_execute="M">\n<include path="sub/lib.xml"/>\n'
                                '<BehaviorTree ID="M"><SubTree ID="Lib"/></BehaviorTree></root>', same_file=False)
    assert any(f"{sub / 'lib.xml'}:1: error: <include> cycle: t.xml -> lib.xml -> t.xml" in line for line in lines)
    (sub / "lib.xml").write_text('<root BTCPP_format="4"><BehaviorTree ID="Lib"><Work/></BehaviorTree></root>')
    tree, _clock = load(tmp_path, '<root BTCPP_format="4" main_tree_to_execute="M"><include path="sub/lib.xml"/>'
                                 '<BehaviorTree ID="M"><SubTree ID="Lib"/></BehaviorTree></root>', name="t.xml")
    assert tree.tick().name == "SUCCESS"


def test_later_passes_run_after_a_broken_element(tmp_path: Path) -> None:
    # A bad literal (pass 1) and an unwritten {key} (pass 3) on other lines are reported together,
    # and the broken element's problem is not reported a second time by pass 2.
    xml = ('<root BTCPP_format="4">\n<BehaviorTree ID="M">\n<Sequence>\n<Work ticks="many"/>\n'
           '<Work ticks="{never}"/>\n<Inverter><Work/><Work/></Inverter>\n</Sequence>\n</BehaviorTree>\n</root>')
    lines = errors_of(tmp_path, xml)
    assert [line.split(": error: ")[0].rsplit(":", 1)[1] for line in lines] == ["4", "6", "5"]
    assert "port 'ticks' (int): expected an integer" in lines[0]
    assert "Inverter needs exactly 1 child, it has 2" in lines[1]
    assert "reads {never}, which no port or script writes" in lines[2]


def test_a_broken_node_reads_are_not_checked(tmp_path: Path) -> None:
    # The node with the bad literal also reads an unwritten key: only its own error is reported.
    lines = errors_of(tmp_path, wrap('<Work ticks="many" result="{never}"/>'))
    assert "expected an integer" in one(lines)


@pytest.mark.parametrize("hiding", [
    '<Nope out="{k}"/>',                          # unknown node: what it writes is unknown
    '<Work cuont="{k}"/>',                        # misspelt output port
    '<Script code="k := "/>',                     # a script that does not compile
    '<AlwaysSuccess _onSuccess="k := "/>',         # a condition script that does not compile
    '<SubTree ID="Missing"/>',                    # a subtree not instantiated
])
def test_no_follow_on_unwritten_key_after_an_element_that_hides_writes(tmp_path: Path, hiding: str) -> None:
    lines = errors_of(tmp_path, wrap(f'<Sequence>{hiding}<Work ticks="{{k}}"/></Sequence>'))
    assert "reads {k}" not in one(lines)
