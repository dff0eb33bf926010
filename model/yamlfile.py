"""YAML files validated against pydantic models, with every error located.

People write mission and machine files by hand, so a mistake must come back as
``FILE:LINE:COL: field.path: message`` — never as a traceback. This module

* parses YAML into plain Python data while remembering where each key and value
  stood (:class:`LocatedData`),
* validates the data against a pydantic model and turns each pydantic error into
  a :class:`Located` message at the right line (unknown keys get a did-you-mean
  suggestion drawn from the fields the model allows at that place),
* lets callers add their own semantic checks, located by data path, through
  :class:`ConfigError`.

Duplicate keys, which PyYAML silently overwrites, are reported as errors. Files that
would hang or crash a YAML loader are refused with a located message too: aliases that
expand to more than :data:`MAX_NODES` values (a "billion laughs"), recursive aliases,
nesting deeper than :data:`MAX_DEPTH`, characters YAML does not allow (control
characters), bytes that are not UTF-8, values a tag cannot be read as (``!!int x``,
``2001-13-45``) and files with nothing in them.
"""

from __future__ import annotations

import difflib
import re
import sys
import types
import typing
from collections.abc import Hashable, Iterable, Iterator, MutableMapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import pydantic
import yaml

DataPath = tuple[str | int, ...]
ModelT = TypeVar("ModelT", bound=pydantic.BaseModel)

#: most values (keys, scalars, lists, mappings) a file may hold once its aliases are expanded: the
#: largest shipped file, the HX300 machine, holds 475 and a mission with its machine and tree inline
#: about 1,200; an alias bomb ("billion laughs", 9 anchors of 9 aliases) would expand to 387 million
MAX_NODES = 50_000
#: deepest nesting of lists and mappings a file may have: the default tree written as a ``tree:``
#: section is 40 deep; much deeper would overflow the recursion of the parser and of the checks
MAX_DEPTH = 100
#: largest file read [bytes]: PyYAML reads about 60 kB a second here, and the largest shipped file
#: is under 10 kB; a file far larger is not a mission (a height map's CSV, a log) and would take minutes
MAX_FILE_BYTES = 1 << 20
#: line breaks as YAML counts them (for locating a position given as a character offset)
_BREAKS = re.compile("\r\n|[\n\r\x85\u2028\u2029]")


@dataclass(frozen=True)
class Located:
    """One message about one place in one file."""

    file: str
    line: int  # 1-based
    column: int  # 1-based
    path: DataPath
    message: str

    def __str__(self) -> str:
        where = format_path(self.path) or "(top level)"
        message = self.message.replace("\r", "\\r").replace("\n", "\\n")  # one message, one line
        return f"{self.file}:{self.line}:{self.column}: {where}: {message}"


class ConfigError(Exception):
    """A file failed to load or validate; holds every located message."""

    def __init__(self, messages: Sequence[Located]):
        self.messages = list(messages)
        super().__init__("\n".join(str(m) for m in self.messages))


def format_path(path: DataPath) -> str:
    """``("plugins", "mapping", 0, "cell")`` -> ``plugins.mapping[0].cell``; a key that would not show
    (empty, blank, padded or with a line break) is quoted: ``site.' '``."""
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            name = str(part)
            if not name.strip() or name != name.strip() or not name.isprintable():
                name = repr(name)
            text += f".{name}" if text else name
    return text


Marks = MutableMapping[DataPath, tuple[int, int]]


@dataclass
class LocatedData:
    """Plain data parsed from YAML plus the position of every key and value."""

    file: str
    data: Any
    key_marks: Marks = field(default_factory=dict)
    value_marks: Marks = field(default_factory=dict)

    def locate(self, path: DataPath, *, key: bool = False, message: str) -> Located:
        """A message at ``path``; falls back to the nearest enclosing place that exists. A mark that carries
        its own ``file`` (a tree read from several XML files: its includes) locates the message there."""
        marks = (self.key_marks, self.value_marks) if key else (self.value_marks, self.key_marks)
        probe = tuple(path)
        while True:
            for table in marks:
                if probe in table:
                    mark = table[probe]
                    return Located(getattr(mark, "file", self.file), mark[0], mark[1], tuple(path), message)
            if not probe:
                return Located(self.file, 1, 1, tuple(path), message)
            probe = probe[:-1]

    def sub(self, path: DataPath) -> "LocatedData":
        """The located data below ``path`` (paths re-rooted), e.g. for a nested section.

        Its marks are views of these (:class:`_SubMarks`), not copies: the tree parser takes a
        section per node, and copying every mark each time made a tree's parse quadratic.
        """
        value = self.data
        for part in path:
            value = value[part]
        return LocatedData(self.file, value, _SubMarks(self.key_marks, path), _SubMarks(self.value_marks, path))


