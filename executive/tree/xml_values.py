"""Attribute text of the XML tree format: parameters as YAML flow scalars, ports as ``{key}``.

An XML attribute is text; a parameter of the YAML tree format is a number, a flag, a
string or a list. Parameters are written as YAML flow values (``0.2``, ``true``,
``[0.1, 1.0e-05]``, ``'true'`` for the string) and read back with YAML, so that both
formats carry the same values. A blackboard key is written in braces, as in
BehaviorTree.CPP: ``target="{/mission/base_location}"``.
"""

from __future__ import annotations

import re
from typing import Any

import yaml
from py_trees.parsers.behaviour_tree_xml import get_key_name, is_key

_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def value_text(value: Any) -> str:
    """``value`` as attribute text that :func:`text_value` reads back to the same value."""
    text = yaml.safe_dump([value], default_flow_style=True, width=1 << 30, allow_unicode=True).strip()
    return text[1:-1]  # drop the list brackets around the one value


def text_value(text: str) -> Any:
    """The parameter an attribute's text stands for (the text itself where YAML reads it otherwise)."""
    stripped = text.strip()
    if not stripped:
        return text
    if _NUMBER.match(stripped):  # 1e-05, which YAML 1.1 reads as a string
        return int(stripped) if re.fullmatch(r"[-+]?\d+", stripped) else float(stripped)
    try:
        value = yaml.safe_load(stripped)
    except yaml.YAMLError:
        return text
    if isinstance(value, dict) and not stripped.startswith("{"):  # "note: text" is a string
        return text
    if isinstance(value, list) and not stripped.startswith("["):
        return text
    return text if value is None and stripped not in ("null", "~") else value


def flow_value(name: str, text: str) -> Any:
    """A composite's or decorator's attribute (not a key): as YAML reads it, and Parallel's ``selected`` also as
    child names separated by ``;`` (``selected="Task"``, ``selected="A;B"``)."""
    if name == "selected" and not text.strip().startswith("["):
        return [part.strip() for part in text.split(";") if part.strip()]
    return text_value(text)


def key_text(key: str) -> str:
    """A blackboard key as a port attribute: ``{/mission/base_location}``."""
    return "{" + key + "}"


def is_key_text(text: str) -> bool:
    """Whether an attribute's text names a blackboard key (``{...}``); ValueError if its braces are malformed."""
    return bool(is_key(text.strip()))


def key_of(text: str) -> str:
    """The name inside the braces of a key attribute."""
    return get_key_name(text.strip())
