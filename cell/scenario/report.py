"""How scenario results are shown to a person: one line per scenario, and for a failure the first
broken expectation with its tick, time and signals, then the last events before it. A scenario with
a ``known_failure`` that still fails is XFAIL (shown, not counted as a failure); one that passes is
XPASS, which is counted: the bug is fixed and the scenario should say so."""

from __future__ import annotations

from cell.scenario.result import ScenarioResult

TAIL = 8


def result_lines(result: ScenarioResult, *, tail: int = TAIL) -> list[str]:
    verdict = result.outcome.upper()
    lines = [f"{verdict:<5} {result.name}  ({result.path})  sim {result.sim_time_s:.2f} s  "
             f"wall {result.wall_time_s:.2f} s"]
    if result.outcome == "xpass":
        lines.append(f"      it passes now, though it is known to fail ({result.known_failure}): remove "
                     "known_failure from its [scenario] table")
    if result.outcome == "xfail":
        lines.append(f"      known failure: {result.known_failure}")
    if result.passed:
        return lines
    first, *others = result.failures
    lines.extend("      " + line for line in first.lines())
    if others:
        lines.append(f"      ... and {len(others)} more broken expectation(s) after the run:")
        lines.extend("      " + other.headline() for other in others)
    if tail and result.log:
        lines.append("      last events:")
        lines.extend("        " + line for line in result.log[-tail:])
    return lines


def failure_text(result: ScenarioResult) -> str:
    """The whole story of a failed scenario, for a pytest report."""
    lines = result_lines(result, tail=20)
    lines.append(f"ended by: {result.ended_by}; {result.ticks} ticks")
    return "\n".join(lines)
