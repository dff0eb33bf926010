"""Located YAML loading: positions of keys and values survive parsing and validation."""

from __future__ import annotations

from typing import Literal

import pytest
from pydantic import BaseModel, ConfigDict, Field

from earthcut.model.yamlfile import ConfigError, format_path, parse_yaml, validate


class Inner(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["a"]
    size: float = Field(gt=0)


class Other(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["b"]
    colour: str


class Outer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    items: list[Inner | Other] = Field(default_factory=list)
    table: dict[str, Inner] = Field(default_factory=dict)


def test_positions_of_keys_and_values():
    located = parse_yaml("name: x\nitems:\n  - kind: a\n    size: 2\n", "f.yaml")
    assert located.data == {"name": "x", "items": [{"kind": "a", "size": 2}]}
    assert located.key_marks[("items", 0, "size")] == (4, 5)
    assert located.value_marks[("items", 0, "size")] == (4, 11)
    assert located.value_marks[("items", 0)] == (3, 5)


def test_anchors_and_merge_keys_are_expanded():
    text = "base: &b {kind: a, size: 1}\nitems:\n  - <<: *b\n    size: 3\n"
    data = parse_yaml(text).data
    assert data["items"][0] == {"kind": "a", "size": 3}


def test_error_inside_a_list_of_unions_points_at_the_value():
    located = parse_yaml("name: x\nitems:\n  - kind: a\n    size: -1\n", "f.yaml")
    with pytest.raises(ConfigError) as info:
        validate(Outer, located)
    (message,) = info.value.messages
    assert str(message) == "f.yaml:4:11: items[0].size: Input should be greater than 0 (got -1)"


def test_unknown_key_in_a_dict_value_gets_the_models_fields():
    located = parse_yaml("name: x\ntable:\n  one: {kind: a, sise: 1}\n", "f.yaml")
    with pytest.raises(ConfigError) as info:
        validate(Outer, located)
    (message,) = info.value.messages
    assert message.path == ("table", "one", "sise")
    assert "did you mean 'size'?" in message.message
    assert (message.line, message.column) == (3, 18)


def test_unknown_key_without_a_close_match_lists_the_allowed_ones():
    located = parse_yaml("name: x\nitems:\n  - {kind: b, colour: red, zzz: 1}\n", "f.yaml")
    with pytest.raises(ConfigError) as info:
        validate(Outer, located)
    (message,) = info.value.messages
    assert "allowed here: colour, kind" in message.message


def test_non_mapping_top_level_and_syntax_errors():
    with pytest.raises(ConfigError) as info:
        validate(Outer, parse_yaml("- 1\n- 2\n", "f.yaml"))
    assert info.value.messages[0].line == 1
    with pytest.raises(ConfigError) as info:
        parse_yaml("name: x\n  bad: indent\n", "f.yaml")
    assert info.value.messages[0].line == 2
    assert "YAML syntax error" in info.value.messages[0].message


def test_format_path():
    assert format_path(("plugins", "mapping", 0, "cell")) == "plugins.mapping[0].cell"
    assert format_path(()) == ""


def test_locate_falls_back_to_the_nearest_enclosing_place():
    located = parse_yaml("a:\n  b: 1\n", "f.yaml")
    message = located.locate(("a", "b", "c", 3), message="m")
    assert (message.line, message.column) == (2, 6)
    sub = located.sub(("a",))
    assert sub.data == {"b": 1} and sub.value_marks[("b",)] == (2, 6)


# ----------------------------------------------------------------------------- libyaml and the pure-Python parser

from pathlib import Path  # noqa: E402

import yaml  # noqa: E402

from earthcut.model import yamlfile  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(ROOT.glob("missions/**/*.yaml"))  # missions, machines, calibrations, benchmarks
LOADERS = [yamlfile._PurePythonLoader, *([yamlfile._LibyamlLoader] if yaml.__with_libyaml__ else [])]


@pytest.fixture(params=LOADERS, ids=lambda cls: cls.__name__)
def loader(request, monkeypatch):
    """parse_yaml on each parser: libyaml's where PyYAML has it (the default), PyYAML's own otherwise."""
    monkeypatch.setattr(yamlfile, "_BoundedLoader", request.param)
    return request.param


@pytest.mark.skipif(not yaml.__with_libyaml__, reason="PyYAML built without libyaml")
def test_libyaml_reads_the_files():
    assert yamlfile._BoundedLoader is yamlfile._LibyamlLoader


def test_every_shipped_file_reads_the_same_on_both_parsers(monkeypatch):
    assert len(SHIPPED) > 20
    for path in SHIPPED:
        answers = []
        for cls in LOADERS:
            monkeypatch.setattr(yamlfile, "_BoundedLoader", cls)
            located = yamlfile.read_yaml(path)
            answers.append((located.data, dict(located.key_marks), dict(located.value_marks)))
        assert all(answer == answers[0] for answer in answers), path


def test_a_character_yaml_refuses_is_located_in_characters_after_accented_ones(loader):
    with pytest.raises(ConfigError) as caught:
        parse_yaml("name: quick\nsite: ééé\x0c 7\n", "f.yaml")
    [message] = caught.value.messages
    assert (message.line, message.column) == (2, 10) and "U+000C" in message.message


@pytest.mark.parametrize("text, fragment", [
    ("name: " + "[" * 5000 + "]" * 5000 + "\n", "nested more than 100 deep"),
    ("a: &a [x, *a]\n", "recursive structure"),
    ("a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, "
        f"*a{i - 1}, *a{i - 1}]\n" for i in range(1, 9)), "billion laughs"),
], ids=["brackets", "recursive", "laughs"])
def test_both_parsers_refuse_what_would_hang_or_overflow(loader, text, fragment):
    with pytest.raises(ConfigError) as caught:
        parse_yaml(text, "f.yaml")
    assert any(fragment in m.message and m.message.startswith("refused: ") for m in caught.value.messages)
