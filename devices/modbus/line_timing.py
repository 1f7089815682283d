"""How long Modbus RTU frames take on a serial line.

From the Modbus over Serial Line specification V1.02, section 2.5.1.1: a frame is a continuous stream
of characters, and frames are separated by a silent interval of at least 3.5 character times (t3.5).
For baud rates above 19200 the specification fixes t3.5 at 1.75 ms, because the character-based value
becomes shorter than a UART and its driver can honour. A character is start bit + data bits + parity
bit (if any) + stop bits: 10 bits for the 8N1 format of the sorting line.
"""

from __future__ import annotations

FIXED_T35_S = 1.750e-3       # spec V1.02 section 2.5.1.1, baud > 19200
FIXED_T35_ABOVE_BAUD = 19200


def bits_per_char(bytesize: int = 8, parity: str = "N", stopbits: int = 1) -> int:
    return 1 + bytesize + (0 if parity.upper() == "N" else 1) + stopbits


def char_time_s(baud: int, bits: int = 10) -> float:
    """Seconds one character occupies the line."""
    return bits / baud


def frame_time_s(length: int, baud: int, bits: int = 10) -> float:
    """Seconds a frame of `length` bytes occupies the line."""
    return length * bits / baud


def t35_chars_s(baud: int, bits: int = 10) -> float:
    """3.5 character times, the plain definition of the inter-frame gap."""
    return 3.5 * bits / baud


def inter_frame_gap_s(baud: int, bits: int = 10) -> float:
    """The silent interval the specification asks for: 3.5 characters, or 1.75 ms above 19200 baud."""
    if baud > FIXED_T35_ABOVE_BAUD:
        return FIXED_T35_S
    return t35_chars_s(baud, bits)


def round_trip_limit_s(request_len: int, response_len: int, baud: int, bits: int = 10) -> float:
    """The least time one request/response can take on the line.

    The request's characters, the 3.5-character silence after it (the slave only knows the frame has
    ended after that silence), and the response's characters. Turnaround time in the slave, the UART
    FIFOs and the operating system come on top; a measurement can only be longer than this.
    """
    return frame_time_s(request_len + response_len, baud, bits) + t35_chars_s(baud, bits)
