"""`earthcut validate` quick (issue 17): what made it slow stays out, and what made it quick gives the same answers.

Timings are not asserted (the host is shared); these tests fail when the work the speed-up removed comes back
into a check of a file, or when a faster path answers differently from the one it stands in for: the workspace and
reach figures against the code they replace (to the bit).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from earthcut.model.machine import load_machine
from earthcut.model.reach import ReachTable
from earthcut.model.workspace import WorkspaceSampler, _angle_in

ROOT = Path(__file__).resolve().parents[1]
QUICK = ROOT / "missions" / "quick.yaml"

#: what the console script's import of the command line must not bring in: numpy (it reads OPENBLAS_NUM_THREADS
#: when imported, and main() sets that first), nor the libraries and modules behind the commands
NOT_BEFORE_MAIN = ("numpy", "pydantic", "yaml", "py_trees", "earthcut.executive.operator_station",
                   "earthcut.executive.operator_cli", "earthcut.model.machine", "earthcut.executive.mission")


def _run(code: str) -> dict:
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.rpartition("\nRESULT ")[2])


def test_importing_the_command_line_imports_no_numpy_so_one_blas_thread_takes_effect():
    found = _run("import json, sys\nimport earthcut.executive.cli\n"
                 "print('\\nRESULT ' + json.dumps(sorted(sys.modules)))")
    assert not [m for m in found if m.split(".")[0] in NOT_BEFORE_MAIN or m in NOT_BEFORE_MAIN]


def _validate_quick(before: str, result: str) -> dict:
    """``earthcut validate missions/quick.yaml`` in a fresh interpreter: ``before`` runs first, then main(), its
    stdout kept in ``out``; ``result`` (an expression over ``rc``, ``out`` and what ``before`` defined) comes
    back."""
    code = (f"import contextlib, io, json, sys\n{before}from earthcut.executive.cli import main\nout = io.StringIO()\n"
            f"with contextlib.redirect_stdout(out):\n    rc = main(['validate', sys.argv[1]])\n"
            f"print('\\nRESULT ' + json.dumps({result}))")
    done = subprocess.run([sys.executable, "-c", code, str(QUICK)], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.rpartition("\nRESULT ")[2])


def test_validate_reads_one_blas_thread_and_still_answers():
    """main() sets OPENBLAS_NUM_THREADS before numpy is first imported (when the parser is built)."""
    found = _validate_quick("import os\nos.environ.pop('OPENBLAS_NUM_THREADS', None)\n",
                            "{'rc': rc, 'out': out.getvalue(), 'blas': os.environ.get('OPENBLAS_NUM_THREADS')}")
    assert found["rc"] == 0 and ": ok: mission 'quick'" in found["out"] and found["blas"] == "1"


def test_validate_builds_its_models_without_reading_a_c_builtin_s_signature():
    """pydantic reads the signature of every validator and default factory when it builds a model; for a C builtin
    (``math.radians``, ``list``) Python tokenizes its text signature: 0.4 ms each, 7 ms more for the first (the
    tokenizer's patterns). The models validate builds name Python functions instead (``units.to_radians``)."""
    found = _validate_quick("import inspect\nseen = []\noriginal = inspect._signature_fromstr\n"
                            "def spy(cls, obj, *rest, **kw):\n"
                            "    seen.append(repr(obj))\n"
                            "    return original(cls, obj, *rest, **kw)\n"
                            "inspect._signature_fromstr = spy\n", "{'rc': rc, 'builtins': seen}")
    assert found == {"rc": 0, "builtins": []}


def test_the_start_up_bench_times_each_command_beside_the_libraries():
    from earthcut.bench.cli import COMMANDS, measure

    figures = measure(1)
    assert set(figures) == {f"cli.{name}_ms{p99}" for name in COMMANDS for p99 in ("", "_p99")} | {
        "cli.validate_over_libraries", "cli.tree_over_libraries", "cli.validate_over_check_libraries"}
    assert figures["cli.validate_ms"] > figures["cli.check_libraries_ms"] > figures["cli.python_ms"] > 0
    assert figures["cli.tree_ms"] > figures["cli.libraries_ms"] > figures["cli.python_ms"]


# ----------------------------------------------------------------------------- workspace and reach, to the bit


class _Reference:
    """WorkspaceSampler as it was written before issue 17 (every figure over the whole grid, ``%``)."""

    def __init__(self, kinematics, resolution: int = 400):
        lo, hi = kinematics.angle_min, kinematics.angle_max
        t1 = np.linspace(lo[0], hi[0], resolution)
        t2 = np.linspace(lo[1], hi[1], resolution)
        self.theta1, self.theta2 = (a.ravel() for a in np.meshgrid(t1, t2, indexing="ij"))
        l1, l2 = kinematics.link_lengths[:2]
        foot = kinematics.geometry.boom_foot
        phi2 = self.theta1 + self.theta2
        self.pin = np.stack([foot[0] + l1 * np.cos(self.theta1) + l2 * np.cos(phi2),
                             foot[1] + l1 * np.sin(self.theta1) + l2 * np.sin(phi2)], axis=-1)
        self.phi_lo, self.phi_hi = phi2 + lo[2], phi2 + hi[2]
        self.radius = kinematics.link_lengths[2]

    @staticmethod
    def angle_in(angle, lo, hi):
        return ((angle - lo) % (2 * np.pi)) <= (hi - lo)

    def reach_at_height(self, z):
        z = np.atleast_1d(np.asarray(z, dtype=float))
        r_near, r_far = np.full(z.shape, np.nan), np.full(z.shape, np.nan)
        for row, height in enumerate(z):
            s = (height - self.pin[:, 1]) / self.radius
            arcs = np.flatnonzero(np.abs(s) <= 1.0)
            if not arcs.size:
                continue
            phi_a = np.arcsin(s[arcs])
            x, lo, hi = self.pin[arcs, 0], self.phi_lo[arcs], self.phi_hi[arcs]
            r = np.concatenate([np.where(self.angle_in(phi, lo, hi), x + self.radius * np.cos(phi), np.nan)
                                for phi in (phi_a, np.pi - phi_a)])
            if not np.isnan(r).all():
                r_near[row], r_far[row] = np.nanmin(r), np.nanmax(r)
        return r_near, r_far

    def through(self, angle):
        return self.angle_in(np.full_like(self.phi_lo, angle), self.phi_lo, self.phi_hi)

    def lowest_tip(self):
        z = self.pin[:, 1] + self.radius * np.minimum(np.sin(self.phi_lo), np.sin(self.phi_hi))
        return float(np.where(self.through(-np.pi / 2), self.pin[:, 1] - self.radius, z).min())

    def highest_tip(self):
        z = self.pin[:, 1] + self.radius * np.maximum(np.sin(self.phi_lo), np.sin(self.phi_hi))
        return float(np.where(self.through(np.pi / 2), self.pin[:, 1] + self.radius, z).max())

    def dumping_height(self):
        return float(np.where(self.through(-np.pi / 2), self.pin[:, 1] - self.radius, -np.inf).max())


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def machine():
    return load_machine()


@pytest.mark.parametrize("resolution", [400, 200, 37])
def test_the_workspace_figures_are_those_of_the_code_they_replace_to_the_bit(machine, resolution):
    new, old = WorkspaceSampler(machine.kinematics, resolution), _Reference(machine.kinematics, resolution)
    z = np.concatenate([np.linspace(-12.0, 14.0, 131), [0.0, np.nan, 1e3]])
    for a, b in zip(new.reach_at_height(z), old.reach_at_height(z)):
        assert _same(a, b)
    for figure in ("lowest_tip", "highest_tip", "dumping_height"):
        assert _same(getattr(new, figure)(), getattr(old, figure)()), figure
    assert _same(new.pin, old.pin) and _same(new.theta1, old.theta1) and _same(new.theta2, old.theta2)


def test_the_reach_annulus_alone_is_the_one_read_off_the_workspace(machine):
    alone = load_machine()
    assert "workspace" not in alone.__dict__
    assert alone.reach_annulus() == machine.reach_annulus() == (
        max(machine.workspace.min_reach_ground,
            0.5 * float(np.hypot(machine.spec.undercarriage.length, machine.spec.undercarriage.width))),
        machine.workspace.max_reach_ground)
    figures = _Reference(machine.kinematics).reach_at_height(0.0)
    assert (machine.workspace.min_reach_ground, machine.workspace.max_reach_ground) == (figures[0][0], figures[1][0])


def test_angle_in_is_the_modulo_to_the_bit():
    rng = np.random.default_rng(17)
    turn = 2 * np.pi
    lo = np.concatenate([rng.uniform(-20, 20, 5000), [0.0, -0.0, turn, -turn, np.pi, -np.pi, 1e300, np.nan, np.inf]])
    width = rng.uniform(0, turn, lo.size)
    with np.errstate(invalid="ignore"):  # the infinite and NaN ones: both warn (in fmod, in remainder)
        for angle in (-np.pi / 2, np.pi / 2, 0.0, -0.0, turn, 3.3, np.nan):
            assert np.array_equal(_angle_in(angle, lo, lo + width), _Reference.angle_in(angle, lo, lo + width))
    exact = lo[:20] + np.arange(20) * turn  # angles a whole number of turns from lo: the remainder is 0 or -0
    assert np.array_equal(_angle_in(exact, lo[:20], lo[:20]), _Reference.angle_in(exact, lo[:20], lo[:20]))


def test_the_reach_table_fills_the_rows_np_unique_named(machine):
    table = ReachTable(WorkspaceSampler(machine.kinematics, 200), inner=3.0)
    reference = ReachTable(WorkspaceSampler(machine.kinematics, 200), inner=3.0)
    rng = np.random.default_rng(3)
    for z in (rng.uniform(-8, 10, (40, 2)), np.array([np.nan, np.inf, -np.inf, 0.0, 50.0]), np.zeros(0)):
        asked = table.limits(z)
        position = np.clip((np.where(np.isfinite(z), z, reference.z[0]) - reference.z[0]) / reference.spacing,
                           0.0, len(reference.z) - 1.0)
        below = np.floor(position).astype(np.intp)
        rows = np.concatenate([below.ravel(), np.minimum(below + 1, len(reference.z) - 1).ravel()])
        todo = np.unique(rows[~reference.filled[rows]])
        if todo.size:
            near, far = reference.sampler.reach_at_height(reference.z[todo])
            reference.near[todo], reference.far[todo] = np.maximum(near, reference.inner), far
            reference.filled[todo] = True
        assert _same(table.filled, reference.filled) and _same(table.near, reference.near)
        assert _same(table.far, reference.far)
        assert all(_same(a, b) for a, b in zip(asked, reference.limits(z)))


# ----------------------------------------------------------------------------- the registry


def test_each_entry_names_its_distribution_as_the_entry_point_does():
    """The registry reads each distribution's name once (its METADATA file), and names the one each entry point
    says."""
    from importlib import metadata

    from earthcut.executive.registry import GROUPS, Registry

    registry = Registry()
    installed = metadata.entry_points()
    for family, group in GROUPS.items():
        for point in installed.select(group=group):
            entry = registry.entry(family, point.name)
            if entry.source == point.value:
                assert entry.distribution == (point.dist.name if point.dist else None)
