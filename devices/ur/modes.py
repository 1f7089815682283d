"""A UR controller's own words for its condition, and the faults they mean.

The numbers are the ones RTDE sends (``robot_mode``, ``safety_mode``, ``runtime_state``,
``robot_status_bits``, ``safety_status_bits``; UR's RTDE guide, "RTDE output" table and the
``ur_rtde`` enums). The simulator, the controller emulator and the real adapter all describe a
stopped arm with these names, so a fault message reads the same whatever runs underneath.
"""

from __future__ import annotations

from devices.base import DeviceFault
from devices.interfaces import RobotState

ROBOT_MODES: dict[int, str] = {
    -1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF",
    4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE",
}
ROBOT_MODE = {name: number for number, name in ROBOT_MODES.items()}

SAFETY_MODES: dict[int, str] = {
    1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
    6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT",
    10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE", 12: "AUTOMATIC_MODE_SAFEGUARD_STOP",
    13: "SYSTEM_THREE_POSITION_ENABLING_STOP",
}
SAFETY_MODE = {name: number for number, name in SAFETY_MODES.items()}

RUNTIME_STATES: dict[int, str] = {
    0: "STOPPING", 1: "STOPPED", 2: "PLAYING", 3: "PAUSING", 4: "PAUSED", 5: "RESUMING",
}
RUNTIME_STATE = {name: number for number, name in RUNTIME_STATES.items()}

# robot_status_bits (RTDE guide): bit 0 power on, bit 1 program running, bit 2 teach button
# pressed, bit 3 power button pressed.
ROBOT_STATUS_POWER_ON = 1 << 0
ROBOT_STATUS_PROGRAM_RUNNING = 1 << 1

# safety_status_bits (RTDE guide): one bit per condition.
SAFETY_STATUS_BITS: dict[str, int] = {
    "NORMAL": 1 << 0, "REDUCED": 1 << 1, "PROTECTIVE_STOP": 1 << 2, "RECOVERY": 1 << 3,
    "SAFEGUARD_STOP": 1 << 4, "SYSTEM_EMERGENCY_STOP": 1 << 5, "ROBOT_EMERGENCY_STOP": 1 << 6,
    "EMERGENCY_STOP": 1 << 7, "VIOLATION": 1 << 8, "FAULT": 1 << 9, "STOPPED_DUE_TO_SAFETY": 1 << 10,
}

EMERGENCY_SAFETY = frozenset({"SYSTEM_EMERGENCY_STOP", "ROBOT_EMERGENCY_STOP"})
STOPPED_SAFETY = frozenset({"PROTECTIVE_STOP", "SAFEGUARD_STOP", "VIOLATION", "FAULT",
                            "AUTOMATIC_MODE_SAFEGUARD_STOP", "SYSTEM_THREE_POSITION_ENABLING_STOP"})


def robot_mode_name(number: int) -> str:
    return ROBOT_MODES.get(number, f"ROBOT_MODE_{number}")


def safety_mode_name(number: int) -> str:
    return SAFETY_MODES.get(number, f"SAFETY_MODE_{number}")


def runtime_state_name(number: int) -> str:
    return RUNTIME_STATES.get(number, f"RUNTIME_STATE_{number}")


def safety_status_bits(safety: str) -> int:
    """The ``safety_status_bits`` word a controller sends for safety mode `safety`."""
    bits = SAFETY_STATUS_BITS.get(safety, 0)
    if safety in EMERGENCY_SAFETY:
        bits |= SAFETY_STATUS_BITS["EMERGENCY_STOP"]
    if safety in STOPPED_SAFETY or safety in EMERGENCY_SAFETY:
        bits |= SAFETY_STATUS_BITS["STOPPED_DUE_TO_SAFETY"]
    return bits


def fault_from_state(device: str, state: RobotState, runtime: str | None = None) -> DeviceFault | None:
    """The standing fault a robot state means (e-stop, protective stop, program stopped), or None.

    `runtime` is the controller's runtime state word (``STOPPED``, ``PAUSED``) when it is known.
    """
    words = f"robot mode {state.mode}, safety mode {state.safety}"
    if runtime is not None:
        words += f", runtime state {runtime}"
    if state.emergency_stop or state.safety in EMERGENCY_SAFETY:
        return DeviceFault(device, f"emergency stop ({words}): release the emergency stop button, "
                                   "then power on the arm", code="emergency_stop")
    if state.protective_stop or state.safety in STOPPED_SAFETY:
        return DeviceFault(device, f"protective stop ({words}): check the cell, then unlock the "
                                   "protective stop", code="protective_stop")
    if state.mode not in ("RUNNING",):
        return DeviceFault(device, f"the arm is not running ({words})", code="not_running")
    if not state.program_running:
        return DeviceFault(device, f"the control program is not running ({words}): it was stopped "
                                   "on the pendant or by the controller", code="program_stopped")
    return None
