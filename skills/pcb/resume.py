"""Where a component goes on after the station was halted in the middle of it.

The daemon halts the main tree on Hold, Stop, Suspend and Abort and ticks it again from its root on
Unhold, Start and Unsuspend (docs/daemon.md). `NextComponent` then finds the record of the component
it last began still in progress, and its last committed step and the nozzle's vacuum switch say
where the part is, so what is done is not done twice and what was cut short is done again safely:

- **dropped** (in the scrap bin): only the check that the board is clear is left;
- **lifted** (on the nozzle, vacuum held through the halt), or **measured** with the vacuum switch
  reading a part (the halt came during the lift, after the part left its pads): take it to the scrap
  bin, with the same record;
- anything earlier (**started**, **aligned**, or **measured** with nothing on the nozzle): the part is
  still on the board. Its hot air went off at the halt and the joints froze again, so a dwell cannot
  simply go on: a repair technician would heat it again from the preheat. The attempt is recorded as
  *interrupted* (its record says how far it got: a part that has had one more thermal cycle) and
  the component is done again from its alignment (it may have shifted on molten solder, or been
  touched while the cell was held) under a new record that names the old one.
"""

from __future__ import annotations

from dataclasses import dataclass

# What the tree is told: carry on after this step ("" = from the start, with a new record).
AFRESH = ""
AFTER_LIFT = "lifted"
AFTER_DROP = "dropped"


@dataclass(frozen=True)
class Resumption:
    """How a halted component goes on: `after` is the step it carries on after (`AFRESH`,
    `AFTER_LIFT`, `AFTER_DROP`); `lifted_in_halt` means the record must be told of a lift it did
    not see (the halt came in the middle of it)."""

    after: str
    lifted_in_halt: bool = False

    @property
    def redo(self) -> bool:
        return self.after == AFRESH


def resumption(last_step: str | None, part_on_nozzle: bool) -> Resumption:
    """Where a component whose record stopped at `last_step` goes on, with the vacuum switch reading
    `part_on_nozzle` now (see the module docstring)."""
    if last_step == "dropped":
        return Resumption(AFTER_DROP)
    if last_step == "lifted":
        # The tree checks the nozzle still holds it before it drops it in the bin.
        return Resumption(AFTER_LIFT)
    if last_step == "measured" and part_on_nozzle:
        # Desoldering is the only step after the measurement, and it lets go of a part it has not
        # lifted off its pads yet when it is halted: a part on the nozzle now came off in the lift.
        return Resumption(AFTER_LIFT, lifted_in_halt=True)
    return Resumption(AFRESH)