class _SubMarks(MutableMapping[DataPath, tuple[int, int]]):
    """The marks of a table below ``prefix``, re-rooted: looked up in the table, read-only."""

    def __init__(self, table: Marks, prefix: DataPath):
        if isinstance(table, _SubMarks):  # a section of a section: one lookup, not a chain
            table, prefix = table._table, table._prefix + tuple(prefix)
        self._table, self._prefix = table, tuple(prefix)

    def __getitem__(self, path: DataPath) -> tuple[int, int]:
        return self._table[self._prefix + tuple(path)]

    def __contains__(self, path: object) -> bool:
        return isinstance(path, tuple) and self._prefix + path in self._table

    def __iter__(self) -> Iterator[DataPath]:
        n = len(self._prefix)
        return iter([p[n:] for p in self._table if p[:n] == self._prefix])

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __bool__(self) -> bool:
        return self._prefix in self._table or any(True for _ in self)

    def __setitem__(self, path: DataPath, mark: tuple[int, int]) -> None:
        raise TypeError("the marks of a section are read-only")

    def __delitem__(self, path: DataPath) -> None:
        raise TypeError("the marks of a section are read-only")


class _Refused(yaml.MarkedYAMLError):
    """A file the loader will not compose (too many values once expanded, a recursive alias, too deep)."""


class _Limits:
    """PyYAML's composer under limits, so that no file can make it hang or overflow the stack.

    Counts, while composing, how many values the document holds once every alias is expanded
    (an alias adds the whole of what it refers to, so nested anchors multiply) and refuses at
    the alias that goes past :data:`MAX_NODES` — before anything is expanded; likewise nesting
    deeper than :data:`MAX_DEPTH`, as written or through aliases. An alias to a list or mapping
    that is still being composed (``&a [*a]``) is refused too: the data would contain itself.
    """

    anchors: dict[str, yaml.Node]

    def _start_limits(self) -> None:
        self._shape: dict[yaml.Node, tuple[int, int]] = {}  # each composed node: (values, depth) once expanded
        self._expanded = 0
        self._depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        mark = self.peek_event().start_mark  # type: ignore[attr-defined]
        if self.check_event(yaml.AliasEvent):  # type: ignore[attr-defined]
            node = super().compose_node(parent, index)  # type: ignore[misc]
            shape = self._shape.get(node)
            if shape is None:
                raise _Refused(None, None, f"the alias *{self._anchor_of(node)} refers to a value that contains "
                                           f"it (a recursive structure)", mark)
            self._count(shape[0], mark)
            return node
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise _Refused(None, None, f"lists and mappings nested more than {MAX_DEPTH} deep", mark)
        node = super().compose_node(parent, index)  # type: ignore[misc]
        self._depth -= 1
        if isinstance(node, yaml.SequenceNode):
            children = [self._shape[child] for child in node.value]
        elif isinstance(node, yaml.MappingNode):
            children = [self._shape[part] for pair in node.value for part in pair]
        else:
            children = []
        depth = 1 + max((d for _, d in children), default=0)
        if depth > MAX_DEPTH:
            raise _Refused(None, None, f"lists and mappings nested more than {MAX_DEPTH} deep once the aliases in "
                                       f"this value are expanded", mark)
        self._shape[node] = (1 + sum(n for n, _ in children), depth)
        self._count(1, mark)
        return node

    def _count(self, added: int, mark: yaml.Mark) -> None:
        self._expanded += added
        if self._expanded > MAX_NODES:
            raise _Refused(None, None, f"the aliases expand the file to more than {MAX_NODES:,} values (anchors "
                                       f"holding aliases of other anchors multiply: a 'billion laughs')", mark)

    def _anchor_of(self, node: yaml.Node) -> str:
        return next((name for name, anchored in self.anchors.items() if anchored is node), "?")


