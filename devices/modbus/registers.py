"""Where a slave arm controller keeps its data: the register map, as configuration.

The defaults are the sorting line's (paper 002, section V):

- joint angles: function 16 (write multiple holding registers), three registers from address 1
  (``Addr 0x10 0x0001 0x0003 0x06 T1 T2 T3 CRC``); each register is ``round(deg * 100)`` as a
  signed 16-bit two's-complement value, so -180.00..180.00 deg fits (the paper's figure 11 shifts a
  Python int, which is only right for positive angles; we encode negative ones properly);
- object type: function 06 (write single holding register) to register 4, the type as a character
  code (``Addr 0x06 0x0004 P CRC``). The paper's Arduino reads a shortened 7-byte frame with a one-byte
  value; we speak standard Modbus RTU, whose FC06 request carries a 2-byte value (8 bytes in all);
- status (busy/done) and the proximity sensor: not in the paper (its slaves never answer with
  state); read here with function 02 (discrete input), 03 (holding register) or 04 (input
  register), by default input register 0 (bit 0 set while the arm moves) and discrete input 0.

A station overrides any of these in the bus's ``registers`` table; `RegisterMap.from_params` checks
the table and reports a bad entry as ``PATH:LINE: error: KEY: MESSAGE``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from pymodbus.client.mixin import ModbusClientMixin

from devices.params import Params

# Modbus function codes (Modbus Application Protocol V1.1b3, section 6).
FC_READ_DISCRETE_INPUTS = 2
FC_READ_HOLDING_REGISTERS = 3
FC_READ_INPUT_REGISTERS = 4
FC_WRITE_SINGLE_REGISTER = 6
FC_WRITE_MULTIPLE_REGISTERS = 16

FUNCTION_NAMES = {
    FC_READ_DISCRETE_INPUTS: "read discrete inputs",
    FC_READ_HOLDING_REGISTERS: "read holding registers",
    FC_READ_INPUT_REGISTERS: "read input registers",
    FC_WRITE_SINGLE_REGISTER: "write single register",
    FC_WRITE_MULTIPLE_REGISTERS: "write multiple registers",
}

READ_FUNCTIONS = (FC_READ_DISCRETE_INPUTS, FC_READ_HOLDING_REGISTERS, FC_READ_INPUT_REGISTERS)
JOINTS = 3          # the slave arms have three revolute joints (paper 002, section III)
_INT16_MAX = 32767
_INT16_MIN = -32768


@dataclass(frozen=True, slots=True)
class ReadPoint:
    """One value the master reads: a discrete input (FC02) or a register (FC03 / FC04).

    For a register, ``mask`` selects the bits that mean "true" (busy, object present); a discrete
    input is true when it is set.
    """

    function: int
    address: int
    mask: int = 0x0001

    def value(self, raw: int | bool) -> bool:
        if self.function == FC_READ_DISCRETE_INPUTS:
            return bool(raw)
        return (int(raw) & self.mask) != 0

    def describe(self) -> str:
        what = {FC_READ_DISCRETE_INPUTS: "discrete input", FC_READ_HOLDING_REGISTERS: "holding register",
                FC_READ_INPUT_REGISTERS: "input register"}[self.function]
        return f"FC{self.function:02d} {what} {self.address}"


@dataclass(frozen=True, slots=True)
class RegisterMap:
    """The slave arm controller's register map (defaults: paper 002, section V)."""

    angles_address: int = 1
    angle_scale: float = 100.0       # register = round(deg * scale)
    angle_limit_deg: float = 180.0   # |angle| allowed on the wire
    type_address: int = 4
    status: ReadPoint = ReadPoint(FC_READ_INPUT_REGISTERS, 0, 0x0001)    # true while busy
    proximity: ReadPoint = ReadPoint(FC_READ_DISCRETE_INPUTS, 0)        # true while an object is there

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise ValueError("; ".join(f"{key}: {message}" for key, message in problems))

    # -- encoding ---------------------------------------------------------------------------------
    def encode_angles(self, degrees: Sequence[float]) -> list[int]:
        """Register values for the three joint angles; `ValueError` names a bad one."""
        if len(degrees) != JOINTS:
            raise ValueError(f"expected {JOINTS} joint angles, got {len(degrees)}")
        counts: list[int] = []
        for joint, deg in enumerate(degrees, start=1):
            if not math.isfinite(deg):
                raise ValueError(f"joint {joint} angle is not a finite number: {deg!r}")
            if abs(deg) > self.angle_limit_deg + 1e-9:
                raise ValueError(f"joint {joint} angle {deg:g} deg is outside "
                                 f"-{self.angle_limit_deg:g}..{self.angle_limit_deg:g} deg")
            counts.append(round(deg * self.angle_scale))
        # Two's complement through pymodbus' own converter, so the wire format is the library's.
        return ModbusClientMixin.convert_to_registers(counts, ModbusClientMixin.DATATYPE.INT16)

    def decode_angles(self, registers: Sequence[int]) -> tuple[float, ...]:
        """Joint angles in degrees from the three registers (inverse of `encode_angles`)."""
        values = ModbusClientMixin.convert_from_registers(list(registers), ModbusClientMixin.DATATYPE.INT16)
        counts = values if isinstance(values, list) else [values]
        return tuple(int(c) / self.angle_scale for c in counts)

    @staticmethod
    def encode_type(code: str) -> int:
        """Register value for an object type: its ASCII character code (paper 002, section V)."""
        if not isinstance(code, str) or len(code) != 1:
            raise ValueError(f"an object type is one character, got {code!r}")
        if not 0x20 <= ord(code) < 0x7F:
            raise ValueError(f"an object type is a printable ASCII character, got {code!r}")
        return ord(code)

    @staticmethod
    def decode_type(register: int) -> str | None:
        """The type character a register holds, or None while it holds no printable character."""
        return chr(register) if 0x20 <= register < 0x7F else None

    # -- checks -----------------------------------------------------------------------------------
    def holding_registers(self) -> dict[int, str]:
        """Address -> use, for every holding register the map names."""
        used = {self.angles_address + j: f"joint {j + 1} angle" for j in range(JOINTS)}
        used[self.type_address] = "object type"
        for name, point in (("status", self.status), ("proximity", self.proximity)):
            if point.function == FC_READ_HOLDING_REGISTERS:
                used[point.address] = name
        return used

    def problems(self) -> list[tuple[str, str]]:
        """(key, message) for every inconsistency; empty when the map is usable."""
        out: list[tuple[str, str]] = []
        if not 0 <= self.angles_address <= 0xFFFF - JOINTS + 1:
            out.append(("angles_address", f"expected 0..{0xFFFF - JOINTS + 1}, got {self.angles_address}"))
        if not 0 <= self.type_address <= 0xFFFF:
            out.append(("type_address", f"expected 0..65535, got {self.type_address}"))
        if self.angles_address <= self.type_address < self.angles_address + JOINTS:
            out.append(("type_address", f"register {self.type_address} is one of the joint-angle registers "
                                        f"{self.angles_address}..{self.angles_address + JOINTS - 1}"))
        if not self.angle_scale > 0:
            out.append(("angle_scale", f"expected a positive number, got {self.angle_scale:g}"))
        elif round(self.angle_limit_deg * self.angle_scale) > _INT16_MAX:
            out.append(("angle_scale", f"{self.angle_limit_deg:g} deg x {self.angle_scale:g} does not fit a "
                                       f"signed 16-bit register ({_INT16_MIN}..{_INT16_MAX})"))
        if not self.angle_limit_deg > 0:
            out.append(("angle_limit_deg", f"expected a positive number, got {self.angle_limit_deg:g}"))
        seen: dict[tuple[int, int], str] = {}
        for name, point in (("status", self.status), ("proximity", self.proximity)):
            if point.function not in READ_FUNCTIONS:
                out.append((f"{name}.function", f"expected 2 (discrete input), 3 (holding register) or "
                                                f"4 (input register), got {point.function}"))
            if not 0 <= point.address <= 0xFFFF:
                out.append((f"{name}.address", f"expected 0..65535, got {point.address}"))
            if not 0 < point.mask <= 0xFFFF:
                out.append((f"{name}.mask", f"expected a 16-bit mask 1..65535, got {point.mask}"))
            if point.function == FC_READ_HOLDING_REGISTERS and (
                    self.angles_address <= point.address < self.angles_address + JOINTS
                    or point.address == self.type_address):
                out.append((f"{name}.address", f"holding register {point.address} is already the "
                                               "joint angles or the object type"))
            key = (point.function, point.address)
            if key in seen and (point.function == FC_READ_DISCRETE_INPUTS
                                or self.status.mask & self.proximity.mask):
                out.append((f"{name}.address", f"same point and bits as {seen[key]}"))
            seen.setdefault(key, name)
        return out

    # -- configuration ----------------------------------------------------------------------------
    @classmethod
    def from_params(cls, params: Params | None) -> RegisterMap:
        """Read a ``registers`` table (every key optional); unknown keys and clashes are errors."""
        if params is None:
            return cls()
        default = cls()
        values = {
            "angles_address": params.get_int("angles_address", default.angles_address, min=0, max=0xFFFF),
            "angle_scale": params.get_float("angle_scale", default.angle_scale, positive=True),
            "angle_limit_deg": params.get_float("angle_limit_deg", default.angle_limit_deg, positive=True,
                                                max=180.0),
            "type_address": params.get_int("type_address", default.type_address, min=0, max=0xFFFF),
            "status": _read_point(params, "status", default.status),
            "proximity": _read_point(params, "proximity", default.proximity),
        }
        params.finish()
        problems = cls._unchecked(values).problems()
        if problems:
            key, message = problems[0]
            head, _, rest = key.partition(".")
            raise params.error(head, f"{rest}: {message}" if rest else message)
        return cls(**values)

    @classmethod
    def _unchecked(cls, values: dict[str, object]) -> RegisterMap:
        # A map built without __post_init__, only so `problems()` can name the key before the
        # constructor would refuse it with a plain ValueError.
        candidate = object.__new__(cls)
        for key, value in values.items():
            object.__setattr__(candidate, key, value)
        return candidate


def _read_point(params: Params, key: str, default: ReadPoint) -> ReadPoint:
    if key not in params:
        params.mark_read(key)
        return default
    table = params.table(key)
    function = table.get_int("function", default.function)
    if function not in READ_FUNCTIONS:
        raise table.error("function", f"expected 2 (discrete input), 3 (holding register) or 4 (input "
                                      f"register), got {function}")
    point = ReadPoint(function=function,
                      address=table.get_int("address", default.address, min=0, max=0xFFFF),
                      mask=table.get_int("mask", default.mask, min=1, max=0xFFFF))
    table.finish()
    return point
