"""`cell validate` of a station: TOML, XML, node, port and station-table problems in one run, each at its
file and line, on stderr; one OK line on success; --json."""

from __future__ import annotations

import json
from pathlib import Path

from station_files import cell, line_of, problems, qc_copy

PHOTO = 'photo = "500;-330;194.3;-2.22144;2.22144;0"'


def test_a_misspelt_pose_a_node_names_is_reported_at_the_node(tmp_path: Path) -> None:
    qc_copy(tmp_path, ("qc_subtrees.xml", 'pose="photo"', 'pose="pikc"'))
    proc = cell("validate", str(tmp_path / "qc_station.toml"))
    assert proc.returncode == 1
    at = line_of(tmp_path / "qc_subtrees.xml", 'pose="pikc"')
    assert problems(proc) == [f"{tmp_path / 'qc_subtrees.xml'}:{at}: error: MoveTo port 'pose': no pose 'pikc' in "
                              "the station's [poses] (photo)"]


def test_a_misspelt_joint_position_is_reported_through_the_tree_file_too(tmp_path: Path) -> None:
    qc_copy(tmp_path, ("qc_station.xml", 'joints="ready"', 'joints="raedy"'))
    proc = cell("validate", str(tmp_path / "qc_station.xml"))
    assert proc.returncode == 1
    (line,) = problems(proc)
    at = line_of(tmp_path / "qc_station.xml", 'joints="raedy"')
    assert line.startswith(f"{tmp_path / 'qc_station.xml'}:{at}: error: MoveHome port 'joints': no joint position "
                           "'raedy' in the station's [joints] (")


def test_a_malformed_pose_an_unknown_motion_key_and_xml_problems_come_in_one_run(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.toml", PHOTO, 'photo = "500;-330;x"'),
                   ("qc_station.toml", "linear_speed = 250.0", "linear_sped = 250.0"),
                   ("qc_station.xml", 'joints="ready"', 'joints="raedy"'),
                   ("qc_subtrees.xml", "<MoveTo ", "<MoveToo "))
    proc = cell("validate", str(toml))
    assert proc.returncode == 1
    found = problems(proc)
    xml, sub = tmp_path / "qc_station.xml", tmp_path / "qc_subtrees.xml"
    assert f"{sub}:{line_of(sub, '<MoveToo ')}: error: unknown node 'MoveToo' (did you mean 'MoveTo'?)" in found
    assert (f"{toml}:{line_of(toml, 'photo = ')}: error: poses.photo: a pose is 'x;y;z;rx;ry;rz' (6 numbers, mm "
            "and rad), got '500;-330;x'") in found
    assert any(p.startswith(f"{toml}:{line_of(toml, 'linear_sped')}: error: motion.linear_sped: unknown key")
               for p in found), found
    assert any(p.startswith(f"{xml}:{line_of(xml, 'raedy')}: error: MoveHome port 'joints': no joint position")
               for p in found), found
    assert len(found) == len(set(found)) == 4, found


def test_a_broken_photo_pose_is_reported_once_though_two_tables_read_it(tmp_path: Path) -> None:
    # [calibration.flange_camera] at_pose = "photo" reads [poses] too: one problem, not a follow-on.
    toml = qc_copy(tmp_path, ("qc_station.toml", PHOTO, 'photo = "500;-330;nan;0;0;0"'))
    proc = cell("validate", str(toml))
    assert problems(proc) == [f"{toml}:{line_of(toml, 'photo = ')}: error: poses.photo: expected finite numbers, "
                              "got '500;-330;nan;0;0;0'"]


def test_a_toml_error_does_not_hide_the_tree_s_problems(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.toml", "[station]", "[station]\nname = oops"),
                   ("qc_subtrees.xml", "<MoveTo ", "<MoveToo "))
    sub = tmp_path / "qc_subtrees.xml"
    for target in ("qc_station.toml", "qc_station.xml"):
        found = problems(cell("validate", str(tmp_path / target)))
        assert found[0].startswith(f"{toml}:{line_of(toml, 'name = oops')}: error: not valid TOML"), found
        assert f"{sub}:{line_of(sub, '<MoveToo ')}: error: unknown node 'MoveToo' (did you mean 'MoveTo'?)" in found


