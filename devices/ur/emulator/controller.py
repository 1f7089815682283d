"""The emulated UR controller's state: the arm, I/O, registers, modes and the running program.

One `ControllerModel` is shared by every protocol session of an emulator. Its `tick()` is the
controller's real-time cycle (125 Hz on a CB3, 500 Hz on an e-Series): it runs one ``sync()`` of the
control script, steps the simulated UR5 (`devices.ur.sim.SimUR5`) on the emulator's own monotonic
clock and takes a `Snapshot` every output stream packs from. Protocol sessions and fault
injection from other threads go through the model's lock.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from algo.geometry import Pose
from devices.ur.emulator.control_script import ControlScript, register_offset
from devices.ur.modes import (
    ROBOT_MODE,
    ROBOT_STATUS_POWER_ON,
    ROBOT_STATUS_PROGRAM_RUNNING,
    RUNTIME_STATE,
    SAFETY_MODE,
    safety_status_bits,
)
from devices.ur.sim import UR5_HOME, SimUR5

# Joint modes (RTDE guide): 253 running, 239 power off.
JOINT_RUNNING = 253
JOINT_POWER_OFF = 239


class MonotonicClock:
    """The emulator's own wall clock (a controller keeps its own time, not the station's)."""

    simulated = False

    def __init__(self) -> None:
        self._origin = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._origin


@dataclass
class Snapshot:
    """Everything an output recipe can ask for, as of one controller cycle (SI units: m, rad, s)."""

    timestamp: float
    q: tuple[float, ...]
    qd: tuple[float, ...]
    tcp: tuple[float, ...]
    tcp_speed: tuple[float, ...]
    digital_in: int
    digital_out: int
    robot_mode: int
    safety_mode: int
    runtime_state: int
    robot_status: int
    safety_status: int
    speed_fraction: float
    analog_out: tuple[float, float]
    out_int: tuple[int, ...]
    out_double: tuple[float, ...]
    out_bits: int
    in_int: tuple[int, ...]
    in_double: tuple[float, ...]
    in_bits: int
    payload: float


def _bits_word(bits: int, first: int) -> int:
    return (bits >> first) & 0xFFFFFFFF


_ZERO6 = (0.0,) * 6
_ZERO3 = (0.0,) * 3


def _output_getters() -> dict[str, Callable[[Snapshot], Any]]:
    g: dict[str, Callable[[Snapshot], Any]] = {
        "timestamp": lambda s: s.timestamp,
        "target_q": lambda s: s.q, "actual_q": lambda s: s.q,
        "target_qd": lambda s: s.qd, "actual_qd": lambda s: s.qd,
        "actual_TCP_pose": lambda s: s.tcp, "target_TCP_pose": lambda s: s.tcp,
        "actual_TCP_speed": lambda s: s.tcp_speed, "target_TCP_speed": lambda s: s.tcp_speed,
        "actual_digital_input_bits": lambda s: s.digital_in,
        "actual_digital_output_bits": lambda s: s.digital_out,
        "joint_temperatures": lambda s: (31.0,) * 6,
        "actual_execution_time": lambda s: 0.4,
        "robot_mode": lambda s: s.robot_mode,
        "joint_mode": lambda s: (JOINT_POWER_OFF if s.robot_mode == ROBOT_MODE["POWER_OFF"]
                                 else JOINT_RUNNING,) * 6,
        "safety_mode": lambda s: s.safety_mode, "safety_status": lambda s: s.safety_mode,
        "actual_tool_accelerometer": lambda s: (0.0, 0.0, 9.81),
        "speed_scaling": lambda s: 1.0, "target_speed_fraction": lambda s: s.speed_fraction,
        "actual_main_voltage": lambda s: 48.0, "actual_robot_voltage": lambda s: 48.0,
        "actual_robot_current": lambda s: 0.6, "actual_joint_voltage": lambda s: (47.5,) * 6,
        "runtime_state": lambda s: s.runtime_state,
        "robot_status_bits": lambda s: s.robot_status, "safety_status_bits": lambda s: s.safety_status,
        "standard_analog_output0": lambda s: s.analog_out[0],
        "standard_analog_output1": lambda s: s.analog_out[1],
        "tool_output_voltage": lambda s: 24, "tool_temperature": lambda s: 33.0,
        "payload": lambda s: s.payload,
        "output_bit_registers0_to_31": lambda s: _bits_word(s.out_bits, 0),
        "output_bit_registers32_to_63": lambda s: _bits_word(s.out_bits, 32),
        "input_bit_registers0_to_31": lambda s: _bits_word(s.in_bits, 0),
        "input_bit_registers32_to_63": lambda s: _bits_word(s.in_bits, 32),
    }
    for i in range(48):
        g[f"output_int_register_{i}"] = _item("out_int", i)
        g[f"output_double_register_{i}"] = _item("out_double", i)
        g[f"input_int_register_{i}"] = _item("in_int", i)
        g[f"input_double_register_{i}"] = _item("in_double", i)
    for i in range(64, 128):
        g[f"output_bit_register_{i}"] = _bit("out_bits", i)
        g[f"input_bit_register_{i}"] = _bit("in_bits", i)
    return g


def _item(attribute: str, index: int) -> Callable[[Snapshot], Any]:
    return lambda s: getattr(s, attribute)[index]


def _bit(attribute: str, index: int) -> Callable[[Snapshot], Any]:
    return lambda s: bool((getattr(s, attribute) >> index) & 1)


OUTPUT_GETTERS = _output_getters()


def output_value(snapshot: Snapshot, name: str, kind: str) -> Any:
    """The value of output field `name` (of RTDE type `kind`); zeros for fields we do not model."""
    getter = OUTPUT_GETTERS.get(name)
    if getter is not None:
        return getter(snapshot)
    if kind == "VECTOR6D":
        return _ZERO6
    if kind == "VECTOR3D":
        return _ZERO3
    if kind in ("VECTOR6INT32", "VECTOR6UINT32"):
        return (0,) * 6
    if kind == "BOOL":
        return False
    if kind == "DOUBLE":
        return 0.0
    return 0


class ControllerModel:
    """State of one emulated controller; every method is safe to call from any thread."""

    def __init__(self, *, version: tuple[int, int, int, int] = (3, 15, 7, 106331), frequency: float = 125.0,
                 home: Sequence[float] = UR5_HOME, serial_number: str = "20185500001") -> None:
        self.version = version
        self.frequency = float(frequency)
        self.serial_number = serial_number
        self.lock = threading.RLock()
        self.clock = MonotonicClock()
        self.arm = SimUR5(self.clock, name="emulated UR5", home=home)
        self.arm.connect(0.0)
        self.in_int = [0] * 48
        self.in_double = [0.0] * 48
        self.in_bits = 0
        self.out_int = [0] * 48
        self.out_double = [0.0] * 48
        self.out_bits = 0
        self.configurable_out = 0
        self.configurable_in = 0
        self.speed_fraction = 1.0
        self.analog_out = [0.0, 0.0]
        self.payload = 0.0
        self.runtime = "STOPPED"
        self.loaded_program: str | None = None
        self.script: ControlScript | None = None
        self.messages: list[str] = []          # what the controller would show in its log
        self.uploads: list[str] = []           # names of the programs received on the script ports
        self.remote_control = True
        self._prev: tuple[float, np.ndarray, np.ndarray] | None = None
        self.snapshot = self._take_snapshot()

    # -- the real-time cycle --------------------------------------------------------------------
    def tick(self) -> Snapshot:
        with self.lock:
            if self.script is not None and self.runtime == "PLAYING":
                self.script.tick()
            self.arm.step(self.clock.now())
            self.snapshot = self._take_snapshot()
            return self.snapshot

    def _take_snapshot(self) -> Snapshot:
        now = self.clock.now()
        q = np.asarray(self.arm.joint_positions(), dtype=float)
        pose = self.arm.tcp_pose()
        tcp = np.array([pose.x / 1000.0, pose.y / 1000.0, pose.z / 1000.0, pose.rx, pose.ry, pose.rz])
        qd = np.zeros(6)
        tcp_speed = np.zeros(6)
        if self._prev is not None and now > self._prev[0]:
            dt = now - self._prev[0]
            qd = (q - self._prev[1]) / dt
            tcp_speed[:3] = (tcp[:3] - self._prev[2][:3]) / dt
        if self.arm.sim_motion is None:
            qd[:] = 0.0
            tcp_speed[:] = 0.0
        self._prev = (now, q, tcp)
        state = self.arm.state()
        robot_mode = ROBOT_MODE.get(state.mode, ROBOT_MODE["RUNNING"])
        safety_mode = SAFETY_MODE.get(state.safety, SAFETY_MODE["NORMAL"])
        status = 0
        if state.mode != "POWER_OFF":
            status |= ROBOT_STATUS_POWER_ON
        if self.runtime == "PLAYING":
            status |= ROBOT_STATUS_PROGRAM_RUNNING
        return Snapshot(
            timestamp=now, q=tuple(q), qd=tuple(qd), tcp=tuple(tcp), tcp_speed=tuple(tcp_speed),
            digital_in=self._digital_bits("in"), digital_out=self._digital_bits("out"),
            robot_mode=robot_mode, safety_mode=safety_mode, runtime_state=RUNTIME_STATE[self.runtime],
            robot_status=status, safety_status=safety_status_bits(state.safety),
            speed_fraction=self.speed_fraction, analog_out=(self.analog_out[0], self.analog_out[1]),
            out_int=tuple(self.out_int), out_double=tuple(self.out_double), out_bits=self.out_bits,
            in_int=tuple(self.in_int), in_double=tuple(self.in_double), in_bits=self.in_bits,
            payload=self.payload)

    def _digital_bits(self, direction: str) -> int:
        # actual_digital_*_bits (RTDE guide): bits 0-7 standard, 8-15 configurable, 16-17 tool.
        prefix = "digital_in" if direction == "in" else "digital_out"
        tool = "tool_in" if direction == "in" else "tool_out"
        bits = 0
        for i in range(8):
            if self.arm.read(f"{prefix}{i}"):
                bits |= 1 << i
        bits |= ((self.configurable_in if direction == "in" else self.configurable_out) & 0xFF) << 8
        for i in range(2):
            if self.arm.read(f"{tool}{i}"):
                bits |= 1 << (16 + i)
        return bits

    # -- RTDE inputs ----------------------------------------------------------------------------
    def apply_inputs(self, values: dict[str, Any]) -> None:
        """Apply one client data package: registers, and outputs selected by their masks."""
        with self.lock:
            for name, value in values.items():
                if name.startswith("input_int_register_"):
                    self.in_int[int(name.rsplit("_", 1)[1])] = int(value)
                elif name.startswith("input_double_register_"):
                    self.in_double[int(name.rsplit("_", 1)[1])] = float(value)
                elif name == "input_bit_registers0_to_31":
                    self.in_bits = (self.in_bits & ~0xFFFFFFFF) | int(value)
                elif name == "input_bit_registers32_to_63":
                    self.in_bits = (self.in_bits & ~(0xFFFFFFFF << 32)) | (int(value) << 32)
                elif name.startswith("input_bit_register_"):
                    bit = 1 << int(name.rsplit("_", 1)[1])
                    self.in_bits = (self.in_bits | bit) if value else (self.in_bits & ~bit)
            self._apply_masked(values, "standard_digital_output", "digital_out", 8)
            self._apply_masked(values, "tool_digital_output", "tool_out", 2)
            if "configurable_digital_output_mask" in values and "configurable_digital_output" in values:
                mask = int(values["configurable_digital_output_mask"])
                self.configurable_out = (self.configurable_out & ~mask) | (
                    int(values["configurable_digital_output"]) & mask)
            if int(values.get("speed_slider_mask", 0)) == 1 and "speed_slider_fraction" in values:
                fraction = float(values["speed_slider_fraction"])
                if math.isfinite(fraction):
                    self.speed_fraction = min(1.0, max(0.0, fraction))
            if "standard_analog_output_mask" in values:
                mask = int(values["standard_analog_output_mask"])
                for i in range(2):
                    if mask & (1 << i) and f"standard_analog_output_{i}" in values:
                        self.analog_out[i] = float(values[f"standard_analog_output_{i}"])

    def _apply_masked(self, values: dict[str, Any], field_name: str, signal: str, count: int) -> None:
        if f"{field_name}_mask" not in values or field_name not in values:
            return
        mask, bits = int(values[f"{field_name}_mask"]), int(values[field_name])
        for i in range(count):
            if mask & (1 << i):
                self.arm.write(f"{signal}{i}", bool(bits & (1 << i)))

    # -- programs -------------------------------------------------------------------------------
    def start_program(self, name: str, text: str) -> None:
        """A program arrived on a script port: a new one replaces whatever runs."""
        with self.lock:
            self.uploads.append(name)
            if self.script is not None:
                self.script.halt()
                self.script = None
            self.loaded_program = f"<{name}>"
            if self.arm.fault() is not None and self.arm.state().safety != "NORMAL":
                self.log(f"program {name} not started: {self.arm.fault()}")
                self.runtime = "STOPPED"
                return
            if name == "rtde_control":
                self.script = ControlScript(self, register_offset(text))
                self.runtime = "PLAYING"
                self.log("RTDE Control Script Loaded")
            else:
                # Programs other than ur-rtde's are not interpreted: they end at once.
                self.log(f"program {name} received (not interpreted by the emulator)")
                self.runtime = "STOPPED"

    def script_finished(self, why: str) -> None:
        with self.lock:
            if self.script is not None:
                self.script.halt()
            self.runtime = "STOPPED"
            self.log(f"program stopped: {why}")

    def program_error(self, why: str) -> None:
        """A runtime error in the program: it stops and the arm brakes (as URScript does)."""
        with self.lock:
            self.arm.stop()
            self.script_finished(f"runtime error: {why}")

    def stop_program(self, why: str = "stopped on the pendant") -> bool:
        with self.lock:
            if self.runtime == "STOPPED":
                return False
            self.arm.stop()
            self.script_finished(why)
            return True

    def pause_program(self) -> bool:
        with self.lock:
            if self.runtime != "PLAYING":
                return False
            self.arm.stop()
            if self.script is not None:
                self.script.pause()
            self.runtime = "PAUSED"
            return True

    def resume_program(self) -> bool:
        with self.lock:
            if self.runtime != "PAUSED" or self.script is None or self.arm.fault() is not None:
                return False
            self.runtime = "PLAYING"
            return True

    def set_tcp(self, offset: Pose) -> str | None:
        with self.lock:
            if self.arm.sim_motion is not None:
                return "cannot change the TCP while the arm moves"
            self.arm.set_tcp_offset(offset)
            return None

    # -- safety ---------------------------------------------------------------------------------
    def protective_stop(self, why: str = "protective stop") -> None:
        with self.lock:
            self.arm.sim_protective_stop(why)
            if self.script is not None:
                self.script.pause()
            if self.runtime == "PLAYING":
                self.runtime = "PAUSED"
            self.log(f"protective stop: {why}")

    def emergency_stop(self, why: str = "emergency stop pressed") -> None:
        with self.lock:
            self.arm.sim_emergency_stop(why)
            if self.script is not None:
                self.script.halt()
            self.runtime = "STOPPED"
            self.log(f"emergency stop: {why}")

    def unlock_protective_stop(self) -> bool:
        with self.lock:
            if self.arm.state().safety != "PROTECTIVE_STOP":
                return False
            self.arm.sim_unlock_protective_stop()
            return True

    def clear_faults(self) -> None:
        """E-stop released, arm powered and brakes released, protective stop unlocked."""
        with self.lock:
            self.arm.sim_clear_faults()

    def set_digital_input(self, name: str, value: bool) -> None:
        with self.lock:
            self.arm.sim_set_input(name, value)

    def digital_output(self, name: str) -> bool:
        with self.lock:
            return self.arm.read(name)

    def log(self, text: str) -> None:
        self.messages.append(text)
        del self.messages[:-200]
