"""Command-line arguments are checked like mission fields: a wrong one is exit 2 with what was expected."""

from __future__ import annotations

import pytest

from earthcut.executive.cli import main


@pytest.mark.parametrize("argv, says", [
    (["sim-demo", "--out", "x", "--duration", "-5"], "--duration: must be in (0, 3600] s, got -5"),
    (["sim-demo", "--out", "x", "--duration", "nan"], "--duration: must be in (0, 3600] s"),
    (["sim-demo", "--out", "x", "--seed", "-1"], "--seed: must be at least 0"),
    (["run", "missions/quick.yaml", "--seed", "-1"], "--seed: must be at least 0, got -1"),
    (["run", "missions/quick.yaml", "--seed", "two"], "expected a whole number, got 'two'"),
    (["run", "missions/quick.yaml", "--time-scale", "inf"], "--time-scale: must be a finite number"),
    (["replay", "runs/x", "--at", "nan"], "--at: must be a finite number"),
    (["replay", "runs/x", "--depth", "-2"], "--depth: must be at least 0"),
    (["emulate", "missions/quick.yaml", "--port", "-1"], "--port: must be at least 0"),
    (["emulate", "missions/quick.yaml", "--duration", "inf"], "--duration: must be a finite number"),
    (["sweep", "missions/sweeps/soils.yaml", "--workers", "0"], "--workers: must be at least 1"),
])
def test_a_wrong_argument_is_refused_with_what_was_expected(argv, says, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
