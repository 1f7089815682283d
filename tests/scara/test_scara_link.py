"""The real ClearCore adapter over a real pty link against the simulated controller: moves, I/O, stop,
and every line fault of issue 10 ending in a clear `DeviceFault`, never a hang and never a wrong move."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from scara_link_helpers import Link, close_link, open_link, wait_done, wait_for

from algo.geometry import Pose
from devices.base import DeviceFault
from devices.factory import BuildContext
from devices.params import ConfigError, TomlSource
from devices.scara.adapter import ClearCoreScara, build
from devices.scara.kinematics import ScaraKinematics

KIN = ScaraKinematics()
FAR = (1.5, -1.2, 150.0)      # a joint target far enough away that the move takes about a second


def _fault_after(link: Link, code: str) -> DeviceFault:
    assert wait_for(lambda: link.robot.fault() is not None, 3.0), "no fault latched"
    fault = link.robot.fault()
    assert fault is not None
    assert fault.code == code, fault
    return fault


def _moves_executed(link: Link) -> list[tuple[int, str]]:
    return [(seq, verb) for seq, verb in link.controller.sim_executed() if verb in ("MJ", "ML")]


def test_moves_and_io_over_the_serial_link(link: Link) -> None:
    robot = link.robot
    assert robot.fault() is None and robot.state().mode == "RUNNING"
    assert wait_done(robot.move_joints((0.4, 1.1, 30.0), 2.0, 8.0)).success
    assert robot.joint_positions() == pytest.approx((0.4, 1.1, 30.0), abs=1e-3)
    target = Pose(320.0, 120.0, 15.0)
    assert wait_done(robot.move_linear(target, 300.0, 2000.0)).success
    # Within a motor count or two at the 470 mm reach (6400 counts/rev through the 5:1 belt).
    assert robot.tcp_pose().distance_to(target) < 0.2
    assert wait_done(robot.write("io3", True)).success
    assert robot.read("io3") and link.controller.sim_outputs() == 1 << 3
    link.controller.sim_set_input("a10", True)
    assert wait_for(lambda: robot.read("a10"))
    assert not robot.read("di6")
    with pytest.raises(KeyError):
        robot.read("digital_in0")
    assert robot.write("di6", True).error is not None          # an input
    assert robot.write("io9", True).error is not None          # not a signal


def test_unreachable_targets_are_refused_before_the_wire(link: Link) -> None:
    robot = link.robot
    assert robot.reach_error(Pose(900.0, 0.0, 0.0)) is not None
    for status, code in ((robot.move_linear(Pose(900.0, 0.0, 0.0), 100.0, 100.0), "unreachable"),
                         (robot.move_linear(Pose(math.nan, 0.0, 0.0), 100.0, 100.0), "bad_target"),
                         (robot.move_joints((0.0, 0.0, 0.0), 1.0, 1.0), "joint_limit"),   # straight arm
                         (robot.move_joints((0.0, 1.0), 1.0, 1.0), "bad_target"),
                         (robot.move_joints((0.0, 1.0, 0.0), math.nan, 1.0), "bad_speed")):
        assert status.done and status.error is not None and status.error.code == code, status
    assert _moves_executed(link) == []
    assert robot.fault() is None


def test_a_move_interrupted_by_stop_ends_stopped_short_of_its_target(link: Link) -> None:
    robot = link.robot
    start = robot.joint_positions()
    status = robot.move_joints(FAR, 1.0, 4.0)
    assert wait_for(lambda: robot.joint_positions()[0] > 0.1)     # under way, well short of 1.5 rad
    robot.stop()
    assert status.done and status.error is not None and status.error.code == "stopped"
    assert wait_for(lambda: not link.controller.sim_moving() and not robot.state().moving)
    stopped_at = link.controller.sim_joints()
    assert start[0] + 0.1 < stopped_at[0] < FAR[0] - 0.05
    assert wait_for(lambda: robot.joint_positions() == pytest.approx(stopped_at, abs=1e-6))
    # The arm is usable at once: the next move starts from where it stopped.
    assert wait_done(robot.move_joints((0.2, 1.0, 20.0), 2.0, 8.0)).success


def test_a_move_while_one_runs_is_refused(link: Link) -> None:
    first = link.robot.move_joints(FAR, 1.0, 4.0)
    second = link.robot.move_joints((0.1, 1.0, 0.0), 1.0, 4.0)
    assert second.error is not None and second.error.code == "busy"
    link.robot.stop()
    assert first.done


def test_garbage_on_the_line_is_a_fault(link: Link) -> None:
    link.faults.garbage_next()
    fault = _fault_after(link, "garbage")
    assert "garbage" in fault.reason
    assert link.robot.move_joints((0.1, 1.0, 0.0), 1.0, 4.0).error is fault
    assert link.robot.state().mode == "DISCONNECTED"


def test_a_reply_with_a_wrong_checksum_is_a_fault(link: Link) -> None:
    link.faults.corrupt_next()
    assert "checksum" in _fault_after(link, "bad_checksum").reason


def test_an_out_of_order_reply_is_a_fault(link: Link) -> None:
    link.faults.resequence_next(delta=5)
    assert "out-of-order" in _fault_after(link, "out_of_order").reason


def test_a_duplicated_reply_is_a_fault(link: Link) -> None:
    link.faults.duplicate_next()
    assert "duplicated" in _fault_after(link, "duplicate_reply").reason


def test_a_silent_controller_fails_the_move_and_the_arm_stops(link: Link) -> None:
    status = link.robot.move_joints(FAR, 1.0, 4.0)
    assert wait_for(lambda: link.controller.sim_moving())
    link.modem.silence("b>a")
    assert "silent" in _fault_after(link, "timeout").reason
    assert status.done and status.error is not None and status.error.code == "timeout"
    # The adapter's last word is a STOP (the line to the controller still works): never a runaway.
    assert wait_for(lambda: not link.controller.sim_moving(), 3.0)
    assert abs(link.controller.sim_joints()[0] - FAR[0]) > 0.05


def test_a_slow_line_within_the_reply_timeout_still_moves_exactly() -> None:
    slow = open_link(reply_timeout_s=1.0, watchdog_s=2.0)
    try:
        slow.modem.delay_s.update({"a>b": 0.1, "b>a": 0.1})   # 200 ms round trip, the adapter waits 1 s
        status = wait_done(slow.robot.move_joints(FAR, 1.0, 4.0), 10.0)
        assert status.success, status.error
        assert slow.robot.fault() is None
        assert slow.controller.sim_joints() == pytest.approx(FAR, abs=1e-3)     # a motor count or two
    finally:
        close_link(slow)


def test_a_line_slower_than_the_reply_timeout_is_a_timeout_and_the_arm_stops(link: Link) -> None:
    status = link.robot.move_joints(FAR, 1.0, 4.0)
    assert wait_for(lambda: link.controller.sim_moving())
    link.modem.delay_s.update({"a>b": 0.25, "b>a": 0.25})   # 500 ms round trip against a 300 ms wait
    fault = _fault_after(link, "timeout")
    assert status.done and status.error is not None and status.error.code == "timeout", fault
    # Late or not, the controller stops: the adapter's STOP or the controller's own watchdog.
    assert wait_for(lambda: not link.controller.sim_moving(), 5.0)
    assert abs(link.controller.sim_joints()[0] - FAR[0]) > 0.05


def test_a_host_gone_quiet_is_stopped_by_the_controller_watchdog(link: Link) -> None:
    status = link.robot.move_joints(FAR, 1.0, 4.0)
    assert wait_for(lambda: link.controller.sim_moving())
    link.modem.silence("a>b")       # nothing the host sends arrives, not even its STOP
    _fault_after(link, "timeout")
    assert status.error is not None
    assert wait_for(lambda: not link.controller.sim_moving(), 3.0)
    assert abs(link.controller.sim_joints()[0] - FAR[0]) > 0.05
    assert link.controller.firmware.move_state == "fault"


def test_an_unplugged_port_is_a_fault(link: Link) -> None:
    status = link.robot.move_joints(FAR, 1.0, 4.0)
    link.modem.close()                # the ptys vanish, as a USB adapter pulled out
    fault = _fault_after(link, "link_lost")
    assert "unplugged" in fault.reason
    assert status.done and status.error is not None


def test_opening_a_missing_port_is_a_fault_not_a_traceback() -> None:
    robot = ClearCoreScara("/dev/does-not-exist-scara", reply_timeout_s=0.2)
    with pytest.raises(DeviceFault) as info:
        robot.connect(1.0)
    assert info.value.code == "link_lost" and "cannot open serial port" in info.value.reason
    robot.close()


def test_a_corrupted_command_is_not_executed(link: Link) -> None:
    start = link.controller.sim_joints()
    link.faults.corrupt_next("a>b", match=b" MJ ", index=8)
    status = wait_done(link.robot.move_joints(FAR, 1.0, 4.0), 3.0)
    assert status.error is not None and status.error.code == "rejected_frame"
    assert "corrupted" in status.error.reason
    assert _moves_executed(link) == []
    assert link.controller.sim_joints() == start and not link.controller.sim_moving()


def test_a_corrupted_reply_to_a_move_stops_the_arm(link: Link) -> None:
    # The controller took the move but its acknowledgement was damaged: the adapter cannot know what
    # runs, so it fails the move and stops the arm rather than let it go on unobserved.
    link.faults.corrupt_next("b>a", match=b" OK*")
    status = wait_done(link.robot.move_joints(FAR, 1.0, 4.0), 3.0)
    assert status.error is not None and status.error.code == "bad_checksum"
    assert wait_for(lambda: not link.controller.sim_moving(), 3.0)
    assert abs(link.controller.sim_joints()[0] - FAR[0]) > 0.05


def test_a_servo_fault_fails_the_move_and_is_reported(link: Link) -> None:
    robot = link.robot
    status = robot.move_joints(FAR, 1.0, 4.0)
    assert wait_for(lambda: link.controller.sim_moving())
    link.controller.sim_servo_fault(1)
    wait_done(status)
    assert status.error is not None and status.error.code == "servo_fault"
    assert wait_for(lambda: robot.fault() is not None)
    fault = robot.fault()
    assert fault is not None and "t2" in fault.reason
    assert robot.state().safety == "FAULT"
    assert wait_done(robot.reset_fault()).success
    assert wait_done(robot.home()).success
    assert wait_for(lambda: robot.fault() is None)
    assert wait_done(robot.move_joints((0.2, 1.0, 10.0), 2.0, 8.0)).success


def test_reconnect_after_a_line_fault(link: Link) -> None:
    link.faults.garbage_next()
    _fault_after(link, "garbage")
    assert wait_for(lambda: not link.controller.sim_moving())
    link.robot.connect(3.0)
    assert link.robot.fault() is None
    assert wait_done(link.robot.move_joints((0.2, 1.0, 10.0), 2.0, 8.0)).success


def test_the_paper_baud_rate_with_real_line_time() -> None:
    # 9600 baud as in the paper (section 2.6), with the null modem holding every byte for its line time.
    slow = open_link(baud=9600, reply_timeout_s=0.5, watchdog_s=1.5)
    try:
        assert wait_done(slow.robot.move_joints((0.3, 1.3, 5.0), 2.0, 8.0)).success
        assert slow.robot.joint_positions() == pytest.approx((0.3, 1.3, 5.0), abs=1e-3)
        assert slow.modem.bytes_carried["b>a"] > 0
    finally:
        close_link(slow)


def test_build_reads_the_device_table(tmp_path: Path) -> None:
    source = TomlSource.from_text("""
