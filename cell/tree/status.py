"""Node statuses: py-trees' `Status` plus BehaviorTree.CPP's SKIPPED.

A node's ``status`` attribute is always a py-trees `Status` (``INVALID`` is BT.CPP's IDLE). SKIPPED
is only ever *returned* by `Node.execute_tick()`, never stored: BT.CPP keeps a skipped node IDLE and
tells its parent SKIPPED, and so do we (``TreeNode::executeTick``, "preserve the IDLE state if
skipped").
"""

from __future__ import annotations

import enum

from py_trees.common import Status

__all__ = ["FAILURE", "IDLE", "RUNNING", "SKIPPED", "SUCCESS", "Skipped", "Status", "TickResult",
           "status_name"]


class Skipped(enum.Enum):
    SKIPPED = "SKIPPED"


SUCCESS = Status.SUCCESS
FAILURE = Status.FAILURE
RUNNING = Status.RUNNING
IDLE = Status.INVALID
SKIPPED = Skipped.SKIPPED

TickResult = Status | Skipped

_NAMES = {SUCCESS: "SUCCESS", FAILURE: "FAILURE", RUNNING: "RUNNING", IDLE: "IDLE", SKIPPED: "SKIPPED"}


def status_name(status: TickResult) -> str:
    """BT.CPP's spelling: SUCCESS, FAILURE, RUNNING, IDLE, SKIPPED."""
    return _NAMES[status]


def parse_status(text: str) -> TickResult:
    """A status written in a port (``Precondition else="SUCCESS"``)."""
    wanted = text.strip().upper()
    for status in (SUCCESS, FAILURE, RUNNING, IDLE, SKIPPED):
        if _NAMES[status] == wanted:
            return status
    raise ValueError(f"expected one of SUCCESS, FAILURE, RUNNING, SKIPPED, IDLE, got {text!r}")
