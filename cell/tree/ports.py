"""Port declarations: what a node reads and writes, declared once next to its code.

A node class lists its ports in ``PORTS`` (BT.CPP's ``providedPorts()``) and the devices it needs in
``DEVICES``. The loader checks every XML attribute against these declarations before anything runs,
converts literal strings to the port type, binds ``{key}`` to the blackboard, and the same
declarations produce the Groot2 palette (``cell nodes``).

Text forms follow BT.CPP: ``true``/``false``, integers, reals, and lists as ``a;b;c`` (a pose is
``x;y;z;rx;ry;rz``, mm and rad).
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from algo.geometry import Pose

Direction = Literal["in", "out", "inout"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()

_INT = re.compile(r"-?[0-9]+")


@dataclass(frozen=True)
class PortType:
    """How a port's values are written and checked.

    `parse` turns the text of an XML attribute (or a string found on the blackboard) into a value and
    raises `ValueError` with a short reason; `coerce` accepts a non-string blackboard value (an int
    for a float port, say) or raises `TypeError`. ``strong=False`` is BT.CPP's "any type".
    """

    name: str
    parse: Callable[[str], Any]
    coerce: Callable[[Any], Any]
    strong: bool = True
    to_text: Callable[[Any], str] = str
    model_type: str = ""         # the type Groot2 shows, when it differs from `name`

    def __str__(self) -> str:
        return self.name


def parse_bool(text: str) -> bool:
    """BT.CPP's ``convertFromString<bool>``: exactly these spellings, no blanks around them."""
    if text in ("true", "True", "TRUE", "1"):
        return True
    if text in ("false", "False", "FALSE", "0"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def parse_int(text: str) -> int:
    """An integer as BT.CPP's ``std::from_chars`` reads one (decimal, only '-' as a sign, no blanks), and
    stricter: the whole text must be the number. BT.CPP stops at the first other character, so
    ``"3abc"`` reads 3 and ``"0x3"`` reads 0; a literal like that is a typo, refused at load here."""
    if _INT.fullmatch(text):
        return int(text)
    raise ValueError(f"expected an integer, got {text!r}")


def parse_float(text: str) -> float:
    t = text.strip()
    try:
        value = float(t)
    except ValueError:
        raise ValueError(f"expected a number, got {text!r}") from None
    if t.lower() in ("nan", "inf", "+inf", "-inf", "infinity", "-infinity", "+nan", "-nan"):
        raise ValueError(f"expected a finite number, got {text!r}")
    return value


def parse_floats(text: str) -> list[float]:
    t = text.strip()
    if not t:
        return []
    try:
        return [parse_float(p) for p in t.split(";")]
    except ValueError:
        raise ValueError(f"expected numbers separated by ';', got {text!r}") from None


def _coerce_int(v: Any) -> int:
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, int):
        return v
    if isinstance(v, float) and v.is_integer():
        return int(v)
    raise TypeError(f"expected an integer, got {v!r}")


def _coerce_float(v: Any) -> float:
    if isinstance(v, int | float):
        return float(v)
    raise TypeError(f"expected a number, got {v!r}")


def _coerce_bool(v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, int | float):
        return v != 0
    raise TypeError(f"expected a boolean, got {v!r}")


