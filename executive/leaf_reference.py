"""The node reference of the task tree's leaves: ``earthcut leaves`` and docs/leaves.md.

For every leaf registered under ``earthcut.behaviours`` it gathers what a tree author
needs — BehaviorTree.CPP's node models, Nav2's docstrings — from the leaf class itself,
so the reference cannot drift from the code:

* its ports (``inputs`` read, ``outputs`` written; default blackboard key, meaning),
* its parameters (the ``Config`` model's fields: type, default, description),
* the plugin slots it calls (``requires``), whether it is a condition, and its summary,
* its tick-by-tick truth table where its docstring, or its module's, has one (an RST
  simple table), and a ``Lifecycle`` paragraph where there is one.

A module's table belongs to the leaves its caption names (````Inspect```` lifecycle
...), else to those its first line names, else to all of the module's leaves.
"""

from __future__ import annotations

import inspect
import json
import re
import sys
from dataclasses import asdict, dataclass
from typing import Any

from pydantic import BaseModel

from .registry import Registry

_BORDER = re.compile(r"^\s*=+( +=+)+\s*$")
_NAMED = re.compile(r"``(\w+)\??``")
_ROLE = re.compile(r":\w+:`~?\.?([^`]+)`")
_TYPES = {"number": "float", "integer": "int", "string": "str", "boolean": "bool", "null": "null",
          "object": "mapping", "array": "list"}
_BOUNDS = (("exclusiveMinimum", ">"), ("minimum", ">="), ("exclusiveMaximum", "<"), ("maximum", "<="))


@dataclass(frozen=True)
class PortInfo:
    name: str
    key: str  # the default blackboard key (a tree may remap it)
    access: str  # "read" or "write"
    description: str


@dataclass(frozen=True)
class ParameterInfo:
    name: str
    type: str
    default: Any  # the value as a file gives it (JSON-able); None where required
    required: bool
    description: str


@dataclass(frozen=True)
class TruthTable:
    caption: str  # the sentence before the table
    text: str  # the RST simple table, as written
    source: str  # "class" or "module" docstring


@dataclass(frozen=True)
class LeafInfo:
    name: str  # the entry-point name, as written in a tree
    module: str
    cls: str
    summary: str
    condition: bool
    built: bool
    issue: str | None
    requires: tuple[str, ...]
    description: str  # the class docstring
    ports: tuple[PortInfo, ...]
    parameters: tuple[ParameterInfo, ...]
    truth_table: TruthTable | None
    lifecycle: str | None


@dataclass(frozen=True)
class Reference:
    leaves: tuple[LeafInfo, ...]
    failed: tuple[tuple[str, str], ...]  # (name, why) of leaves that did not load

    def modules(self) -> dict[str, list[LeafInfo]]:
        """Leaves by module, modules and leaves sorted by name."""
        grouped: dict[str, list[LeafInfo]] = {}
        for leaf in sorted(self.leaves, key=lambda leaf: (leaf.module, leaf.name)):
            grouped.setdefault(leaf.module, []).append(leaf)
        return grouped


# ----------------------------------------------------------------------------- gathering


def reference(registry: Registry, names: list[str] | None = None) -> Reference:
    """The reference of the registry's leaves (those of ``names`` only, when given)."""
    from earthcut.behaviours.leaf import Leaf  # noqa: PLC0415

    loaded: dict[str, type] = {}
    failed = []
    for entry in registry.entries("behaviours"):
        if names is not None and entry.name not in names:
            continue
        obj = entry.try_load()
        if isinstance(obj, type) and issubclass(obj, Leaf):
            loaded[entry.name] = obj
        else:
            failed.append((entry.name, entry.error or f"not an earthcut leaf ({obj!r})"))
    by_module: dict[str, list[str]] = {}
    for name, cls in loaded.items():
        by_module.setdefault(cls.__module__, []).append(name)
    leaves = tuple(describe(name, cls, {n: loaded[n] for n in by_module[cls.__module__]})
                   for name, cls in loaded.items())
    return Reference(leaves, tuple(failed))


