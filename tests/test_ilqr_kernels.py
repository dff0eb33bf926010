"""The ``ilqr_al`` solver's small numerical kernels, each against a plain independent computation.

* holding controls at a step of the backward pass (:func:`backward._hold`: one or two held in
  closed form on floats and rank-one updates, three by ``dposv``): against the reduced LQ step
  solved with ``numpy.linalg.solve`` and the value of that policy, on random positive definite
  control blocks, near-singular ones included, and the fallback cases (a free control leaves, the
  model rises, all four leave);
* the velocities of the controls (one filter over all steps) and the states they roll out to,
  against the step-by-step recurrences, one trajectory and a batch;
* the backward pass's stage blocks, written in place into a buffer reused pass after pass,
  against the stage matrices built plainly (:meth:`BoxDdp.stages`), and the one dynamics matrix
  the pass shares between steps of equal length.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import lapack

from earthcut.plugins.mpc import scenarios
from earthcut.plugins.mpc.ilqr import backward
from earthcut.plugins.mpc.ilqr.inputs import ValveInputs
from earthcut.plugins.mpc.ilqr.solver import AlIlqr
from earthcut.plugins.mpc.ilqr_al import IlqrAlMpc


def _step(rng, condition: float, held: list[int], w: np.ndarray):
    """A random step of the backward pass: control block ``Q`` (4 x 4, condition about ``condition``),
    ``M_ux`` (4 x 9) whose Newton step takes exactly the controls ``held`` out of the box around ``w``,
    an unclamped value ``V`` and ``sol = [g, P]`` as the pass's ``dposv`` gives it."""
    basis, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    quu = basis @ np.diag(np.geomspace(1.0, 1.0 / condition, 4)) @ basis.T
    quu = 0.5 * (quu + quu.T)
    steps = np.where(np.isin(np.arange(4), held), w + rng.choice([-1.0, 1.0], 4) * rng.uniform(1.05, 1.6, 4),
                     w + rng.uniform(-0.95, 0.95, 4))
    rhs = rng.normal(size=(4, 9))
    rhs[:, 8] = quu @ steps  # the Newton step's feed-forward g_8 = Q^-1 q is `steps`
    rights = np.asfortranarray(np.hstack([rhs, np.eye(4)]))
    _, sol, info = lapack.dposv(np.asfortranarray(quu), rights)
    assert info == 0
    a = rng.normal(size=(9, 9))
    value = np.asfortranarray(a + a.T)
    return quu, np.asfortranarray(rhs), sol, value


def _reference(quu, rhs, value, w, held):
    """The held step solved directly: held rows ``[0, -d]``, the free ones from their own block, and
    the value of that policy ``M_xx - M_xu x - x' M_ux + x' Q x`` (``M_xx = V + M_xu g``)."""
    g = np.linalg.solve(quu, rhs)
    steps = g[:, 8]
    moves = np.where(steps > 0.0, -1.0 - w, 1.0 - w)
    x = np.zeros((4, 9))
    x[held, 8] = -moves[held]
    free = [i for i in range(4) if i not in held]
    x[free] = np.linalg.solve(quu[np.ix_(free, free)], rhs[free] - quu[np.ix_(free, held)] @ x[held])
    mxx = value + rhs.T @ g
    v = mxx - rhs.T @ x - x.T @ rhs + x.T @ quu @ x
    d = -x[:, 8]
    model = 0.5 * d @ quu @ d + rhs[:, 8] @ d  # the model along the feed-forward step d, 1/2 d'Qd + q'd
    inside = bool(np.all((w - x[:, 8] >= -1.0) & (w - x[:, 8] <= 1.0)))
    return x, v, model, inside


@pytest.mark.parametrize("count", [1, 2, 3])
@pytest.mark.parametrize("condition", [1e1, 1e4, 1e8])
def test_holding_controls_is_the_reduced_step_and_its_value(count, condition):
    rng = np.random.default_rng(int(count * 1000 + np.log10(condition)))
    taken = refused = 0
    for _ in range(200):
        held = sorted(rng.choice(4, count, replace=False).tolist())
        w = rng.uniform(-1.0, 1.0, 4)
        quu, rhs, sol, value = _step(rng, condition, held, w)
        x_ref, v_ref, model, inside = _reference(quu, rhs, value, w, held)
        before, newton = value.copy(), sol.copy()
        pattern = backward._hold(sol, rhs, value, sol[:, 8].tolist(), (w - 1.0).tolist(), (w + 1.0).tolist())
        if pattern < 0:  # refused: the free ones leave the box or the model rises; nothing changed
            refused += 1
            assert np.array_equal(value, before) and np.array_equal(sol, newton)
            assert not inside or model >= -1e-9 * max(1.0, abs(model)) * condition
            continue
        taken += 1
        assert pattern == sum(1 << i for i in held)
        assert inside and model < 1e-9 * condition
        scale = max(1.0, np.abs(x_ref).max()) * condition * 1e-11
        assert np.abs(sol[:, :9] - x_ref).max() <= scale
        assert np.array_equal(sol[held, :8], np.zeros((count, 8)))  # held rows: no feedback
        assert np.array_equal(sol[:, 9:], newton[:, 9:])
        assert np.abs(value - v_ref).max() <= max(1.0, np.abs(v_ref).max()) * condition * 1e-11
    assert taken > 40 and refused > 5  # both paths exercised