class _PurePythonLoader(_Limits, yaml.SafeLoader):
    """The bounded loader on PyYAML's pure-Python scanner and parser (where PyYAML is built without libyaml)."""

    def __init__(self, text: str):
        super().__init__(text)
        self._start_limits()

    def fetch_flow_sequence_start(self) -> None:
        self._flow_limit()
        super().fetch_flow_sequence_start()

    def fetch_flow_mapping_start(self) -> None:
        self._flow_limit()
        super().fetch_flow_mapping_start()

    def _flow_limit(self) -> None:
        """Refuse deep ``[[[...`` while scanning: PyYAML's scanner takes time quadratic in the nesting of a line."""
        if self.flow_level >= MAX_DEPTH:
            raise _Refused(None, None, f"lists and mappings nested more than {MAX_DEPTH} deep", self.get_mark())


if yaml.__with_libyaml__:
    class _LibyamlLoader(_Limits, yaml.composer.Composer, yaml.cyaml.CParser, yaml.constructor.SafeConstructor,
                         yaml.resolver.Resolver):
        """The bounded loader on libyaml's scanner and parser (PyYAML's C parser, a tenth of the pure-Python
        one's time: 20 ms of a machine file's read), with PyYAML's own composer in Python on its events, so that
        the limits are kept node by node. A text it refuses is read again by :class:`_PurePythonLoader` for the
        message (:func:`parse_yaml`)."""

        def __init__(self, text: str):
            yaml.cyaml.CParser.__init__(self, text)
            yaml.composer.Composer.__init__(self)
            yaml.constructor.SafeConstructor.__init__(self)
            yaml.resolver.Resolver.__init__(self)
            self._start_limits()

    _BoundedLoader: type[_Limits] = _LibyamlLoader
else:  # pragma: no cover - PyYAML's wheels come with libyaml
    _BoundedLoader = _PurePythonLoader


