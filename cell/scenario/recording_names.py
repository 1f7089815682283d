"""Names of the rerun recordings `cell scenario run --record DIR` writes: one per scenario, never shared.

A recording's segments are ``DIR/NAME-0001.rrd``, ``DIR/NAME-0002.rrd`` ... and the recorder numbers a new
one after those already there (a restarted station continues its recording). So two scenarios must
never get the same NAME, or the second would read as a later segment of the first: the library has a
``normal_cycle`` in nearly every station's folder. NAME is the scenario's path below the folder all the
run's scenarios have in common, its folders joined with ``-`` and always with the scenario's own folder:
``qc-normal_cycle``, ``starter-normal_cycle``; ``a-qc-x`` and ``b-qc-x`` for ``a/qc/x`` and ``b/qc/x``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from cell.scenario.loader import SUFFIX


def _stem(path: Path) -> str:
    name = path.name
    return name[: -len(SUFFIX)] if name.endswith(SUFFIX) else path.stem


def recording_name(path: Path) -> str:
    """The recording NAME of one scenario run on its own: its folder and its file name (``qc-normal_cycle``)."""
    path = Path(path).resolve()
    return "-".join(p for p in (path.parent.name, _stem(path)) if p)


def recording_names(paths: Sequence[Path]) -> list[str]:
    """The recording NAME of each scenario of one run, in order; no two alike.

    Relative to the run's common folder (with each scenario's own folder kept); a name that still
    repeats (the same file given twice, or ``a-b/c`` next to ``a/b-c``) gets ``-2``, ``-3`` ... in order.
    """
    resolved = [Path(p).resolve() for p in paths]
    if not resolved:
        return []
    common = Path(os.path.commonpath([p.parent for p in resolved]))
    names: list[str] = []
    for path in resolved:
        folders = path.parent.relative_to(common).parts or (path.parent.name,)
        base = name = "-".join(p for p in (*folders, _stem(path)) if p)
        count = 1
        while name in names:
            count += 1
            name = f"{base}-{count}"
        names.append(name)
    return names
