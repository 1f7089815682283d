"""Tokens of the tree script language, scanned the way BehaviorTree.CPP 4.10's tokenizer does.

The scanner never fails: text it cannot read becomes an `ERROR` token, and the parser reports it
when it reaches it (so the first problem in reading order is the one reported, as in BT.CPP).
Only ASCII letters, digits and ``_`` make identifiers (BT.CPP uses the C locale's ``isalpha``);
``@`` may start one (``@key`` names the root blackboard) but not continue it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, auto

__all__ = ["Kind", "Token", "tokenize"]


class Kind(Enum):
    """What a token is."""

    INTEGER = auto()
    REAL = auto()
    STRING = auto()
    BOOLEAN = auto()
    IDENTIFIER = auto()
    PLUS = auto()
    MINUS = auto()
    STAR = auto()
    SLASH = auto()
    DOTDOT = auto()
    AMP = auto()
    PIPE = auto()
    CARET = auto()
    TILDE = auto()
    AMPAMP = auto()
    PIPEPIPE = auto()
    BANG = auto()
    EQEQ = auto()
    BANGEQ = auto()
    LESS = auto()
    GREATER = auto()
    LESSEQ = auto()
    GREATEREQ = auto()
    COLONEQ = auto()
    EQUAL = auto()
    PLUSEQ = auto()
    MINUSEQ = auto()
    STAREQ = auto()
    SLASHEQ = auto()
    QUESTION = auto()
    COLON = auto()
    LPAREN = auto()
    RPAREN = auto()
    SEMICOLON = auto()
    END = auto()
    ERROR = auto()


@dataclass(frozen=True, slots=True)
class Token:
    """One token: its kind, its text (a string literal's text is without the quotes), its offset."""

    kind: Kind
    text: str
    pos: int


_TWO_CHAR = {
    "..": Kind.DOTDOT, "&&": Kind.AMPAMP, "||": Kind.PIPEPIPE, "==": Kind.EQEQ, "!=": Kind.BANGEQ,
    "<=": Kind.LESSEQ, ">=": Kind.GREATEREQ, ":=": Kind.COLONEQ, "+=": Kind.PLUSEQ,
    "-=": Kind.MINUSEQ, "*=": Kind.STAREQ, "/=": Kind.SLASHEQ,
}
_ONE_CHAR = {
    "+": Kind.PLUS, "-": Kind.MINUS, "*": Kind.STAR, "/": Kind.SLASH, "&": Kind.AMP, "|": Kind.PIPE,
    "^": Kind.CARET, "~": Kind.TILDE, "!": Kind.BANG, "<": Kind.LESS, ">": Kind.GREATER,
    "=": Kind.EQUAL, "?": Kind.QUESTION, ":": Kind.COLON, "(": Kind.LPAREN, ")": Kind.RPAREN,
    ";": Kind.SEMICOLON,
}
_SPACE = frozenset(" \t\n\r")
_DIGITS = frozenset("0123456789")
_HEX = frozenset("0123456789abcdefABCDEF")
_ALPHA = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ")
_IDENT_CHAR = _ALPHA | _DIGITS | {"_"}
_IDENT_START = _ALPHA | {"_", "@"}


def _skip_garbage(src: str, i: int) -> int:
    """Swallow the rest of a malformed number (``0x1G``, ``65.x``) so it is one error token."""
    while i < len(src) and (src[i] in _IDENT_CHAR or src[i] == "."):
        i += 1
    return i


def _scan_hex(src: str, i: int) -> tuple[int, bool]:
    """Scan ``0x...`` from its ``0``; return (end, ok). Hex has no fraction and no exponent."""
    i += 2
    ok = i < len(src) and src[i] in _HEX
    while i < len(src) and src[i] in _HEX:
        i += 1
    if i < len(src) and (src[i] == "." or src[i] in _IDENT_CHAR):
        return _skip_garbage(src, i), False
    return i, ok


def _scan_decimal(src: str, i: int) -> tuple[int, bool, bool]:
    """Scan a decimal number; return (end, ok, is_real)."""
    n = len(src)
    real = False
    while i < n and src[i] in _DIGITS:
        i += 1
    if i < n and src[i] == ".":
        if i + 1 < n and src[i + 1] == ".":
            pass  # "65..x" is the integer 65 and the concatenation operator
        elif i + 1 < n and src[i + 1] in _DIGITS:
            real = True
            i += 1
            while i < n and src[i] in _DIGITS:
                i += 1
        else:
            return _skip_garbage(src, i + 1), False, False  # "65." or "65.x"
    if i < n and src[i] in "eE":
        real = True
        i += 1
        if i < n and src[i] in "+-":
            i += 1
        if i >= n or src[i] not in _DIGITS:
            return i, False, real
        while i < n and src[i] in _DIGITS:
            i += 1
    if i < n and src[i] in _IDENT_START:  # "3foo", "65.43foo"
        while i < n and src[i] in _IDENT_CHAR:
            i += 1
        return i, False, real
    return i, True, real


def tokenize(src: str) -> list[Token]:
    """The tokens of `src`, ending with one `END` token at ``len(src)``."""
    tokens: list[Token] = []
    n = len(src)
    i = 0
    while i < n:
        c = src[i]
        if c in _SPACE:
            i += 1
            continue
        start = i
        if c == "'":
            end = src.find("'", i + 1)
            if end < 0:
                tokens.append(Token(Kind.ERROR, src[start:], start))
                i = n
            else:
                tokens.append(Token(Kind.STRING, src[start + 1:end], start))
                i = end + 1
            continue
        if c in _DIGITS:
            if c == "0" and i + 1 < n and src[i + 1] in "xX":
                i, ok = _scan_hex(src, i)
                kind = Kind.INTEGER if ok else Kind.ERROR
            else:
                i, ok, real = _scan_decimal(src, i)
                kind = Kind.ERROR if not ok else (Kind.REAL if real else Kind.INTEGER)
            tokens.append(Token(kind, src[start:i], start))
            continue
        if c in _IDENT_START:
            i += 1
            while i < n and src[i] in _IDENT_CHAR:
                i += 1
            text = src[start:i]
            tokens.append(Token(Kind.BOOLEAN if text in ("true", "false") else Kind.IDENTIFIER, text, start))
            continue
        two = _TWO_CHAR.get(src[i:i + 2])
        if two is not None:
            tokens.append(Token(two, src[i:i + 2], start))
            i += 2
            continue
        tokens.append(Token(_ONE_CHAR.get(c, Kind.ERROR), c, start))
        i += 1
    tokens.append(Token(Kind.END, "", n))
    return tokens
