"""The QC station's cycle on both image models (`[sim] image_model`, issue 19): the same parts get
the same verdicts whichever model renders the cameras' frames."""

from __future__ import annotations

from pathlib import Path

import pytest
from qc_kit import all_done, open_cell

from cell.tree.status import RUNNING
from worlds.imaging.camera_model import parts_image


@pytest.mark.parametrize("model", ["own", "independent"])
def test_good_and_bad_parts_get_their_verdicts_on_either_image_model(tmp_path: Path, model: str) -> None:
    cell = open_cell(tmp_path, parts=3, image_model=model)
    assert cell.world.image_model == model
    cameras = cell.world.cameras.values()
    assert all((cam.renderer is parts_image.render) == (model == "independent") for cam in cameras)
    cell.world.sim_next_part("l_part", good=True)
    cell.world.sim_next_part("plate", "hole_missing")
    cell.world.sim_next_part("bracket", good=True)
    assert cell.run(all_done, max_sim_s=120) is RUNNING
    done = cell.done()
    assert [p.part_type for p in done] == ["l_part", "plate", "bracket"]
    assert [p.verdict for p in done] == ["accept", "reject", "accept"]
    assert cell.world.audit(cell.parts()) == {"lost": 0, "disagreements": []}
    cell.finish()


def test_an_unknown_image_model_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(Exception, match="image_model"):
        open_cell(tmp_path, image_model="photoreal")
