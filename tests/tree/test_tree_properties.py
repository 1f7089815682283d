"""Property tests over generated trees: the loader never crashes, ticking is deterministic, and every
action that starts is finished or halted exactly once (no RUNNING node is left behind)."""

from __future__ import annotations

from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from treekit import Work, load

from cell.errors import SourceError, SourceErrors
from cell.tree.document import load_document
from cell.tree.status import RUNNING

LEAF = st.one_of(
    st.builds(lambda t, r: f'<Work ticks="{t}" result="{r}"/>', st.integers(0, 3), st.sampled_from(["SUCCESS", "FAILURE"])),
    st.just("<AlwaysSuccess/>"), st.just("<AlwaysFailure/>"),
    st.builds(lambda ms: f'<Sleep msec="{ms}"/>', st.sampled_from([0, 10, 30])),
    st.builds(lambda flag: f'<Work ticks="1" _skipIf="{flag}"/>', st.sampled_from(["true", "false"])),
)
CONTROLS = ["Sequence", "Fallback", "ReactiveSequence", "ReactiveFallback", "SequenceWithMemory", "ParallelAll"]
DECORATORS = ['<Inverter>{}</Inverter>', '<ForceSuccess>{}</ForceSuccess>', '<Repeat num_cycles="2">{}</Repeat>',
              '<RetryUntilSuccessful num_attempts="2">{}</RetryUntilSuccessful>', '<Timeout msec="40">{}</Timeout>',
              '<Delay delay_msec="20">{}</Delay>', '<RunOnce then_skip="false">{}</RunOnce>']


def _tree(children: st.SearchStrategy[str]) -> st.SearchStrategy[str]:
    control = st.builds(lambda name, kids: f"<{name}>{''.join(kids)}</{name}>", st.sampled_from(CONTROLS),
                        st.lists(children, min_size=1, max_size=4))
    decorated = st.builds(lambda d, kid: d.format(kid), st.sampled_from(DECORATORS), children)
    return st.one_of(control, decorated)


TREES = st.recursive(LEAF, _tree, max_leaves=12)


def _trace(tmp_path: Path, body: str) -> tuple[list[str], list[tuple[str, str]], bool]:
    xml = f'<root BTCPP_format="4"><BehaviorTree ID="M">{body}</BehaviorTree></root>'
    tree, clock = load(tmp_path, xml)
    results = []
    for _ in range(200):
        result = tree.tick()
        results.append(result.name)
        if result is not RUNNING:
            break
        clock.advance()
    tree.halt()
    left_running = any(node.status is RUNNING for node in tree.nodes)
    return results, list(Work.trace.events), left_running


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=TREES)
def test_generated_trees_tick_deterministically_and_balance_lifecycles(tmp_path: Path, body: str) -> None:
    first = _trace(tmp_path, body)
    second = _trace(tmp_path, body)
    assert first == second
    _results, events, left_running = first
    assert not left_running
    starts = sum(1 for kind, _ in events if kind == "start")
    ends = sum(1 for kind, _ in events if kind in ("done", "halt"))
    assert starts == ends, events


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=TREES, cut=st.integers(0, 400), junk=st.text(alphabet='<>/="{} abc&;', max_size=6))
def test_loader_rejects_damaged_files_with_a_located_error(tmp_path: Path, body: str, cut: int, junk: str) -> None:
    xml = f'<root BTCPP_format="4"><BehaviorTree ID="M">{body}</BehaviorTree></root>'
    cut = min(cut, len(xml))
    damaged = xml[:cut] + junk + xml[cut + len(junk):]
    path = tmp_path / "d.xml"
    path.write_text(damaged, encoding="utf-8")
    try:
        load(tmp_path, damaged, name="d.xml")
    except SourceErrors as exc:
        assert exc.errors and all(e.path == str(path) and e.line is not None for e in exc.errors)
    except SourceError as exc:
        assert exc.path == str(path)


def test_document_of_generated_tree_lists_one_tree(tmp_path: Path) -> None:
    path = tmp_path / "x.xml"
    path.write_text('<root BTCPP_format="4"><BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree></root>')
    assert list(load_document(path).trees) == ["A"]