def describe(name: str, cls: type, neighbours: dict[str, type] | None = None) -> LeafInfo:
    """One leaf's entry; ``neighbours`` (name -> class) are the registered leaves of its module."""
    neighbours = neighbours or {name: cls}
    own = inspect.getdoc(cls) or ""
    module_doc = inspect.getdoc(sys.modules.get(cls.__module__)) or ""
    table = _own_table(own) or _module_table(module_doc, name, cls, neighbours)
    lifecycle = _lifecycle(own)
    if lifecycle is None and _owned(_first_line(module_doc), name, cls, neighbours):
        lifecycle = _lifecycle(module_doc)
    ports = tuple([PortInfo(p, spec.key, "read", spec.description) for p, spec in cls.input_ports().items()]
                  + [PortInfo(p, spec.key, "write", spec.description) for p, spec in cls.output_ports().items()])
    return LeafInfo(name=name, module=cls.__module__, cls=cls.__qualname__, summary=cls.summary,
                    condition=bool(cls.condition), built=cls.built(), issue=cls.issue,
                    requires=tuple(cls.requires), description=own, ports=ports,
                    parameters=parameters(cls.Config), truth_table=table, lifecycle=lifecycle)


def parameters(model: type[BaseModel]) -> tuple[ParameterInfo, ...]:
    """The fields of a leaf's ``Config``: name, type (from its JSON Schema), default, description."""
    props = model.model_json_schema().get("properties", {})
    found = []
    for name, field in model.model_fields.items():
        required = field.is_required()
        default = None if required else _plain(field.get_default(call_default_factory=True))
        found.append(ParameterInfo(name, type_text(props.get(name, {})), default, required, field.description or ""))
    return tuple(found)


def _plain(value: Any) -> Any:
    """A default as JSON holds it (tuples as lists, models as mappings)."""
    if isinstance(value, BaseModel):
        return value.model_dump(mode="json")
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError):
        return repr(value)


def type_text(prop: dict[str, Any]) -> str:
    """A short type from a field's JSON Schema: ``float > 0, <= 45``, ``"==" | "!="``, ``list[str]``."""
    if "$ref" in prop:
        return prop["$ref"].rsplit("/", 1)[-1]
    if "enum" in prop:
        return " | ".join(json.dumps(v) for v in prop["enum"])
    if "const" in prop:
        return json.dumps(prop["const"])
    for key in ("anyOf", "oneOf"):
        if key in prop:
            return " | ".join(type_text(p) for p in prop[key])
    kind = prop.get("type")
    if kind == "array":
        if "prefixItems" in prop:
            text = "[" + ", ".join(type_text(p) for p in prop["prefixItems"]) + "]"
        else:
            text = f"list[{type_text(prop.get('items', {}))}]"
    else:
        text = _TYPES.get(kind, "any") if isinstance(kind, str) or kind is None else " | ".join(kind)
    limits = [f"{op} {prop[k]:g}" for k, op in _BOUNDS if k in prop]
    if "minItems" in prop:
        limits.append(f"at least {prop['minItems']}")
    if "minLength" in prop:
        limits.append(f"length >= {prop['minLength']}")
    return f"{text} {', '.join(limits)}" if limits else text


# ----------------------------------------------------------------------------- docstrings


def _table_spans(lines: list[str]) -> list[tuple[int, int]]:
    """(first, last) line of each RST simple table: its top, header and bottom borders."""
    spans = []
    i = 0
    while i < len(lines):
        if not _BORDER.match(lines[i]):
            i += 1
            continue
        borders = [j for j in range(i + 1, len(lines)) if _BORDER.match(lines[j])][:2]
        if len(borders) < 2:
            break
        spans.append((i, borders[1]))
        i = borders[1] + 1
    return spans


