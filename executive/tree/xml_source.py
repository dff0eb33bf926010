"""XML read with the position of every element and attribute, so that a mistake is located (FILE:LINE:COL).

ElementTree forgets where elements stood; this reads with expat directly and keeps, for
each element, its line and column and those of each attribute. Files that would hang or
crash a reader are refused with a located message: a ``<!DOCTYPE>`` (entity expansion),
nesting deeper than :data:`MAX_DEPTH`, files over :data:`~earthcut.model.yamlfile.MAX_FILE_BYTES`.

Each element knows its file too (a tree may include other files, :mod:`.xml_include`): its
positions are :class:`Mark` s, a ``(line, column)`` that carries the file it is in.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

from earthcut.model.yamlfile import ConfigError, Located, read_text

#: deepest nesting of elements read (the default tree is 20 deep)
MAX_DEPTH = 100

Position = tuple[int, int]  # 1-based line and column


class Mark(tuple):
    """A position ``(line, column)`` (it is that tuple) in ``file``: marks of a tree read from several files."""

    file: str

    def __new__(cls, file: str, line: int, column: int) -> "Mark":
        mark = super().__new__(cls, (line, column))
        mark.file = file
        return mark

    def __getnewargs__(self) -> tuple[str, int, int]:  # type: ignore[override]  # copy and pickle
        return self.file, self[0], self[1]


@dataclass
class XmlElement:
    """One element: tag, attributes (in file order), children, where each stands, and the file it is in."""

    tag: str
    attrib: dict[str, str]
    line: int
    column: int
    attr_positions: dict[str, Position] = field(default_factory=dict)
    children: list["XmlElement"] = field(default_factory=list)
    file: str = ""

    @property
    def position(self) -> Mark:
        return Mark(self.file, self.line, self.column)

    def attr_position(self, name: str) -> Mark:
        return Mark(self.file, *self.attr_positions.get(name, (self.line, self.column)))

    @property
    def where(self) -> str:
        """``FILE:LINE:COL`` of the element."""
        return f"{self.file}:{self.line}:{self.column}"


class _Refused(Exception):
    """Raised inside an expat handler to stop reading (the message is located by the caller)."""


def _attribute_positions(data: bytes, start: int, names: list[str], line: int, column: int) -> dict[str, Position]:
    """Where each attribute name stands in the start tag that begins at byte ``start``."""
    end = data.find(b">", start)
    tag = data[start:end if end >= 0 else len(data)]
    found: dict[str, Position] = {}
    for name in names:
        match = re.search(rb"[\s]" + re.escape(name.encode()) + rb"\s*=", tag)
        if match is None:
            continue
        before = tag[:match.start() + 1].decode("utf-8", "replace")
        breaks = before.count("\n")
        found[name] = (line + breaks, (len(before) - before.rfind("\n") if breaks else column + len(before)))
    return found


def parse_xml(text: str, file: str) -> XmlElement:
    """The root element of ``text``; :class:`ConfigError` (located) if it is not well-formed XML."""
    data = text.encode("utf-8")
    parser = expat.ParserCreate()
    parser.ordered_attributes = True
    stack: list[XmlElement] = []
    roots: list[XmlElement] = []

    def start(tag: str, attributes: list[str]) -> None:
        if len(stack) >= MAX_DEPTH:
            raise _Refused(f"elements nested more than {MAX_DEPTH} deep")
        line, column = parser.CurrentLineNumber, parser.CurrentColumnNumber + 1
        names, values = attributes[0::2], attributes[1::2]
        element = XmlElement(tag, dict(zip(names, values)), line, column,
                             _attribute_positions(data, parser.CurrentByteIndex, names, line, column), file=file)
        (stack[-1].children if stack else roots).append(element)
        stack.append(element)

    def end(tag: str) -> None:
        stack.pop()

    def doctype(*args: object) -> None:
        raise _Refused("a <!DOCTYPE> is not read (entities could expand without bound); a tree file needs none")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise ConfigError([Located(file, exc.lineno, exc.offset + 1, (), f"not well-formed XML: "
                                                                         f"{expat.ErrorString(exc.code)}")]) from None
    except _Refused as exc:
        raise ConfigError([Located(file, parser.CurrentLineNumber, parser.CurrentColumnNumber + 1, (),
                                   str(exc))]) from None
    return roots[0]


def read_xml(path: str | Path) -> XmlElement:
    """Read and parse an XML file; a missing, unreadable, too large or badly encoded file is a located error."""
    return parse_xml(read_text(path, "a tree"), str(Path(path)))
