"""BehaviorTree.CPP's value rules for scripts: which conversions its ``BT::Any`` allows, and how.

Python values stand for BT.CPP's as follows: ``int`` (and ``bool``, which BT.CPP stores as an
int64 too) for integers, ``float`` for doubles, ``str`` for strings, ``None`` for an entry that
exists but holds no value (an empty ``Any``); anything else is an opaque value that scripts can
copy but not compute with. A failed conversion raises `ValueFault`; the evaluator adds the column.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping
from typing import Any

__all__ = [
    "NUMBER_TYPES", "ValueFault", "cast_bool", "cast_int64", "copy_into", "is_number", "normalize",
    "parse_double_prefix", "string_to_double", "to_cpp_string", "to_double", "type_name",
]

NUMBER_TYPES = frozenset({int, float, bool})
_PLAIN_TYPES = frozenset({int, float, bool, str, type(None)})

_INT64_MIN = -(2**63)
_INT64_MAX = 2**63 - 1
_TWO_63 = 2.0**63
# Largest integer a double holds exactly (BT.CPP convert_impl.hpp checkTruncation: 2^53 - 1).
_EXACT_INT = 2**53 - 1


class ValueFault(Exception):
    """A conversion or operation BT.CPP refuses; `message` is the reason."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def normalize(value: Any) -> Any:
    """`value` as one of the plain types above (numpy scalars become int/float, str subclasses str)."""
    if type(value) in _PLAIN_TYPES:
        return value
    if isinstance(value, str):
        return str.__str__(value)
    if isinstance(value, bool | numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    return value


def is_number(value: Any) -> bool:
    """BT.CPP's ``Any::isNumber``: an integer or a double (booleans are integers)."""
    return type(value) in NUMBER_TYPES


def type_name(value: Any) -> str:
    """The C++-ish name of a value's type, for messages."""
    if value is None:
        return "empty"
    if type(value) is bool:
        return "bool"
    if type(value) is int:
        return "int64_t"
    if type(value) is float:
        return "double"
    if type(value) is str:
        return "std::string"
    return type(value).__name__


def to_double(value: Any) -> float:
    """``cast<double>()`` of a number: integers beyond 2^53 would lose precision and are refused."""
    if type(value) is float:
        return value
    if -_EXACT_INT <= value <= _EXACT_INT:
        return float(value)
    raise ValueFault(f"Loss of precision when converting a large integer number to floating point:{value}")


def cast_int64(value: Any) -> int:
    """``cast<int64_t>()`` of a number: a double must be integral and in range."""
    if type(value) is float:
        if not (-_TWO_63 <= value < _TWO_63) or value != math.floor(value):
            raise ValueFault("Invalid floating point to integer conversion")
        return int(value)
    if value > _INT64_MAX:
        raise ValueFault("Value outside the max numerical limit.")
    if value < _INT64_MIN:
        raise ValueFault("Value outside the lovest numerical limit.")
    return int(value)


def cast_bool(value: Any) -> bool:
    """``cast<bool>()``: a double is true when non-zero, an integer must be 0 or 1, nothing else casts."""
    if type(value) is float:
        return value != 0.0  # NaN is true, as in C++
    if type(value) is bool:
        return value
    if type(value) is int:
        if value == 0 or value == 1:
            return value == 1
        raise ValueFault("Implicit casting to bool is not allowed")
    if value is None:
        raise ValueFault("Any::cast failed because it is empty")
    raise ValueFault(f"[Any::convert]: no known safe conversion between [{type_name(value)}] and [bool]")


# std::from_chars(double, chars_format::general): an optional '-', then a decimal number with an
# optional exponent, or inf / infinity / nan / nan(chars), case-insensitively. No '+', no leading
# blanks, no hex (it reads the "0" of "0x1A" and stops). Only a prefix needs to match.
_FROM_CHARS = re.compile(
    r"-?(?:(?P<num>(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?)|inf(?:inity)?|(?P<nan>nan(?:\([0-9A-Za-z_]*\))?))",
    re.IGNORECASE,
)


def parse_double_prefix(text: str) -> float:
    """A string read as a double the way ``Any::cast<double>()`` does (``std::from_chars``)."""
    m = _FROM_CHARS.match(text)
    if m is None:
        raise ValueFault("Any failed string to number conversion")
    if m.group("nan") is not None:
        return math.nan
    value = float(m.group(0))
    num = m.group("num")
    if num is not None:
        mantissa = re.split("[eE]", num)[0]
        # from_chars reports out-of-range both for overflow and for underflow to zero.
        if math.isinf(value) or (value == 0.0 and mantissa.strip("0.") != ""):
            raise ValueFault("Any failed string to number conversion")
    return value


def string_to_double(text: str, enums: Mapping[str, int]) -> float:
    """BT.CPP's ``StringToDouble``: ``true``/``false``, then an enum name, then a number."""
    if text == "true":
        return 1.0
    if text == "false":
        return 0.0
    if text in enums:
        return float(enums[text])
    return parse_double_prefix(text)


def to_cpp_string(value: Any) -> str:
    """``cast<std::string>()``: numbers as ``std::to_string`` writes them (doubles with ``%f``)."""
    if type(value) is str:
        return value
    if type(value) is float:
        return f"{value:f}"
    if type(value) in NUMBER_TYPES:
        return str(int(value))
    if value is None:
        raise ValueFault("Any::cast failed because it is empty")
    raise ValueFault(f"[Any::convert]: no known safe conversion between [{type_name(value)}] and [std::string]")


def copy_into(value: Any, dst: Any) -> Any:
    """``Any::copyInto``: `value` converted to the type `dst` already holds (the entry keeps its type).

    An integer stored into a boolean entry must be 0 or 1 (BT.CPP would store the raw integer and
    fail on the next read as bool; refusing it here reports the problem where it happens).
    """
    if dst is None:
        return value
    td, tv = type(dst), type(value)
    if td is bool:
        if tv not in NUMBER_TYPES:
            raise ValueFault("Any::copyInto fails")
        as_int = cast_int64(value)
        if as_int not in (0, 1):
            raise ValueFault(f"the integer {as_int} can't be stored in a boolean entry")
        return as_int == 1
    if td is int:
        if tv not in NUMBER_TYPES:
            raise ValueFault("Any::copyInto fails")
        return cast_int64(value)
    if td is float:
        if tv not in NUMBER_TYPES:
            raise ValueFault("Any::copyInto fails")
        return to_double(value)
    if td is str:
        if tv is not str:
            raise ValueFault("Any::copyInto fails")
        return value
    if tv is td:
        return value
    raise ValueFault("Any::copyInto fails")
