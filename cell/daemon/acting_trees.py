"""The station file's ``[lifecycle]`` table: which tree runs in which PackML acting state.

The main tree runs in Execute. Each acting state may name another ``<BehaviorTree>`` of the station's
XML (TR88.00.02 leaves the work of an acting state to the machine builder)::

    [lifecycle]
    starting = "StartTree"      # lamps on, conveyor running, ...
    stopping = "StopTree"       # finish or stop the move, vacuum kept on while a part is held
    aborting = "AbortTree"      # stop the robot now, hot air off
    resetting = "HomeTree"

Keys: starting, stopping, aborting, holding, unholding, suspending, unsuspending, resetting, clearing,
completing. An acting state without a tree completes at once. A name that is not a tree in the file
is a config error with the file and line of the key.
"""

from __future__ import annotations

from cell.lifecycle import PackMLState
from cell.station.config import StationConfig
from cell.tree.document import TreeDocument

S = PackMLState

ACTING_KEYS: dict[str, PackMLState] = {
    "starting": S.Starting, "stopping": S.Stopping, "aborting": S.Aborting, "holding": S.Holding,
    "unholding": S.Unholding, "suspending": S.Suspending, "unsuspending": S.Unsuspending,
    "resetting": S.Resetting, "clearing": S.Clearing, "completing": S.Completing,
}


def read_acting_trees(config: StationConfig, document: TreeDocument) -> dict[PackMLState, str]:
    """Acting state -> tree ID, each checked against the trees of `document` (the station's XML)."""
    table = config.table("lifecycle")
    main = document.main_tree()
    found: dict[PackMLState, str] = {}
    for key, state in ACTING_KEYS.items():
        tree_id = table.get_str(key, None)
        if tree_id is None:
            continue
        if tree_id == main:
            raise table.error(key, f"'{tree_id}' is the main tree, which runs in Execute: name a tree of its "
                                   f"own for {state.name}")
        if tree_id not in document.trees:
            known = ", ".join(t for t in document.trees if t != main) or "none besides the main tree"
            raise table.error(key, f"no <BehaviorTree ID=\"{tree_id}\"> in {document.path} (trees: {known})")
        found[state] = tree_id
    if "execute" in table:
        raise table.error("execute", "Execute runs the main tree (main_tree_to_execute in the XML)")
    table.finish()
    return found
