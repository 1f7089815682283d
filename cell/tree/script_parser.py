"""Parse tree-script text into a small syntax tree, with BehaviorTree.CPP 4.10's grammar.

A Pratt parser with BT.CPP's binding powers (tighter binds higher):

    assignment  := = += -= *= /=     2   right operand is a whole expression; not chainable
    ternary     ? :                  4   then-branch is a whole expression, else-branch binds at 4
    logical or  ||                   6   left-associative, like every level below
    logical and &&                   8
    comparison  == != < > <= >=     10   chained: a < b < c means a < b and b < c
    bitwise     | ^                 12
    bitwise and &                   14
    additive    + - ..              16
    multiplic.  * /                 18
    prefix      - ! ~               20   (tighter than every infix operator)

Statements are expressions one after another, optionally separated by ``;`` (any number of them
between and after, none before the first). Assigning to something that is not a key is accepted
here and fails when run, as in BT.CPP. Literal rules: an integer literal outside the signed 64-bit
range reads as 0 (BT.CPP's ``from_chars`` leaves its output untouched on overflow); a real literal
that overflows to infinity or underflows to zero is a syntax error (BT.CPP's ``convertFromString``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cell.tree.script_errors import ScriptSyntaxError
from cell.tree.script_lexer import Kind, Token, tokenize

__all__ = [
    "MAX_DEPTH", "Assign", "Binary", "Compare", "Literal", "Name", "Node", "Ternary", "Unary",
    "parse_statements",
]

# Nesting deeper than this is refused so that neither the parser nor the evaluator (both recursive)
# can hit Python's recursion limit, whatever stack depth the tree calls them from. Real scripts
# nest a handful of levels.
MAX_DEPTH = 100

_INT64_MAX = 2**63 - 1


@dataclass(frozen=True, slots=True)
class Literal:
    """A constant: int, float (also ``true``/``false``, which BT.CPP stores as 1.0/0.0) or str."""

    value: Any
    pos: int
    depth: int = 1


@dataclass(frozen=True, slots=True)
class Name:
    """A blackboard key or an enum name, resolved when the script runs."""

    key: str
    pos: int
    depth: int = 1


@dataclass(frozen=True, slots=True)
class Unary:
    """``-x``, ``!x`` or ``~x``."""

    op: str
    operand: Node
    pos: int
    depth: int


@dataclass(frozen=True, slots=True)
class Binary:
    """An arithmetic, bitwise, logical or concatenation operator."""

    op: str
    left: Node
    right: Node
    pos: int
    depth: int


@dataclass(frozen=True, slots=True)
class Compare:
    """A comparison chain: ``operands[0] ops[0] operands[1] ops[1] operands[2] ...``."""

    ops: tuple[str, ...]
    operands: tuple[Node, ...]
    positions: tuple[int, ...]
    depth: int


@dataclass(frozen=True, slots=True)
class Ternary:
    """``condition ? then : otherwise``."""

    condition: Node
    then: Node
    otherwise: Node
    pos: int
    depth: int


@dataclass(frozen=True, slots=True)
class Assign:
    """``target op value`` with op one of ``:= = += -= *= /=``; target must be a `Name` at run time."""

    op: str
    target: Node
    value: Node
    pos: int
    depth: int


Node = Literal | Name | Unary | Binary | Compare | Ternary | Assign

_ASSIGN = {Kind.COLONEQ: ":=", Kind.EQUAL: "=", Kind.PLUSEQ: "+=", Kind.MINUSEQ: "-=",
           Kind.STAREQ: "*=", Kind.SLASHEQ: "/="}
_COMPARE = {Kind.EQEQ: "==", Kind.BANGEQ: "!=", Kind.LESS: "<", Kind.GREATER: ">",
            Kind.LESSEQ: "<=", Kind.GREATEREQ: ">="}
_BINARY = {Kind.PLUS: "+", Kind.MINUS: "-", Kind.STAR: "*", Kind.SLASH: "/", Kind.DOTDOT: "..",
           Kind.AMP: "&", Kind.PIPE: "|", Kind.CARET: "^", Kind.AMPAMP: "&&", Kind.PIPEPIPE: "||"}
_PREFIX = {Kind.MINUS: "-", Kind.TILDE: "~", Kind.BANG: "!"}

_ASSIGN_BP = 2
_TERNARY_BP = 4
_COMPARE_BP = 10
_PREFIX_BP = 20
_LEFT_BP: dict[Kind, int] = {
    **dict.fromkeys(_ASSIGN, _ASSIGN_BP),
    Kind.QUESTION: _TERNARY_BP,
    Kind.PIPEPIPE: 6,
    Kind.AMPAMP: 8,
    **dict.fromkeys(_COMPARE, _COMPARE_BP),
    Kind.PIPE: 12, Kind.CARET: 12,
    Kind.AMP: 14,
    Kind.PLUS: 16, Kind.MINUS: 16, Kind.DOTDOT: 16,
    Kind.STAR: 18, Kind.SLASH: 18,
}


def _int_literal(text: str) -> int:
    digits, base = (text[2:], 16) if text[:2] in ("0x", "0X") else (text, 10)
    significant = digits.lstrip("0")
    # Longer than any int64 in that base: out of range, and too long for int() to be worth it.
    if len(significant) > (16 if base == 16 else 19):
        return 0
    value = int(significant or "0", base)
    return value if value <= _INT64_MAX else 0


def _real_literal(tok: Token) -> float:
    value = float(tok.text)
    mantissa = tok.text.split("e")[0].split("E")[0]
    if math.isinf(value) or (value == 0.0 and mantissa.strip("0.") != ""):
        raise ScriptSyntaxError(f"Can't convert string [{tok.text}] to double", tok.pos)
    return value


class _Parser:
    def __init__(self, tokens: list[Token]) -> None:
        self.tokens = tokens
        self.i = 0
        self.nesting = 0

    def peek(self) -> Token:
        return self.tokens[self.i]

    def advance(self) -> Token:
        tok = self.tokens[self.i]
        if tok.kind is not Kind.END:
            self.i += 1
        return tok

    def expect(self, kind: Kind, what: str) -> Token:
        tok = self.peek()
        if tok.kind is not kind:
            raise ScriptSyntaxError(f"{what} (got '{tok.text}')", tok.pos)
        return self.advance()

    def statements(self) -> list[Node]:
        out: list[Node] = []
        while self.peek().kind is not Kind.END:
            out.append(self.expression(0))
            while self.peek().kind is Kind.SEMICOLON:
                self.advance()
        return out

    def _depth(self, pos: int, *children: Node) -> int:
        depth = 1 + max(c.depth for c in children)
        if depth > MAX_DEPTH:
            raise ScriptSyntaxError(f"expression nested more than {MAX_DEPTH} levels deep", pos)
        return depth

    def prefix(self) -> Node:
        tok = self.advance()
        kind = tok.kind
        op = _PREFIX.get(kind)
        if op is not None:
            operand = self.expression(_PREFIX_BP)
            return Unary(op, operand, tok.pos, self._depth(tok.pos, operand))
        if kind is Kind.LPAREN:
            inner = self.expression(0)
            self.expect(Kind.RPAREN, "expected ')'")
            return inner
        if kind is Kind.BOOLEAN:
            return Literal(1.0 if tok.text == "true" else 0.0, tok.pos)
        if kind is Kind.INTEGER:
            return Literal(_int_literal(tok.text), tok.pos)
        if kind is Kind.REAL:
            return Literal(_real_literal(tok), tok.pos)
        if kind is Kind.STRING:
            return Literal(tok.text, tok.pos)
        if kind is Kind.IDENTIFIER:
            return Name(tok.text, tok.pos)
        if kind is Kind.ERROR:
            raise ScriptSyntaxError(f"Invalid token '{tok.text}'", tok.pos)
        raise ScriptSyntaxError(f"Expected operand (got '{tok.text}')", tok.pos)

    def expression(self, min_bp: int) -> Node:
        self.nesting += 1
        if self.nesting > MAX_DEPTH:
            raise ScriptSyntaxError(f"expression nested more than {MAX_DEPTH} levels deep", self.peek().pos)
        left = self.prefix()
        while True:
            tok = self.peek()
            lbp = _LEFT_BP.get(tok.kind, -1)
            if lbp < min_bp:  # also when the token is no infix operator at all (-1)
                break
            if tok.kind in _ASSIGN:
                self.advance()
                value = self.expression(0)
                left = Assign(_ASSIGN[tok.kind], left, value, tok.pos, self._depth(tok.pos, left, value))
                break
            if tok.kind is Kind.QUESTION:
                self.advance()
                then = self.expression(0)
                self.expect(Kind.COLON, "expected ':' in ternary expression")
                otherwise = self.expression(_TERNARY_BP)
                left = Ternary(left, then, otherwise, tok.pos, self._depth(tok.pos, left, then, otherwise))
                break
            if tok.kind in _COMPARE:
                left = self.chain(left)
                continue
            self.advance()
            right = self.expression(lbp + 1)
            left = Binary(_BINARY[tok.kind], left, right, tok.pos, self._depth(tok.pos, left, right))
        self.nesting -= 1
        return left

    def chain(self, first: Node) -> Compare:
        ops: list[str] = []
        operands = [first]
        positions: list[int] = []
        while self.peek().kind in _COMPARE:
            tok = self.advance()
            ops.append(_COMPARE[tok.kind])
            positions.append(tok.pos)
            operands.append(self.expression(_COMPARE_BP + 1))
        return Compare(tuple(ops), tuple(operands), tuple(positions),
                       self._depth(positions[0], *operands))


def parse_statements(source: str) -> list[Node]:
    """The statements of `source` (possibly none); raises `ScriptSyntaxError`."""
    return _Parser(tokenize(source)).statements()