def test_config_errors_of_several_tables_and_the_tree_come_together(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.toml", "[station]", "[statoin]\nx = 1\n[station]"),
                   ("qc_station.toml", "linear_speed = 250.0", "linear_speed = -1.0"),
                   ("qc_station.xml", 'joints="ready"', 'joints="ready" speed="fast"'))
    found = problems(cell("validate", str(toml)))
    assert any(p.startswith(f"{toml}:{line_of(toml, '[statoin]')}: error: statoin: unknown table") for p in found)
    assert f"{toml}:{line_of(toml, 'linear_speed')}: error: motion.linear_speed: expected a positive number, " \
           "got -1" in found
    assert any("port 'speed' (double)" in p for p in found), found


def test_ok_line_on_success_and_json_either_way(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path)
    proc = cell("validate", str(toml))
    assert proc.returncode == 0 and proc.stderr == ""
    assert proc.stdout.splitlines() == [f"OK: 1 file valid ({toml})"]
    proc = cell("validate", str(toml), "--json")
    assert proc.returncode == 0 and json.loads(proc.stdout) == {"ok": True, "files": [str(toml)], "problems": []}
    qc_copy(tmp_path, ("qc_station.toml", "linear_speed = 250.0", "linear_sped = 250.0"))
    proc = cell("validate", str(toml), "--json")
    assert proc.returncode == 1
    out = json.loads(proc.stdout)
    assert out["ok"] is False
    assert [(p["path"], p["line"]) for p in out["problems"]] == [(str(toml), line_of(toml, "linear_sped"))]
    assert out["problems"][0]["message"].startswith("motion.linear_sped: unknown key")
    assert problems(proc)[0].startswith(f"{toml}:{line_of(toml, 'linear_sped')}: error: motion.linear_sped")


def test_a_node_that_needs_a_table_the_station_lacks_is_reported_at_the_node(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path)
    kept, dropping = [], False
    for line in toml.read_text(encoding="utf-8").splitlines():
        if line.startswith("["):
            dropping = line.startswith("[storage")
        if not dropping:
            kept.append(line)
    toml.write_text("\n".join(kept) + "\n", encoding="utf-8")
    found = problems(cell("validate", str(toml)))
    xml = tmp_path / "qc_station.xml"
    assert found == [f"{xml}:{line_of(xml, '<AcceptOrReject ')}: error: AcceptOrReject reads the station's "
                     "[storage] table (storage pallet and reject bin), which the station file does not have"]


def test_a_line_file_checks_each_station_s_tables_and_pose_names(tmp_path: Path) -> None:
    from cell.station.config import shipped_trees_dir

    src = shipped_trees_dir()
    for f in src.iterdir():
        if f.is_file() and (f.name.startswith(("line", "qc_")) or f.suffix == ".toml"):
            (tmp_path / f.name).write_bytes(f.read_bytes())
        elif f.is_dir():
            (tmp_path / f.name).mkdir()
            for g in f.iterdir():
                if g.is_file():
                    (tmp_path / f.name / g.name).write_bytes(g.read_bytes())
    amr = tmp_path / "line_amr.xml"
    amr.write_text(amr.read_text(encoding="utf-8").replace('pose="dock"', 'pose="dokc"'), encoding="utf-8")
    scara = tmp_path / "line_scara.toml"
    scara.write_text(scara.read_text(encoding="utf-8").replace("[motion]", "[motion]\nlinear_sped = 1.0", 1),
                     encoding="utf-8")
    found = problems(cell("validate", str(tmp_path / "line.toml")))
    assert any(p.startswith(f"{amr}:{line_of(amr, 'dokc')}: error: MoveTo port 'pose': no pose 'dokc' in the "
                            "station's [poses]") for p in found), found
    assert any(p.startswith(f"{scara}:{line_of(scara, 'linear_sped')}: error: motion.linear_sped: unknown key")
               for p in found), found
    assert len(found) == 2, found


def test_a_station_given_as_its_toml_and_its_xml_has_each_problem_reported_once(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_subtrees.xml", 'pose="photo"', 'pose="pikc"'))
    proc = cell("validate", str(toml), str(tmp_path / "qc_station.xml"))
    assert proc.returncode == 1
    at = line_of(tmp_path / "qc_subtrees.xml", 'pose="pikc"')
    assert problems(proc) == [f"{tmp_path / 'qc_subtrees.xml'}:{at}: error: MoveTo port 'pose': no pose 'pikc' in "
                              "the station's [poses] (photo)"]
    assert "1 problem in 2 file(s)" in proc.stderr