def test_all_four_leaving_is_left_to_the_box_qp():
    rng = np.random.default_rng(9)
    w = rng.uniform(-1.0, 1.0, 4)
    quu, rhs, sol, value = _step(rng, 10.0, [0, 1, 2, 3], w)
    assert backward._hold(sol, rhs, value, sol[:, 8].tolist(), (w - 1.0).tolist(), (w + 1.0).tolist()) == -1


def test_velocities_and_states_are_the_recurrences(machine):
    plugin = IlqrAlMpc(machine)
    reference, load = scenarios.dig_cycle(1), scenarios.digging_load(1)
    assert plugin.step(0.3, reference.q[0], load(0.3), reference, 0.3, q_rate=np.array([0.1, 0.05, -0.05, 0.1])).ok
    problem = plugin.last_problem
    inputs = ValveInputs(problem)
    rng = np.random.default_rng(3)
    for w in (rng.uniform(-1.0, 1.0, (problem.steps, 4)), rng.uniform(-1.0, 1.0, (3, problem.steps, 4))):
        u = inputs.velocities(w)
        q = AlIlqr._states(problem, u)
        flat_w, flat_u, flat_q = w.reshape(-1, problem.steps, 4), u.reshape(-1, problem.steps, 4), q.reshape(
            -1, problem.steps + 1, 4)
        for wi, ui, qi in zip(flat_w, flat_u, flat_q):
            v, x = problem.v0.copy(), problem.q0.copy()
            assert np.array_equal(qi[0], x)
            for k in range(problem.steps):
                new = inputs.gain[k] * v + inputs.scale[k] * wi[k]
                x = x + problem.lead[k] * new + (problem.step_lengths[k] - problem.lead[k]) * v
                v = new
                assert np.abs(ui[k] - v).max() <= 1e-12 * (1.0 + np.abs(v).max())
                assert np.abs(qi[k + 1] - x).max() <= 1e-12 * (1.0 + np.abs(x).max())
        assert np.abs(inputs.controls(u) - w).max() < 1e-9


def _dig_cycle_quadratic(machine):
    """The LQ model of a dig-cycle tick at a cold start (many controls at their bounds): the DDP, its quadratic
    terms and the point they are taken at (from the plugin tests' set-up)."""
    from test_mpc_ilqr_al import _dig_cycle_lq

    _, _, terms, _, ddp, lam, mu, x = _dig_cycle_lq(machine)
    return ddp, terms.quadratic(x, lam, mu), x


@pytest.mark.parametrize("damping", [0.0, 10.0])
def test_the_backward_pass_stage_blocks_are_the_stage_matrices(machine, damping):
    """What the pass's buffer holds before its loop (written in place, block by block) is the stage
    matrix of ``BoxDdp.stages`` in the extended columns: ``[L_xx, 0, L_xu]``, ``[L_ux, I, L_uu]``."""
    ddp, quad, _ = _dig_cycle_quadratic(machine)
    for _ in range(2):  # the buffer is reused: a second pass must see no trace of the first
        rows, terminal = ddp._blocks(quad, damping)
        stage, expected_terminal = ddp.stages(quad)
        eye = 9 + np.arange(4)
        stage[:, eye, eye] *= 1.0 + damping
        scale = np.abs(stage).max()
        assert np.abs(rows[:, :, :9] - stage[:, :, :9]).max() <= 1e-14 * scale
        assert np.abs(rows[:, :, 13:] - stage[:, :, 9:]).max() <= 1e-14 * scale
        assert np.array_equal(rows[:, 9:, 9:13], np.broadcast_to(np.eye(4), (len(rows), 4, 4)))
        assert not rows[:, :9, 9:13].any()
        assert np.array_equal(terminal, expected_terminal)
        assert all(np.shares_memory(view, ddp._rows) for views in ddp._views for view in views[:3])
        ddp._rows[:] = np.nan  # as a pass leaves it: overwritten by its products


def test_the_passes_share_one_dynamics_matrix_only_where_the_steps_agree(machine):
    ddp, quad, x = _dig_cycle_quadratic(machine)
    assert all(m is ddp._dyn_list[1] for m in ddp._dyn_list[2:])  # the grid's steps: equal to rounding
    n = ddp.steps
    lead, trail = np.full(n, 0.02), np.full(n, 0.02)
    lead[7] = 0.025  # a step of another length: no sharing, and the pass uses each step's own matrix
    gain, scale = np.full((n, 4), 0.6), np.full((n, 4), 0.1)
    uneven = backward.BoxDdp(lead, trail, gain, scale)
    assert uneven._dyn_list[7] is not uneven._dyn_list[1]
    assert np.array_equal(uneven._dyn_list[7], uneven._dyn[7])
