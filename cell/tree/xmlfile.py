"""Safe XML reading with line numbers, on the standard library's expat parser.

Tree files come from integrators' editors and from Groot2, so the parser refuses anything a tree file
never needs: a DOCTYPE, entity declarations (no billion laughs), external entities. Every element keeps
the line it starts on, so each loader error can say ``PATH:LINE: error: MESSAGE``.
"""

from __future__ import annotations

import xml.parsers.expat
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from cell.errors import SourceError


@dataclass
class Element:
    tag: str
    attrib: dict[str, str]
    line: int
    source: str
    children: list[Element] = field(default_factory=list)
    text: str = ""

    def get(self, name: str, default: str | None = None) -> str | None:
        return self.attrib.get(name, default)

    def iter(self, tag: str | None = None) -> Iterator[Element]:
        if tag is None or self.tag == tag:
            yield self
        for child in self.children:
            yield from child.iter(tag)


class _Refused(Exception):
    def __init__(self, message: str, line: int) -> None:
        super().__init__(message)
        self.line = line


def parse_xml(text: str | bytes, source: str) -> Element:
    """Parse one XML document; raise `SourceError` naming the file and line of the problem."""
    parser = xml.parsers.expat.ParserCreate()
    parser.ordered_attributes = True
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    stack: list[Element] = []
    root: list[Element] = []

    def refuse(what: str) -> None:
        raise _Refused(f"{what} are not allowed in a tree file", parser.CurrentLineNumber)

    def start(tag: str, attrs: list[str]) -> None:
        attrib = dict(zip(attrs[0::2], attrs[1::2]))
        element = Element(tag, attrib, parser.CurrentLineNumber, source)
        if stack:
            stack[-1].children.append(element)
        else:
            root.append(element)
        stack.append(element)

    def end(tag: str) -> None:
        stack.pop()

    def chars(data: str) -> None:
        if stack:
            stack[-1].text += data

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    parser.StartDoctypeDeclHandler = lambda *a: refuse("DOCTYPE declarations")
    parser.EntityDeclHandler = lambda *a: refuse("entity declarations")
    parser.ExternalEntityRefHandler = lambda *a: refuse("external entities")  # type: ignore[assignment]
    try:
        parser.Parse(text, True)
    except _Refused as exc:
        raise SourceError(source, exc.line, str(exc)) from None
    except xml.parsers.expat.ExpatError as exc:
        raise SourceError(source, exc.lineno, f"not well-formed XML: {xml.parsers.expat.ErrorString(exc.code)}"
                          ) from None
    except RecursionError:
        raise SourceError(source, parser.CurrentLineNumber, "XML nested too deeply") from None
    if not root:
        raise SourceError(source, 1, "no XML document element")
    return root[0]


def read_xml(path: str | Path) -> Element:
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SourceError(str(p), None, f"cannot read file: {exc.strerror or exc}") from None
    if not data.strip():
        raise SourceError(str(p), 1, "the file is empty: expected <root BTCPP_format=\"4\">")
    return parse_xml(data, str(p))
