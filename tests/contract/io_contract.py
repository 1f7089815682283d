"""The digital I/O contract: one suite every `devices.interfaces.DigitalIO` implementation passes.

A test module subclasses `IOContract` and provides a ``harness`` fixture returning an `IOHarness`:
the connected device, one output and one input of it, a way to drive the input as the cell's wiring
would, and a way to let (bounded) time pass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from devices.base import OpStatus
from devices.interfaces import DigitalIO


@dataclass
class IOHarness:
    io: DigitalIO
    output: str
    input: str
    set_input: Callable[[str, bool], None]
    wait: Callable[[float], None]
    timeout_s: float = 2.0
    poll_s: float = 0.01

    def wait_until(self, condition: Callable[[], bool], timeout_s: float | None = None) -> bool:
        limit = self.timeout_s if timeout_s is None else timeout_s
        waited = 0.0
        while not condition():
            if waited >= limit:
                return False
            self.wait(self.poll_s)
            waited += self.poll_s
        return True

    def finish(self, status: OpStatus[None]) -> OpStatus[None]:
        assert self.wait_until(lambda: status.done), f"{status} did not finish in time"
        return status


class IOContract:
    """Behaviour every digital I/O keeps. Subclasses provide ``harness``."""

    def test_signals_name_their_direction(self, harness: IOHarness) -> None:
        signals = harness.io.signals()
        assert signals[harness.output] == "out"
        assert signals[harness.input] == "in"
        assert set(signals.values()) <= {"in", "out"}

    def test_an_output_written_reads_back(self, harness: IOHarness) -> None:
        io = harness.io
        for value in (True, False, True):
            status = harness.finish(io.write(harness.output, value))
            assert status.success, status.error
            assert harness.wait_until(lambda v=value: io.read(harness.output) == v)

    def test_an_input_follows_the_wiring(self, harness: IOHarness) -> None:
        io = harness.io
        for value in (True, False):
            harness.set_input(harness.input, value)
            assert harness.wait_until(lambda v=value: io.read(harness.input) == v)

    def test_writing_an_input_is_refused_at_once(self, harness: IOHarness) -> None:
        status = harness.io.write(harness.input, True)
        assert status.done and not status.success
        assert status.error is not None and status.error.code == "not_an_output"

    def test_an_unknown_signal_is_refused(self, harness: IOHarness) -> None:
        io = harness.io
        status = io.write("no_such_signal", True)
        assert status.done and not status.success
        assert status.error is not None and status.error.code == "unknown_signal"
        try:
            io.read("no_such_signal")
        except KeyError:
            pass
        else:
            raise AssertionError("reading an unknown signal must raise KeyError")

    def test_writing_one_output_leaves_the_others(self, harness: IOHarness) -> None:
        io = harness.io
        others = {name: io.read(name) for name, direction in io.signals().items()
                  if direction == "out" and name != harness.output}
        assert harness.finish(io.write(harness.output, True)).success
        assert {name: io.read(name) for name in others} == others
