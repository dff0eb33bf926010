"""Machine files: the default loads, and mistakes come back located at their line."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from earthcut.model.machine import default_machine_path, load_machine
from earthcut.model.yamlfile import ConfigError

DEFAULT_TEXT = default_machine_path().read_text()


def load_variant(tmp_path: Path, old: str, new: str) -> ConfigError:
    assert old in DEFAULT_TEXT, old
    path = tmp_path / "machine.yaml"
    path.write_text(DEFAULT_TEXT.replace(old, new, 1))
    with pytest.raises(ConfigError) as info:
        load_machine(path)
    return info.value


def line_of(text: str, needle: str) -> int:
    return text[: text.index(needle)].count("\n") + 1


def test_default_machine_loads(machine):
    assert machine.name.startswith("HX300")
    assert machine.mass == pytest.approx(29540, rel=0.02)  # operating weight from the manual
    assert machine.width == pytest.approx(3.20)


def test_unknown_key_is_located_with_a_suggestion(tmp_path):
    error = load_variant(tmp_path, "  track_gauge: 2.60", "  track_guage: 2.60")
    assert len(error.messages) == 1  # not also "track_gauge: required field is missing"
    message = str(error.messages[0])
    expected_line = line_of(DEFAULT_TEXT, "  track_gauge: 2.60")
    assert re.match(rf".*machine\.yaml:{expected_line}:3: undercarriage\.track_guage: unknown field", message)
    assert "did you mean 'track_gauge'?" in message


def test_wrong_type_is_located_at_the_value(tmp_path):
    error = load_variant(tmp_path, "  pump_flow_lpm: 250", "  pump_flow_lpm: lots")
    (message,) = error.messages
    assert message.path == ("hydraulics", "pump_flow_lpm")
    assert message.line == line_of(DEFAULT_TEXT, "  pump_flow_lpm: 250")
    assert message.column == len("  pump_flow_lpm: ") + 1
    assert "valid number" in message.message and "'lots'" in message.message


def test_out_of_range_angle_quotes_degrees(tmp_path):
    error = load_variant(tmp_path, "  spill_angle: 30", "  spill_angle: 120")
    (message,) = error.messages
    assert message.path == ("bucket", "spill_angle")
    assert "less than or equal to 90" in message.message


def test_inline_flow_mapping_errors_point_into_the_mapping(tmp_path):
    old = "bore_mm: 165, rod_mm: 115"
    error = load_variant(tmp_path, old, "bore_mm: 165, rod_mm: 175")
    (message,) = error.messages
    assert message.path == ("cylinders", "stick")
    assert "rod diameter 175.0 mm must be smaller than the bore" in message.message
    assert message.line == line_of(DEFAULT_TEXT, old)


def test_cylinder_that_cannot_close_its_triangle(tmp_path):
    error = load_variant(tmp_path, "stroke: 1.40, retracted_length: 2.45", "stroke: 1.40, retracted_length: 3.20")
    (message,) = error.messages
    assert message.path == ("cylinders", "boom", "retracted_length")
    assert "does not fit its pin triangle" in message.message


def test_bucket_linkage_that_locks_up(tmp_path):
    error = load_variant(tmp_path, "stroke: 1.15, retracted_length: 1.79", "stroke: 1.50, retracted_length: 1.79")
    assert error.messages[0].path[:2] == ("cylinders", "bucket")
    assert "bucket linkage" in error.messages[0].message


def test_missing_section_and_duplicate_key(tmp_path):
    text = DEFAULT_TEXT.replace("link_masses:\n  boom: 3500\n", "link_masses:\n  boom: 3500\n  boom: 3600\n")
    path = tmp_path / "dup.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_machine(path)
    assert "duplicate key 'boom'" in str(info.value)
    start = DEFAULT_TEXT.index("swing:\n")
    end = DEFAULT_TEXT.index("hydraulics:\n")
    path.write_text(DEFAULT_TEXT[:start] + DEFAULT_TEXT[end:])
    with pytest.raises(ConfigError) as info:
        load_machine(path)
    assert [m.path for m in info.value.messages] == [("swing",)]
    assert "required field is missing" in info.value.messages[0].message


def test_yaml_syntax_error_and_missing_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nundercarriage: [1, 2\n")
    with pytest.raises(ConfigError) as info:
        load_machine(path)
    assert "YAML syntax error" in str(info.value)
    assert f"{path}:" in str(info.value)
    with pytest.raises(ConfigError, match="file not found"):
        load_machine(tmp_path / "nowhere.yaml")


def test_degrees_become_radians(machine):
    import math

    assert machine.spec.bucket.spill_angle == pytest.approx(math.radians(30))
    assert machine.spec.sensors.cabin_lidar.rpy[1] == pytest.approx(math.radians(15))


def test_angles_left_at_their_default_are_radians_too(machine):
    """pydantic does not validate defaults unless asked: an omitted angle must not stay in degrees."""
    import math

    assert machine.spec.sensors.imus["cabin"].noise == pytest.approx(math.radians(0.1))  # not given in hx300.yaml
    encoder = machine.spec.sensors.swing_encoder
    assert (encoder.resolution, encoder.nonlinearity, encoder.noise) == pytest.approx(
        (math.radians(0.088), math.radians(0.25), math.radians(0.02)))
    low, high = machine.spec.sensors.cabin_lidar.vertical_fov
    assert (low, high) == pytest.approx((math.radians(-22.5), math.radians(22.5)))