def rst_tables(doc: str) -> list[TruthTable]:
    """The RST simple tables of a docstring, each with its caption (the paragraph just before it)."""
    lines = doc.splitlines()
    tables = []
    for first, last in _table_spans(lines):
        end = first
        while end > 0 and not lines[end - 1].strip():
            end -= 1
        start = end
        while start > 0 and lines[start - 1].strip():
            start -= 1
        caption = " ".join(line.strip() for line in lines[start:end])
        tables.append(TruthTable(caption, "\n".join(lines[first:last + 1]), ""))
    return tables


def _own_table(doc: str) -> TruthTable | None:
    tables = rst_tables(doc)
    return TruthTable(tables[0].caption, tables[0].text, "class") if tables else None


def _names(text: str) -> set[str]:
    return set(_NAMED.findall(text))


def _first_line(doc: str) -> str:
    return doc.split("\n\n", 1)[0]


def _owned(text: str, name: str, cls: type, neighbours: dict[str, type]) -> bool:
    """Whether module text naming leaves (````Name````) names this one; text that names none of the module's
    leaves belongs to all of them."""
    named = _names(text)
    mine = {name, cls.__name__}
    ours = {n for other, c in neighbours.items() for n in (other, c.__name__)}
    return bool(named & mine) or not (named & ours)


def _module_table(doc: str, name: str, cls: type, neighbours: dict[str, type]) -> TruthTable | None:
    ours = {n for other, c in neighbours.items() for n in (other, c.__name__)}
    for table in rst_tables(doc):
        where = table.caption if _names(table.caption) & ours else _first_line(doc)
        if _owned(where, name, cls, neighbours):
            return TruthTable(table.caption, table.text, "module")
    return None


def _lifecycle(doc: str) -> str | None:
    """The paragraph that starts with ``Lifecycle`` (and the list after a bare ``Lifecycle:``), unless it is
    a truth table's caption."""
    blocks = doc.split("\n\n")
    for i, block in enumerate(blocks):
        if not block.startswith("Lifecycle") or (i + 1 < len(blocks) and _BORDER.match(blocks[i + 1].split("\n")[0])):
            continue
        taken = [block]
        if block.rstrip().endswith(":"):
            for following in blocks[i + 1:]:
                if not following.lstrip().startswith(("* ", "- ")):
                    break
                taken.append(following)
        return "\n\n".join(taken)
    return None


# ----------------------------------------------------------------------------- output


def _inline(text: str) -> str:
    """RST inline markup as Markdown: ````x```` -> ```x```, ``:mod:`.x``` -> ```x```."""
    return _ROLE.sub(r"`\1`", text).replace("``", "`")


def _markdown_doc(doc: str) -> str:
    """A docstring as Markdown: inline markup converted, its RST tables fenced as text."""
    lines = doc.splitlines()
    out: list[str] = []
    done = 0
    for first, last in _table_spans(lines):
        out += [_inline(line) for line in lines[done:first]] + ["```text", *lines[first:last + 1], "```"]
        done = last + 1
    out += [_inline(line) for line in lines[done:]]
    return "\n".join(out)


def _default(p: ParameterInfo) -> str:
    return "required" if p.required else json.dumps(p.default)


def _kind(leaf: LeafInfo) -> str:
    kind = "condition" if leaf.condition else "action"
    return kind if leaf.built else f"{kind}, not built yet (issue: {leaf.issue})"


def text_reference(ref: Reference) -> str:
    """Plain text, grouped by module (``earthcut leaves``)."""
    out: list[str] = []
    for module, leaves in ref.modules().items():
        out.append(module)
        for leaf in leaves:
            out.append(f"  {leaf.name}  ({_kind(leaf)}) -- {leaf.summary}")
            out.extend(f"    {line}" if line else "" for line in leaf.description.splitlines())
            if leaf.requires:
                out.append(f"    plugins: {', '.join(leaf.requires)}")
            if leaf.ports:
                out.append("    ports:")
                width = max(len(p.name) for p in leaf.ports)
                for p in leaf.ports:
                    out.append(f"      {p.name:<{width}}  {p.access:<5}  {p.key}  {p.description}")
            if leaf.parameters:
                out.append("    parameters:")
                width = max(len(p.name) for p in leaf.parameters)
                for p in leaf.parameters:
                    default = "required" if p.required else f"default {_default(p)}"
                    out.append(f"      {p.name:<{width}}  {p.type} ({default})  {p.description}".rstrip())
            if leaf.truth_table is not None and leaf.truth_table.source == "module":
                out.append(f"    {leaf.truth_table.caption} (module docstring)")
                out.extend(f"      {line}" for line in leaf.truth_table.text.splitlines())
            if leaf.lifecycle and leaf.lifecycle not in leaf.description:
                out.extend(f"    {line}" if line else "" for line in leaf.lifecycle.splitlines())
            out.append("")
    for name, why in ref.failed:
        out.append(f"{name}: failed to load: {why}")
    return "\n".join(out).rstrip() + "\n"


