"""`CycleWatch` on small trees: cycles counted at the loop's child, "nothing of the cycle done yet",
the failing chain through a Fallback, and the first alarm of the failing tick as the root cause."""

from __future__ import annotations

from pathlib import Path

from cell.alarms import AlarmLog
from cell.clock import SimClock
from cell.run.cycles import CycleWatch
from cell.services import Services
from cell.tree.loader import load_tree
from cell.tree.node import Action, TreeContext
from cell.tree.ports import INT, STR, InputPort
from cell.tree.registry import NodeRegistry
from cell.tree.status import FAILURE, RUNNING, SUCCESS, Status
from cell.tree.tree import Tree


class Step(Action):
    """RUNNING for `ticks` ticks, then `result`; a FAILURE with `alarm` raises that alarm first."""

    PORTS = (InputPort("ticks", INT, 0, "ticks of RUNNING"), InputPort("result", STR, "SUCCESS", "the end"),
             InputPort("alarm", STR, "", "an alarm code raised on failure"))
    ASYNC = True

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.left = 0

    def initialise(self) -> None:
        self.left = self.get_input("ticks")

    def update(self) -> Status:
        if self.left > 0:
            self.left -= 1
            return RUNNING
        if self.get_input("result") == "SUCCESS":
            return SUCCESS
        if self.get_input("alarm"):
            alarms = self.ctx.services.alarms
            assert alarms is not None
            alarms.raise_alarm("disk", "no space left on device", code=self.get_input("alarm"))
        self.feedback_message = "step failed"
        return FAILURE


def _tree(tmp_path: Path, body: str) -> tuple[Tree, SimClock, AlarmLog, CycleWatch]:
    path = tmp_path / "t.xml"
    path.write_text(f'<root BTCPP_format="4" main_tree_to_execute="Main"><BehaviorTree ID="Main">{body}'
                    '</BehaviorTree></root>', encoding="utf-8")
    registry = NodeRegistry.with_builtins()
    registry.register(Step)
    clock = SimClock(0.01)
    alarms = AlarmLog(clock.now)
    tree = load_tree(path, registry, TreeContext(clock=clock, services=Services(alarms=alarms)))
    return tree, clock, alarms, CycleWatch(tree, alarms)


def _tick(tree: Tree, clock: SimClock, watch: CycleWatch, n: int) -> None:
    """Up to `n` ticks, stopping where a run stops: when the tree ends (it would restart next tick)."""
    for _ in range(n):
        result = tree.tick()
        watch.after_tick(result)
        if result is not RUNNING:
            return
        clock.advance()


CYCLE = ('<KeepRunningUntilFailure><Sequence name="cycle">'
         '<Step name="wait for a part" ticks="{wait}"/><Step name="carry" ticks="5"/>'
         '<Step name="press" ticks="{press}"/></Sequence></KeepRunningUntilFailure>')


def test_a_cycle_counts_when_the_loop_child_succeeds_and_resting_means_nothing_of_it_done(tmp_path: Path) -> None:
    tree, clock, _, watch = _tree(tmp_path, CYCLE.format(wait=2, press=3))
    assert watch.cycle is not None and watch.cycle.name == "cycle"
    _tick(tree, clock, watch, 1)
    assert watch.cycles == 0 and watch.between_cycles(0)       # waiting for a part: nothing done yet
    _tick(tree, clock, watch, 6)
    assert watch.doing() == "carry" or watch.doing() == "press"
    assert not watch.between_cycles(0)                          # the part is being carried
    _tick(tree, clock, watch, 20)
    assert watch.cycles >= 1 and watch.between_cycles(0)


def test_a_tree_without_a_loop_rests_only_when_it_succeeded(tmp_path: Path) -> None:
    tree, clock, _, watch = _tree(tmp_path, '<Sequence><Step name="a" ticks="3"/></Sequence>')
    _tick(tree, clock, watch, 1)
    assert not watch.between_cycles(0)
    _tick(tree, clock, watch, 5)
    assert watch.ended is SUCCESS and watch.between_cycles(0)


def test_the_failing_chain_skips_a_fallback_branch_that_failed_first(tmp_path: Path) -> None:
    tree, clock, _, watch = _tree(tmp_path, '<Sequence name="shift"><Fallback name="a part">'
                                            '<Step name="already holding one" result="FAILURE"/>'
                                            '<Step name="pick" ticks="2" result="FAILURE"/></Fallback></Sequence>')
    _tick(tree, clock, watch, 5)
    assert watch.ended is FAILURE and watch.failure is not None
    assert watch.failure.node == "pick" and watch.failure.cause is None
    assert str(watch.failure) == "pick: step failed"
    assert not watch.between_cycles(0)                           # a failed tree did not finish its work


def test_the_first_alarm_of_the_failing_tick_is_the_root_cause(tmp_path: Path) -> None:
    tree, clock, alarms, watch = _tree(tmp_path, '<Fallback name="a part">'
                                                 '<Step name="already holding one" result="FAILURE"/>'
                                                 '<Step name="save" ticks="1" result="FAILURE" alarm="disk_full"/>'
                                                 '</Fallback>')
    alarms.raise_alarm("earlier", "an alarm of an earlier tick is not this failure's cause", code="old")
    clock.advance()
    _tick(tree, clock, watch, 4)
    assert watch.failure is not None and watch.failure.cause is not None
    assert watch.failure.cause.code == "disk_full" and watch.failure.node == "save"
    assert str(watch.failure).startswith("disk: no space left on device (disk_full")
