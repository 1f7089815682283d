"""The robot and I/O contracts against the SCARA two ways: the real ClearCore adapter talking to the
simulated controller over a pty null modem (real time, real pyserial), and the stepped simulator on a
`SimClock` (no threads)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
from io_contract import IOContract, IOHarness
from robot_contract import RobotContract, RobotHarness

from algo.geometry import Pose
from cell.clock import SimClock
from devices.nullmodem import NullModem
from devices.scara.adapter import ClearCoreScara
from devices.scara.kinematics import ScaraKinematics
from devices.scara.sim_controller import SimulatedClearCore
from devices.scara.sim_robot import SimulatedScara

HOME = ScaraKinematics().home_joints()          # (0, pi/2, 0): where homing leaves the arm


def _harness(robot: ClearCoreScara | SimulatedScara, wait: Callable[[float], None],
             protective_stop: Callable[[], None]) -> RobotHarness:
    return RobotHarness(
        robot=robot, home_joints=HOME,
        joint_target=(0.3, 1.3, 20.0),
        far_joint_target=(0.6, 1.2, 30.0),      # 0.6 rad at 0.4 rad/s: about 1.6 s
        linear_target=Pose(300.0, 150.0, 20.0),
        unreachable_pose=Pose(900.0, 0.0, 0.0),
        wait=wait, inject_protective_stop=protective_stop)


@pytest.fixture
def serial_scara() -> Iterator[tuple[ClearCoreScara, SimulatedClearCore]]:
    modem = NullModem()
    controller = SimulatedClearCore(modem.port_b, baud=115200).start()
    robot = ClearCoreScara(modem.port_a, baud=115200, reply_timeout_s=0.3, poll_s=0.01, watchdog_s=0.6)
    try:
        robot.connect(5.0)
        yield robot, controller
    finally:
        robot.close()
        controller.close()
        modem.close()


@pytest.fixture
def stepped_scara() -> Iterator[tuple[SimClock, SimulatedScara]]:
    clock = SimClock(step_s=0.01)
    robot = SimulatedScara(clock)
    robot.connect(1.0)
    yield clock, robot
    robot.close()


def _stepper(clock: SimClock, robot: SimulatedScara) -> Callable[[float], None]:
    def wait(seconds: float) -> None:
        for _ in range(max(1, round(seconds / clock.step_s))):
            robot.step(clock.advance())
    return wait


class TestClearCoreOverSerialRobot(RobotContract):
    @pytest.fixture
    def harness(self, serial_scara: tuple[ClearCoreScara, SimulatedClearCore]) -> RobotHarness:
        robot, controller = serial_scara
        return _harness(robot, time.sleep, controller.sim_protective_stop)


class TestClearCoreOverSerialDigitalIO(IOContract):
    @pytest.fixture
    def harness(self, serial_scara: tuple[ClearCoreScara, SimulatedClearCore]) -> IOHarness:
        robot, controller = serial_scara
        return IOHarness(io=robot, output="io0", input="di7", set_input=controller.sim_set_input,
                         wait=time.sleep)


class TestSteppedScaraRobot(RobotContract):
    @pytest.fixture
    def harness(self, stepped_scara: tuple[SimClock, SimulatedScara]) -> RobotHarness:
        clock, robot = stepped_scara
        return _harness(robot, _stepper(clock, robot), robot.sim_protective_stop)


class TestSteppedScaraDigitalIO(IOContract):
    @pytest.fixture
    def harness(self, stepped_scara: tuple[SimClock, SimulatedScara]) -> IOHarness:
        clock, robot = stepped_scara
        return IOHarness(io=robot, output="io0", input="di7", set_input=robot.sim_set_input,
                         wait=_stepper(clock, robot))
