"""RTDE on the wire: message framing, package types, field names and their data types.

Facts from Universal Robots' "Real-Time Data Exchange (RTDE) Guide" (protocol version 2):
every message is a big-endian ``uint16`` total size (header included), a ``uint8`` package type and a
payload. Types: ``V`` request protocol version, ``v`` get URControl version, ``O`` setup outputs,
``I`` setup inputs, ``S`` start, ``P`` pause, ``U`` data package, ``M`` text message. A recipe
reply is the recipe id and the comma-separated type of each field (``NOT_FOUND`` for an unknown
name, ``IN_USE`` for an input another client owns); a data package is the recipe id followed by the
fields packed big-endian in recipe order.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

HEADER = struct.Struct(">HB")
PROTOCOL_VERSION = 2

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
CONTROL_PACKAGE_SETUP_OUTPUTS = ord("O")
CONTROL_PACKAGE_SETUP_INPUTS = ord("I")
CONTROL_PACKAGE_START = ord("S")
CONTROL_PACKAGE_PAUSE = ord("P")

# struct codes of each RTDE data type (all big-endian)
TYPE_CODES: dict[str, str] = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}
_VECTOR_LENGTH = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}


def _registers(prefix: str, kind: str, count: int = 48) -> dict[str, str]:
    return {f"{prefix}{i}": kind for i in range(count)}


def _bit_registers(prefix: str) -> dict[str, str]:
    fields = {f"{prefix}_bit_registers0_to_31": "UINT32", f"{prefix}_bit_registers32_to_63": "UINT32"}
    fields.update({f"{prefix}_bit_register_{i}": "BOOL" for i in range(64, 128)})
    return fields


# Controller outputs a client may subscribe to (RTDE guide, "RTDE output" table).
OUTPUT_FIELDS: dict[str, str] = {
    "timestamp": "DOUBLE",
    "target_q": "VECTOR6D", "target_qd": "VECTOR6D", "target_qdd": "VECTOR6D",
    "target_current": "VECTOR6D", "target_moment": "VECTOR6D",
    "actual_q": "VECTOR6D", "actual_qd": "VECTOR6D", "actual_current": "VECTOR6D",
    "actual_current_window": "VECTOR6D", "actual_current_as_torque": "VECTOR6D",
    "joint_control_output": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D", "actual_TCP_speed": "VECTOR6D", "actual_TCP_force": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D", "target_TCP_speed": "VECTOR6D",
    "actual_digital_input_bits": "UINT64", "joint_temperatures": "VECTOR6D",
    "actual_execution_time": "DOUBLE", "robot_mode": "INT32", "joint_mode": "VECTOR6INT32",
    "safety_mode": "INT32", "safety_status": "INT32", "actual_tool_accelerometer": "VECTOR3D",
    "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE", "actual_momentum": "DOUBLE",
    "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE", "actual_robot_current": "DOUBLE",
    "actual_joint_voltage": "VECTOR6D", "actual_digital_output_bits": "UINT64",
    "runtime_state": "UINT32", "elbow_position": "VECTOR3D", "elbow_velocity": "VECTOR3D",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32", "analog_io_types": "UINT32",
    "standard_analog_input0": "DOUBLE", "standard_analog_input1": "DOUBLE",
    "standard_analog_output0": "DOUBLE", "standard_analog_output1": "DOUBLE", "io_current": "DOUBLE",
    "euromap67_input_bits": "UINT32", "euromap67_output_bits": "UINT32",
    "euromap67_24V_voltage": "DOUBLE", "euromap67_24V_current": "DOUBLE",
    "tool_mode": "UINT32", "tool_analog_input_types": "UINT32", "tool_analog_input0": "DOUBLE",
    "tool_analog_input1": "DOUBLE", "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "tcp_force_scalar": "DOUBLE",
    "payload": "DOUBLE", "payload_cog": "VECTOR3D", "payload_inertia": "VECTOR6D",
    "script_control_line": "UINT32", "ft_raw_wrench": "VECTOR6D",
    "joint_position_deviation_ratio": "DOUBLE", "collision_detection_ratio": "DOUBLE",
    "time_scale_source": "UINT32",
    **_bit_registers("output"),
    **_registers("output_int_register_", "INT32"),
    **_registers("output_double_register_", "DOUBLE"),
    # Input registers can be read back as outputs too.
    **_bit_registers("input"),
    **_registers("input_int_register_", "INT32"),
    **_registers("input_double_register_", "DOUBLE"),
}

# Controller inputs a client may write (RTDE guide, "RTDE input" table).
INPUT_FIELDS: dict[str, str] = {
    "speed_slider_mask": "UINT32", "speed_slider_fraction": "DOUBLE",
    "standard_digital_output_mask": "UINT8", "standard_digital_output": "UINT8",
    "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8",
    "standard_analog_output_mask": "UINT8", "standard_analog_output_type": "UINT8",
    "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "external_force_torque": "VECTOR6D",
    **_bit_registers("input"),
    **_registers("input_int_register_", "INT32"),
    **_registers("input_double_register_", "DOUBLE"),
}


@dataclass(frozen=True)
class Recipe:
    """A configured recipe: its id, field names and the struct that packs them."""

    recipe_id: int
    names: tuple[str, ...]
    types: tuple[str, ...]
    layout: struct.Struct

    @classmethod
    def build(cls, recipe_id: int, names: Sequence[str], types: Sequence[str]) -> Recipe:
        layout = struct.Struct(">" + "".join(TYPE_CODES[t] for t in types))
        return cls(recipe_id, tuple(names), tuple(types), layout)

    def pack(self, values: Sequence[Any]) -> bytes:
        """The data package payload (recipe id + fields) for one value per field."""
        flat: list[Any] = []
        for value, kind in zip(values, self.types):
            if kind in _VECTOR_LENGTH:
                flat.extend(value)
            else:
                flat.append(value)
        return bytes([self.recipe_id]) + self.layout.pack(*flat)

    def unpack(self, body: bytes) -> dict[str, Any]:
        """Field values from a data package payload without its recipe id byte."""
        flat = list(self.layout.unpack(body))
        out: dict[str, Any] = {}
        i = 0
        for name, kind in zip(self.names, self.types):
            n = _VECTOR_LENGTH.get(kind)
            if n is None:
                out[name] = flat[i]
                i += 1
            else:
                out[name] = tuple(flat[i:i + n])
                i += n
        return out


def message(package_type: int, payload: bytes = b"") -> bytes:
    """One framed RTDE message."""
    return HEADER.pack(HEADER.size + len(payload), package_type) + payload


def split_names(payload: bytes) -> list[str]:
    """Field names of a setup request (comma separated; ur-rtde leaves a trailing comma)."""
    text = payload.decode("ascii", errors="replace")
    return [name.strip() for name in text.split(",") if name.strip()]


def text_message(text: str, source: str = "ur-emulator", level: int = 1) -> bytes:
    """A ``M`` message (v2: length-prefixed message and source, then the warning level)."""
    body = text.encode()[:255]
    src = source.encode()[:255]
    return message(TEXT_MESSAGE, bytes([len(body)]) + body + bytes([len(src)]) + src + bytes([level]))