def _position(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of a character offset, counting line breaks as YAML does."""
    breaks = list(_BREAKS.finditer(text, 0, offset))
    start = breaks[-1].end() if breaks else 0
    return len(breaks) + 1, offset - start + 1


def _empty(node: yaml.Node | None) -> bool:
    """Whether a document holds nothing: no node, or a bare ``---`` (an empty plain scalar)."""
    return node is None or (isinstance(node, yaml.ScalarNode) and node.value == "" and not node.style
                            and node.tag == "tag:yaml.org,2002:null")


def parse_yaml(text: str, file: str = "<string>", *, allow_empty: bool = True) -> LocatedData:
    """Parse YAML text into :class:`LocatedData`; syntax errors become :class:`ConfigError`.

    An empty document (nothing but comments and blank lines) is ``{}``, or with
    ``allow_empty=False`` the one error "the file is empty".

    libyaml reads the text (:data:`_BoundedLoader`); a text it will not read is read again by
    PyYAML's pure-Python parser, whose messages say what it found where (``expected ',' or ']',
    but got '}'``), count positions in characters and refuse nesting at :data:`MAX_DEPTH` (libyaml
    stops at 1,000 levels, in words of its own).
    """
    try:
        node, loader = _compose(text, file, _BoundedLoader)
    except ConfigError:
        if _BoundedLoader is _PurePythonLoader:
            raise
        node, loader = _compose(text, file, _PurePythonLoader)  # its own mistake, in PyYAML's words
    located = LocatedData(file, None)
    errors: list[Located] = []
    if _empty(node):
        if not allow_empty:
            raise ConfigError([Located(file, 1, 1, (), "the file is empty")])
        located.data = {}
    else:
        located.data = _convert(node, (), located, loader, errors)
    if errors:
        raise ConfigError(errors)
    return located


def _compose(text: str, file: str, loader_class: type[_Limits]) -> tuple[yaml.Node | None, Any]:
    """The document's node graph, composed under the limits by ``loader_class``, and the loader (its constructor
    makes the values); what it cannot compose is a located :class:`ConfigError`."""
    loader: Any = None
    try:
        loader = loader_class(text)  # type: ignore[call-arg]  # the pure-Python reader checks every character here
        return loader.get_single_node(), loader
    except yaml.reader.ReaderError as exc:  # a control character or another one YAML does not allow
        line, column = _position(text, exc.position)
        code = exc.character if isinstance(exc.character, int) else ord(exc.character)
        raise ConfigError([Located(file, line, column, (), f"the character U+{code:04X} is not allowed in YAML "
                                                           f"(a control character); remove it")]) from None
    except _Refused as exc:
        mark = exc.problem_mark
        raise ConfigError([Located(file, mark.line + 1, mark.column + 1, (), f"refused: {exc.problem}")]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, column = (mark.line + 1, mark.column + 1) if mark else (1, 1)
        problem = exc.problem or "invalid YAML"
        if exc.context:
            problem = f"{problem} ({exc.context})"
        raise ConfigError([Located(file, line, column, (), f"YAML syntax error: {problem}")]) from None
    except yaml.YAMLError as exc:  # pragma: no cover - the reader's and composer's errors are caught above
        raise ConfigError([Located(file, 1, 1, (), f"YAML error: {exc}")]) from None
    finally:
        if loader is not None:
            loader.dispose()


def read_text(path: str | Path, reads_as: str) -> str:
    """A configuration file's text (UTF-8, universal newlines); a missing, unreadable, too large or badly encoded
    file is a located error. ``reads_as`` ends the too-large message ("the most earthcut reads as ...")."""
    path = Path(path)
    try:
        with path.open("rb") as stream:  # no more than the limit: a device such as /dev/zero never ends
            raw = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError([Located(str(path), 1, 1, (), "file not found")]) from None
    except OSError as exc:
        raise ConfigError([Located(str(path), 1, 1, (), f"cannot read file: {exc}")]) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ConfigError([Located(str(path), 1, 1, (), f"the file is larger than {MAX_FILE_BYTES >> 20} MiB, the "
                                                        f"most earthcut reads as {reads_as}")])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:  # located at the first byte that is not UTF-8
        before = raw[:exc.start].decode("utf-8")
        line, column = _position(before, len(before))
        raise ConfigError([Located(str(path), line, column, (), f"cannot read file: {exc}")]) from None
    # universal newlines, as text mode reads a file
    return text.replace("\r\n", "\n").replace("\r", "\n")


def read_yaml(path: str | Path) -> LocatedData:
    """Read and parse a YAML file; a missing, unreadable or empty file is a located error too."""
    return parse_yaml(read_text(path, "YAML (is it a mission?)"), str(Path(path)), allow_empty=False)


def _mark(node: yaml.Node) -> tuple[int, int]:
    return node.start_mark.line + 1, node.start_mark.column + 1


def _convert(node: yaml.Node, path: DataPath, out: LocatedData, loader: yaml.SafeLoader,
             errors: list[Located]) -> Any:
    out.value_marks.setdefault(path, _mark(node))
    if isinstance(node, yaml.MappingNode):
        result: dict[Any, Any] = {}
        for key_node, value_node in _merged_pairs(node):
            key = _construct(key_node, path, out, loader, errors)
            if key is _UNREADABLE:
                continue
            if isinstance(key, (list, dict)) or not isinstance(key, Hashable):  # e.g. a !!set
                line, col = _mark(key_node)
                errors.append(Located(out.file, line, col, path, "mapping keys must be scalars"))
                continue
            if key in result:
                line, col = _mark(key_node)
                first = out.key_marks.get(path + (key,), (line, col))[0]
                errors.append(Located(out.file, line, col, path + (key,),
                                      f"duplicate key {key!r} (first given on line {first})"))
                continue
            out.key_marks[path + (key,)] = _mark(key_node)
            result[key] = _convert(value_node, path + (key,), out, loader, errors)
        return result
    if isinstance(node, yaml.SequenceNode):
        return [_convert(child, path + (i,), out, loader, errors) for i, child in enumerate(node.value)]
    return _construct(node, path, out, loader, errors)


#: stands for a value that could not be read (its error is already recorded)
_UNREADABLE = object()


def _construct(node: yaml.Node, path: DataPath, out: LocatedData, loader: yaml.SafeLoader,
               errors: list[Located]) -> Any:
    """The Python value of a scalar (or of a key) node; a value its tag cannot make is a located error.

    PyYAML's constructors raise what Python raises on the text: ``ValueError`` for
    ``2001-13-45`` (a date by its form) or a 5,000-digit integer, ``KeyError`` for
    ``!!bool maybe``, ``AttributeError`` for ``!!timestamp x``, ``IndexError`` for an empty ``!!int``
    (found by the fuzz suite); an unknown tag is a
    ``ConstructorError``.
    """
    try:
        return loader.construct_object(node, deep=True)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or node.start_mark
        problem = exc.problem or "cannot read this value"
        errors.append(Located(out.file, mark.line + 1, mark.column + 1, path, f"YAML error: {problem}"))
    except (ValueError, TypeError, KeyError, AttributeError, OverflowError, IndexError) as exc:
        line, col = _mark(node)
        tag = node.tag.rsplit(":", 1)[-1] if node.tag.startswith("tag:yaml.org,2002:") else node.tag
        if isinstance(node, yaml.ScalarNode):
            text = node.value if len(node.value) <= 40 else f"{node.value[:20]}... ({len(node.value)} characters)"
            what = repr(text)
        else:
            what = "this value"
        reason = ""
        if isinstance(exc, ValueError) and "digits" in str(exc) and tag == "int":
            reason = f": more than {sys.get_int_max_str_digits()} digits"
        elif isinstance(exc, ValueError):
            reason = f": {exc}"
        errors.append(Located(out.file, line, col, path, f"cannot read {what} as a YAML {tag}{reason}"))
    return _UNREADABLE


def _merged_pairs(node: yaml.MappingNode) -> list[tuple[yaml.Node, yaml.Node]]:
    """Key/value node pairs of a mapping with YAML merge keys (``<<: *anchor``) expanded."""
    own: list[tuple[yaml.Node, yaml.Node]] = []
    merged: list[tuple[yaml.Node, yaml.Node]] = []
    for key_node, value_node in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":
            sources = value_node.value if isinstance(value_node, yaml.SequenceNode) else [value_node]
            for source in sources:
                if isinstance(source, yaml.MappingNode):
                    merged.extend(_merged_pairs(source))
        else:
            own.append((key_node, value_node))
    own_keys = {k.value for k, _ in own if isinstance(k, yaml.ScalarNode)}
    return own + [(k, v) for k, v in merged if not (isinstance(k, yaml.ScalarNode) and k.value in own_keys)]


# --------------------------------------------------------------------------- validation


def validate(model: type[ModelT], located: LocatedData, *, context: dict[str, Any] | None = None) -> ModelT:
    """Validate located data against ``model``; every error becomes a located message."""
    try:
        return model.model_validate(located.data, context=context)
    except pydantic.ValidationError as exc:
        raise ConfigError(locate_validation_errors(model, located, exc)) from None


def locate_validation_errors(model: type[pydantic.BaseModel], located: LocatedData,
                             exc: pydantic.ValidationError) -> list[Located]:
    """Turn a pydantic ``ValidationError`` into located messages, one per mistake.

    A misspelt key shows up in pydantic twice — the unknown key and the missing field
    it was meant to be; only the unknown key (with its did-you-mean) is reported.
    """
    messages: list[Located] = []
    seen: set[tuple[DataPath, str]] = set()
    suggested: set[DataPath] = set()  # fields a did-you-mean already points to
    missing: list[Located] = []
    for error in _best_union_members(located.data, exc.errors(include_url=False)):
        path, absent = _data_path(located.data, error["loc"])
        kind = error["type"]
        if kind == "extra_forbidden":
            key = path[-1] if path else error["loc"][-1]
            message = f"unknown field {key!r}"
            allowed = allowed_keys(model, located.data, path[:-1])
            suggestion = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
            if suggestion:
                message += f"; did you mean {suggestion[0]!r}?"
                suggested.add(path[:-1] + (suggestion[0],))
            elif allowed:
                message += f"; allowed here: {', '.join(sorted(allowed))}"
            entry = located.locate(path, key=True, message=message)
        elif kind == "missing":
            # Point at the mapping that lacks the field; name the field in the path.
            missing.append(located.locate(path + absent, message="required field is missing"))
            continue
        elif kind == "union_tag_invalid":  # an unknown ``kind:``: the did-you-mean of an unknown key
            entry = located.locate(path + absent, message=_describe(error) + _tag_suggestion(error))
        else:
            entry = located.locate(path + absent, message=_describe(error))
        signature = (entry.path, entry.message)
        if signature not in seen:  # unions report the same mistake once per member
            seen.add(signature)
            messages.append(entry)
    messages += [m for m in missing if m.path not in suggested and (m.path, m.message) not in seen]
    return sorted(messages, key=lambda m: (m.line, m.column))


def _best_union_members(data: Any, errors: list[Any]) -> list[Any]:
    """Keep, for each value validated against a plain union, the errors of its closest member.

    pydantic reports every member's errors (its ``loc`` names the member, e.g.
    ``("items", 0, "Inner", "size")``); a person wants only those of the member they
    meant, taken to be the one with the fewest complaints.
    """
    groups: dict[tuple[Any, ...], dict[Any, list[Any]]] = {}
    plain: list[Any] = []
    for error in errors:
        split = _union_split(data, error["loc"])
        if split is None:
            plain.append(error)
        else:
            prefix, member = split
            groups.setdefault(prefix, {}).setdefault(member, []).append(error)
    kept = list(plain)
    for members in groups.values():
        kept.extend(min(members.values(), key=len))
    return kept


def _union_split(data: Any, loc: Iterable[str | int]) -> tuple[tuple[Any, ...], Any] | None:
    """``(loc prefix, member tag)`` of the first loc element that is not in the data, if not last."""
    loc = list(loc)
    node = data
    for i, part in enumerate(loc[:-1]):
        if not _has(node, part):
            return tuple(loc[:i]), part
        node = node[part]
    return None


def _has(node: Any, part: str | int) -> bool:
    """Whether ``part`` names a key of a mapping or an index of a list in the data."""
    if isinstance(node, dict):
        return part in node
    return isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)


def _tag_suggestion(error: dict[str, Any]) -> str:
    """``; did you mean 'slope'?`` for a discriminator value (``kind: slop``) close to an expected one."""
    context = error.get("ctx") or {}
    expected = re.findall(r"'((?:[^'\\]|\\.)*)'", str(context.get("expected_tags", "")))
    close = difflib.get_close_matches(str(context.get("tag", "")), expected, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _describe(error: dict[str, Any]) -> str:
    message = error["msg"]
    if message.startswith("Value error, "):
        message = message[len("Value error, "):]
    if message.startswith("Assertion failed, "):
        message = message[len("Assertion failed, "):]
    if error["type"] not in ("value_error", "assertion_error") and "input" in error:
        value = error["input"]
        if isinstance(value, (str, int, float, bool)) or value is None:
            message += f" (got {value!r})"
    return message


def _data_path(data: Any, loc: Iterable[str | int]) -> tuple[DataPath, DataPath]:
    """Split a pydantic ``loc`` into the part that exists in the data and the rest.

    pydantic puts union tags and validator names into ``loc`` (e.g.
    ``("site", "slope", "angle")``); elements that do not name a key or index of the
    data are skipped, except a trailing one on a mapping, which is a field the data
    lacks (a trailing one on a scalar is a union tag: the error is the scalar's).
    """
    loc = list(loc)
    path: list[str | int] = []
    node = data
    for i, part in enumerate(loc):
        if _has(node, part):
            path.append(part)
            node = node[part]
        elif i == len(loc) - 1 and isinstance(node, (dict, list)):
            return tuple(path), (part,)
    return tuple(path), ()


def allowed_keys(model: type[pydantic.BaseModel], data: Any, path: DataPath) -> list[str]:
    """Field names the model allows at ``path`` of ``data`` (for did-you-mean hints)."""
    target: Any = model
    node = data
    for part in path:
        target = _unwrap(target, node)
        if isinstance(target, type) and issubclass(target, pydantic.BaseModel):
            info = target.model_fields.get(part) if isinstance(part, str) else None
            if info is None:
                return []
            target = info.annotation
        elif typing.get_origin(target) in (list, tuple, Sequence) and isinstance(part, int):
            args = typing.get_args(target)
            target = args[0] if args else Any
        elif typing.get_origin(target) in (dict, typing.Mapping):
            args = typing.get_args(target)
            target = args[1] if len(args) == 2 else Any
        else:
            return []
        node = node[part] if isinstance(node, (dict, list)) else None
    target = _unwrap(target, node)
    if isinstance(target, type) and issubclass(target, pydantic.BaseModel):
        return [info.alias or name for name, info in target.model_fields.items()]
    return []


def _unwrap(annotation: Any, node: Any) -> Any:
    """Strip Annotated/Optional; for a union of models pick the member that fits ``node``."""
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        members = [_unwrap(a, node) for a in typing.get_args(annotation) if a is not type(None)]
        models = [m for m in members if isinstance(m, type) and issubclass(m, pydantic.BaseModel)]
        if isinstance(node, dict) and models:
            return max(models, key=lambda m: _fit(m, node))
        if len(members) == 1:
            return members[0]
        containers = [m for m in members if typing.get_origin(m) in (list, dict)]
        return containers[0] if containers else annotation
    return annotation


def _fit(model: type[pydantic.BaseModel], node: dict[str, Any]) -> tuple[int, int]:
    """How well a data mapping fits a model: matching discriminator first, then shared keys."""
    score = 0
    for name, info in model.model_fields.items():
        literal = info.annotation
        if typing.get_origin(literal) is typing.Literal and node.get(name) in typing.get_args(literal):
            score += 100
    return score, len(set(node) & set(model.model_fields))
