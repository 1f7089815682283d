"""Helpers for the SCARA link tests: the real ClearCore adapter and the simulated controller on the
two ends of a pty null modem, and bounded real-time waits."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from devices.base import OpStatus
from devices.nullmodem import NullModem
from devices.scara.adapter import ClearCoreScara
from devices.scara.sim_controller import LineFaults, SimulatedClearCore


@dataclass
class Link:
    modem: NullModem
    faults: LineFaults
    controller: SimulatedClearCore
    robot: ClearCoreScara


def wait_for(condition: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    """Poll `condition` until true or `timeout_s` passes (real time: the link runs in real time)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


def wait_done(status: OpStatus[None], timeout_s: float = 5.0) -> OpStatus[None]:
    assert wait_for(lambda: status.done, timeout_s), f"{status} did not finish within {timeout_s} s"
    return status


def open_link(*, baud: int | None = None, reply_timeout_s: float = 0.3, watchdog_s: float = 0.6) -> Link:
    faults = LineFaults()
    modem = NullModem(baud=baud, manipulator=faults)
    controller = SimulatedClearCore(modem.port_b, baud=baud or 115200).start()
    robot = ClearCoreScara(modem.port_a, baud=baud or 115200, reply_timeout_s=reply_timeout_s, poll_s=0.01,
                           watchdog_s=watchdog_s)
    try:
        robot.connect(5.0)
    except BaseException:
        controller.close()
        modem.close()
        raise
    return Link(modem, faults, controller, robot)


def close_link(link: Link) -> None:
    link.robot.close()
    link.controller.close()
    link.modem.close()