def json_reference(ref: Reference) -> str:
    """One JSON object: ``{"leaves": [...], "failed": [...]}`` (``earthcut leaves --json``)."""
    leaves = [{("class" if k == "cls" else k): v for k, v in asdict(leaf).items()}
              for group in ref.modules().values() for leaf in group]
    failed = [{"name": name, "error": why} for name, why in ref.failed]
    return json.dumps({"leaves": leaves, "failed": failed}, indent=2) + "\n"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_reference(ref: Reference) -> str:
    """docs/leaves.md (``earthcut leaves --markdown``)."""
    out = ["# The leaves of the task tree", "",
           "Generated by `earthcut leaves --markdown > docs/leaves.md` from the installed leaves (the "
           "`earthcut.behaviours` entry points); do not edit by hand — `tests/test_leaf_reference.py` checks that "
           "it is current. `earthcut leaves --json` gives the same as data. A tree names a leaf by its entry-point "
           "name (docs/missions.md, 'tree'); its parameters go beside `name` and `ports` in its mapping, and "
           "`ports` remaps a port to another blackboard key. Conditions are shown with a `?` in trees.", ""]
    modules = ref.modules()
    out.append("| leaf | kind | summary |")
    out.append("|---|---|---|")
    for leaves in modules.values():
        for leaf in leaves:
            out.append(f"| [`{leaf.name}`](#{leaf.name.lower()}) | {_kind(leaf)} | {_cell(leaf.summary)} |")
    out.append("")
    for module, leaves in modules.items():
        out += [f"## `{module}`", ""]
        intro = inspect.getdoc(sys.modules.get(module)) or ""
        if intro:  # once per module: its tables and lifecycle belong to the leaves below
            out += [_markdown_doc(intro), ""]
        for leaf in leaves:
            out += [f"### {leaf.name}", "", f"*{_kind(leaf)}* — {leaf.summary}", "", _markdown_doc(leaf.description), ""]
            if leaf.requires:
                out += ["Plugin slots: " + ", ".join(f"`{r}`" for r in leaf.requires) + ".", ""]
            if leaf.ports:
                out += ["| port | access | default key | description |", "|---|---|---|---|"]
                out += [f"| `{p.name}` | {p.access} | `{p.key}` | {_cell(p.description)} |" for p in leaf.ports]
                out.append("")
            else:
                out += ["No ports.", ""]
            if leaf.parameters:
                out += ["| parameter | type | default | description |", "|---|---|---|---|"]
                out += [f"| `{p.name}` | `{_cell(p.type)}` | `{_cell(_default(p))}` | {_cell(p.description)} |"
                        for p in leaf.parameters]
                out.append("")
            else:
                out += ["No parameters.", ""]
            table = leaf.truth_table
            if table is not None and table.source == "module":
                out += ["Truth table: in the module's description, above.", ""]
            if leaf.lifecycle and leaf.lifecycle not in leaf.description and leaf.lifecycle in intro:
                out += ["Lifecycle: the module's, above.", ""]
            elif leaf.lifecycle and leaf.lifecycle not in leaf.description:
                out += [_markdown_doc(leaf.lifecycle), ""]
    for name, why in ref.failed:
        out += [f"- `{name}`: failed to load: {_cell(why)}"]
    return "\n".join(out).rstrip() + "\n"
