"""`cell validate` checks a tree's device ports against the kinds in the station's [devices], as the
station build checks them against the built devices, without building or connecting anything: a role
of the wrong kind is a file:line error, and what the build accepts validate accepts."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from station_files import cell, line_of, problems, qc_copy

from cell.station.config import shipped_trees_dir
from cell.station.device_types import declared_device_types
from cell.station.line import Line, LineOptions
from cell.station.runtime import Station, StationOptions
from cell.tree.builder import _provides
from devices.interfaces import Camera, DigitalIO, Robot, VacuumGripper
from skills.sorting.slaves import SlaveBus

PORT_INTERFACES = (Robot, DigitalIO, VacuumGripper, Camera, SlaveBus)


def test_a_port_naming_a_role_of_the_wrong_kind_is_an_error_at_the_node(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path, ("qc_station.xml", '<MoveHome name="go to ready" joints="ready"/>',
                              '<MoveHome name="go to ready" joints="ready" robot="gripper"/>'),
                   ("qc_station.xml", 'signal="digital_in0" level="true"/>',
                    'signal="digital_in0" level="true" io="gripper"/>'))
    proc = cell("validate", str(toml))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    xml = tmp_path / "qc_station.xml"
    robot_at, io_at = line_of(xml, 'robot="gripper"'), line_of(xml, 'io="gripper"')
    assert problems(proc) == [
        f"{xml}:{robot_at}: error: MoveHome: device 'robot': role 'gripper' (io_vacuum) is not a Robot",
        f"{xml}:{io_at}: error: WaitForDigitalInput: device 'io': role 'gripper' (io_vacuum) is not a DigitalIO"]


def test_an_alias_and_the_old_sim_spelling_are_checked_as_the_kind_they_name(tmp_path: Path) -> None:
    toml = qc_copy(tmp_path)
    config_types = declared_device_types(Station.open(toml, options=StationOptions(sim=True)).config)
    assert config_types["io"] is config_types["robot"]
    assert all(_provides(config_types["io"], i) for i in (Robot, DigitalIO))
    assert not _provides(config_types["gripper"], Robot) and _provides(config_types["gripper"], VacuumGripper)


# The shipped stations with a world of their own, and the line (its three stations on the zone-line world).
SHIPPED = ("pcb_repair", "qc_station", "scara_pick_place", "sorting_line")


def _shipped_stations() -> list[Station]:
    logging.disable(logging.WARNING)   # the deprecated spellings of the line's station files
    try:
        stations = [Station.open(shipped_trees_dir() / f"{name}.toml", options=StationOptions(sim=True))
                    for name in SHIPPED]
        stations.extend(Line.open(shipped_trees_dir() / "line.toml", options=LineOptions(sim=True)).stations.values())
    finally:
        logging.disable(logging.NOTSET)
    return stations


@pytest.fixture(scope="module")
def shipped() -> list[Station]:
    return _shipped_stations()


def test_every_declared_kind_provides_what_its_built_devices_provide(shipped: list[Station]) -> None:
    # validate must never refuse what runs: each kind declares at least the interfaces its devices have.
    checked = set()
    for station in shipped:
        declared = declared_device_types(station.config)
        for role, device in station.devices.items():
            cls = declared[role]
            assert cls is not None, (station.config.path, role)
            for interface in PORT_INTERFACES:
                if _provides(type(device), interface):
                    assert _provides(cls, interface), (station.config.path, role, cls.__name__, interface)
            checked.add(cls.__name__)
    assert {"ur_rtde", "io_vacuum", "opencv", "clearcore", "amr", "modbus_slave_arms"} <= checked, checked
