"""The one child loop of Sequence, Fallback, SequenceWithMemory, AsyncSequence and AsyncFallback
(`cell.tree.builtins.controls._Ordered`) against a model written from BT.CPP 4.10's rules: children in
order; the first that returns the stop status ends the node; a yielding node (the async ones and
SequenceWithMemory) gives the tick back after a child that started and finished in the same tick; a
node with memory resumes at the child that failed."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from treekit import load, run, wrap

# (skipped, ticks of RUNNING, result) of each child
Child = tuple[bool, int, str]
KINDS = {  # stop status, all-done status, yields, memory
    "Sequence": ("FAILURE", "SUCCESS", False, False),
    "Fallback": ("SUCCESS", "FAILURE", False, False),
    "AsyncSequence": ("FAILURE", "SUCCESS", True, False),
    "AsyncFallback": ("SUCCESS", "FAILURE", True, False),
    "SequenceWithMemory": ("FAILURE", "SUCCESS", True, True),
}


def model(kind: str, children: list[Child], activations: int) -> list[str]:
    """The root's status each tick, over `activations` runs of the node from its start."""
    stop_on, otherwise, yields, memory = KINDS[kind]
    out: list[str] = []
    current = 0
    for _ in range(activations):
        left: list[int | None] = [None] * len(children)   # None: idle
        skipped = 0
        while True:
            i, ended = current, None
            while i < len(children):
                skip, ticks, result = children[i]
                fresh = left[i] is None
                if skip and fresh:
                    status = "SKIPPED"
                    skipped += 1
                else:
                    if fresh:
                        left[i] = ticks
                    if left[i]:
                        left[i] -= 1   # type: ignore[operator]
                        break          # RUNNING: resumed here next tick
                    status, left[i] = result, None
                if status == stop_on:
                    ended, current = stop_on, (i if memory else 0)
                    break
                i += 1
                if yields and fresh and status != "SKIPPED" and i < len(children):
                    break              # the wake-up
            else:
                ended = "SKIPPED" if skipped == len(children) else otherwise
                current = 0
            if ended is not None:
                out.append(ended)
                break
            current = i
            out.append("RUNNING")
    return out


@pytest.fixture(scope="module", autouse=True)
def _deep_stack(tmp_path_factory: pytest.TempPathFactory) -> None:
    # Building a tree raises the recursion limit once per process (deep trees, `cell.tree.builder`):
    # let it happen before hypothesis notes the limit it restores.
    load(tmp_path_factory.mktemp("stack"), wrap("<AlwaysSuccess/>"))


children_st = st.lists(st.tuples(st.booleans(), st.integers(0, 2), st.sampled_from(["SUCCESS", "FAILURE"])),
                       min_size=1, max_size=5)


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(sorted(KINDS)), children=children_st)
def test_the_child_loop_follows_the_model(tmp_path_factory: pytest.TempPathFactory, kind: str,
                                          children: list[Child]) -> None:
    tmp_path: Path = tmp_path_factory.mktemp("loop")
    body = "".join(f'<Work ticks="{ticks}" result="{result}"' + (' _skipIf="true"' if skip else "") + "/>"
                   for skip, ticks, result in children)
    tree, clock = load(tmp_path, wrap(f"<{kind}>{body}</{kind}>"))
    got: list[str] = []
    for _ in range(2):   # a second run from where the first left the node (memory resumes there)
        got += run(tree, clock)
        clock.advance()
    assert got == model(kind, children, 2)
