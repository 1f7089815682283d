"""The SCARA station with its robot over the serial link: the ClearCore adapter (pyserial) on a pty null
modem to the simulated controller, which moves the arm in real time."""

from __future__ import annotations

from pathlib import Path

from scara_station_kit import run, station, station_copy

from devices.scara.adapter import ClearCoreScara
from worlds.scara.world import ScaraCellWorld

# Faster axes and ramps than the shipped station, so two placements take seconds of wall time; the
# serial path and the controller's firmware are the same.
FAST = {
    r'^robot = \{.*\}$': 'robot = { kind = "clearcore", port = "/dev/ttyACM0", baud = 115200, poll_s = 0.02, '
                         'kinematics = { t1 = { max_speed = 6.0, max_accel = 60.0 }, t2 = { max_speed = 8.0, '
                         'max_accel = 80.0 }, d3 = { max_speed = 400.0, max_accel = 6000.0 } } }',
    r'^link = "stepped".*$': 'link = "serial"',
    r'^linear_speed = .*$': "linear_speed = 900.0",
    r'^linear_accel = .*$': "linear_accel = 9000.0",
    r'^joint_speed = .*$': "joint_speed = 6.0",
    r'^joint_accel = .*$': "joint_accel = 60.0",
}


def test_two_placements_over_the_serial_link(tmp_path: Path) -> None:
    path = station_copy(tmp_path, "serial_cell", replace=FAST)
    with station(path, parts=2, seed=4) as st:
        world = st.world
        assert isinstance(world, ScaraCellWorld)
        assert isinstance(world.robot, ClearCoreScara)
        run(st, max_sim_s=120.0)
        summary = st.summary()
        serial = world._serial
        assert serial is not None and serial.controller is not None
        executed = [verb for _, verb in serial.controller.sim_executed()]
        alarms = st.alarms.active()
    assert alarms == []
    assert summary["link"] == "serial"
    assert summary["placements"] == 2 and summary["in_hole"] == 2
    assert all(abs(e) <= 0.2 for p in summary["per_placement"] for e in p["error_mm"])
    # The moves went over the wire: joint moves to the clear pose, straight lines for pick and place.
    assert executed.count("MJ") >= 4 and executed.count("ML") >= 10
    assert world._serial is not None and world._serial.controller is None      # closed with the station