def _coerce_str(v: Any) -> str:
    """A value read by a text port: a double as BT.CPP's ``std::to_string`` writes it (``2.500000``, C's
    ``%f``), as the script language's ``..`` does; an integer as digits."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:f}"
    if isinstance(v, int):
        return str(v)
    return str(v)


def _coerce_pose(v: Any) -> Pose:
    if isinstance(v, Pose):
        return v
    if isinstance(v, list | tuple) and len(v) in (3, 6):
        return Pose.from_seq([float(x) for x in v])
    raise TypeError(f"expected a pose x;y;z;rx;ry;rz, got {v!r}")


def _coerce_floats(v: Any) -> list[float]:
    if isinstance(v, list | tuple) and all(isinstance(x, int | float) for x in v):
        return [float(x) for x in v]
    if isinstance(v, Pose):
        return v.as_list()
    raise TypeError(f"expected a list of numbers, got {v!r}")


def _number_text(v: float) -> str:
    if isinstance(v, float) and v.is_integer() and math.isfinite(v):
        return repr(v)
    return str(v)


def _bool_text(v: Any) -> str:
    return "true" if v else "false"


def _floats_text(v: Sequence[float]) -> str:
    return ";".join(f"{x:g}" for x in v)


def _any(v: Any) -> Any:
    return v


INT = PortType("int", parse_int, _coerce_int)
FLOAT = PortType("double", parse_float, _coerce_float, to_text=_number_text)
BOOL = PortType("bool", parse_bool, _coerce_bool, to_text=_bool_text)
STR = PortType("std::string", lambda s: s, _coerce_str)
POSE = PortType("Pose", Pose.parse, _coerce_pose)
FLOATS = PortType("std::vector<double>", parse_floats, _coerce_floats, to_text=_floats_text)
ANY = PortType("BT::AnyTypeAllowed", lambda s: s, _any, strong=False)


def enum_type(cls: type[enum.Enum]) -> PortType:
    """A port whose value is one member of `cls`, written by name (``accept``) in XML."""

    def parse(text: str) -> enum.Enum:
        t = text.strip()
        for member in cls:
            if t in (member.name, str(member.value)):
                return member
        names = ", ".join(m.name for m in cls)
        raise ValueError(f"expected one of {names}, got {text!r}")

    def coerce(v: Any) -> enum.Enum:
        if isinstance(v, cls):
            return v
        for member in cls:
            if v == member.value:
                return member
        raise TypeError(f"expected a {cls.__name__}, got {v!r}")

    return PortType(cls.__name__, parse, coerce, to_text=lambda m: m.name)


_BY_PYTHON_TYPE: dict[Any, PortType] = {int: INT, float: FLOAT, bool: BOOL, str: STR, Pose: POSE,
                                        list: FLOATS, Any: ANY}


def port_type(spec: Any) -> PortType:
    """A `PortType` from a Python type (int, float, bool, str, Pose, list, an Enum) or a PortType."""
    if isinstance(spec, PortType):
        return spec
    if spec in _BY_PYTHON_TYPE:
        return _BY_PYTHON_TYPE[spec]
    if isinstance(spec, type) and issubclass(spec, enum.Enum):
        return enum_type(spec)
    raise TypeError(f"no port type for {spec!r}: use int, float, bool, str, Pose, list, an Enum or a PortType")


def is_blackboard_pointer(text: str) -> bool:
    t = text.strip()
    return len(t) >= 3 and t[0] == "{" and t[-1] == "}"


def strip_pointer(text: str) -> str:
    return text.strip()[1:-1].strip()


@dataclass(frozen=True)
class Port:
    """One declared port. `default` is a value of the port's type, a ``{key}`` string, or REQUIRED."""

    name: str
    direction: Direction
    type: PortType
    default: Any = REQUIRED
    description: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED and self.direction != "out"

    @property
    def reads(self) -> bool:
        return self.direction != "out"

    @property
    def writes(self) -> bool:
        return self.direction != "in"

    def default_text(self) -> str | None:
        if self.default is REQUIRED or self.default is None:
            return None
        if isinstance(self.default, str):
            return self.default
        return self.type.to_text(self.default)


def InputPort(name: str, type: Any = str, default: Any = REQUIRED, description: str = "") -> Port:
    return Port(name, "in", port_type(type), default, description)


def OutputPort(name: str, type: Any = Any, default: Any = REQUIRED, description: str = "") -> Port:
    return Port(name, "out", port_type(type), default, description)


def InOutPort(name: str, type: Any = Any, default: Any = REQUIRED, description: str = "") -> Port:
    return Port(name, "inout", port_type(type), default, description)


@dataclass(frozen=True)
class DevicePort:
    """A device a node needs, by interface. In XML the attribute names the station role
    (``robot="ur5"``); without the attribute the role is `default_role` (the port name)."""

    name: str
    interface: type
    description: str = ""
    default_role: str | None = None
    optional: bool = False

    @property
    def role(self) -> str:
        return self.default_role or self.name


@dataclass
class Ports:
    """The declared ports of one node type, by name."""

    ports: tuple[Port, ...] = ()
    devices: tuple[DevicePort, ...] = ()
    by_name: dict[str, Port] = field(init=False)
    device_by_name: dict[str, DevicePort] = field(init=False)

    def __post_init__(self) -> None:
        self.by_name = {p.name: p for p in self.ports}
        self.device_by_name = {d.name: d for d in self.devices}
        clash = set(self.by_name) & set(self.device_by_name)
        if clash:
            raise ValueError(f"names used both as port and device: {sorted(clash)}")