[devices.robot]
port = "/dev/ttyACM0"
baud = 115200
reply_timeout_s = 0.2
kinematics = { l1 = 300.0, l2 = 200.0 }
""", tmp_path / "station.toml")
    params = source.params().table("devices").table("robot")
    robot = build(BuildContext("robot", "clearcore", params, _NoClock(), tmp_path))
    assert isinstance(robot, ClearCoreScara)
    assert (robot.baud, robot.kinematics.config.l1) == (115200, 300.0)
    bad = TomlSource.from_text('[devices.robot]\nport = "/dev/x"\nbaud_rate = 9600\n', tmp_path / "s.toml")
    with pytest.raises(ConfigError) as info:
        build(BuildContext("robot", "clearcore", bad.params().table("devices").table("robot"), _NoClock(),
                           tmp_path))
    assert "s.toml:3: error: devices.robot.baud_rate: unknown key" in str(info.value)


class _NoClock:
    simulated = False

    def now(self) -> float:
        return 0.0


def test_simulated_link_and_stepped_sim_device_kinds(tmp_path: Path) -> None:
    from cell.clock import SimClock
    from devices.scara.sim_controller import build_simulated_link
    from devices.scara.sim_robot import SimulatedScara
    from devices.scara.sim_robot import build as build_stepped

    text = '[devices.robot]\nport = "/dev/ttyACM0"\nbaud = 115200\nreply_timeout_s = 0.3\n'
    table = TomlSource.from_text(text, tmp_path / "station.toml").params().table("devices").table("robot")
    robot = build_simulated_link(BuildContext("robot", "clearcore_sim", table, _NoClock(), tmp_path))
    try:
        robot.connect(5.0)
        assert wait_done(robot.move_joints((0.2, 1.2, 5.0), 2.0, 8.0)).success
    finally:
        robot.close()
    text += "repeatability_mm = 0.1\n"
    table = TomlSource.from_text(text, tmp_path / "station.toml").params().table("devices").table("robot")
    stepped = build_stepped(BuildContext("robot", "scara_sim", table, SimClock(0.01), tmp_path))
    assert isinstance(stepped, SimulatedScara) and stepped.repeatability_mm == 0.1
