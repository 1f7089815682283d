"""Each defect kind of seed 004 section 4 ends in the reject bin with its reason, and the record says so."""

from __future__ import annotations

from pathlib import Path

import pytest
from qc_kit import all_done, open_cell

from worlds.qc.places import REJECT_BIN

CASES = [
    ("disc", "dimension", {"width_out_of_tolerance", "height_out_of_tolerance"}),
    ("bracket", "dimension", {"width_out_of_tolerance", "height_out_of_tolerance"}),
    ("plate", "hole_missing", {"hole_missing"}),
    ("bracket", "hole_extra", {"hole_extra"}),
    ("l_part", "hole_diameter", {"hole_diameter_out_of_tolerance"}),
    ("plate", "unknown_shape", {"unknown_shape"}),
]


@pytest.mark.parametrize(("name", "defect", "possible"), CASES, ids=[f"{n}-{d}" for n, d, _ in CASES])
def test_a_defective_part_goes_to_the_reject_bin_with_its_reason(tmp_path: Path, name: str, defect: str,
                                                                 possible: set[str]) -> None:
    cell = open_cell(tmp_path, seed=len(name) + len(defect), parts=1)
    cell.world.sim_next_part(name, defect)
    cell.run(all_done, max_sim_s=60)
    (record,) = cell.done()
    part = cell.world.places.reject_bin[0]
    assert part.made is not None and part.made.defect == defect
    truth = set(part.made.truth_reasons)
    assert truth and truth <= possible
    assert record.verdict == "reject" and record.destination == REJECT_BIN
    assert set(record.reasons or ()) == truth
    assert record.measurement["verdict"] == "reject"
    if defect == "unknown_shape":
        assert record.part_type == "unknown" and part.made.true_type is None
    else:
        assert record.part_type == name
    assert cell.world.audit(cell.parts()) == {"lost": 0, "disagreements": []}
    assert cell.problems == [] and cell.alarms() == []
    cell.finish()
