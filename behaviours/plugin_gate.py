"""The one gate leaves call plugins through: a plugin's exception or garbage answer becomes a fault.

Leaves call plugins through :func:`guarded` (:meth:`~.leaf.Leaf.call_plugin`): an
exception from the plugin, or an answer that is garbage where its type lets that be seen
(non-finite arrays, wrong shapes in an MPC command or a cycle plan, a coverage outside
[0, 1]), becomes a :class:`PluginFault` naming the plugin's family and name, the method and
the message, with ``PLUGIN_RAISED`` or ``PLUGIN_GARBAGE``. Each leaf turns it into its own
FAILURE (valves neutral where it moves the arm, the fault's text in its record); one a leaf
lets through is caught by :meth:`Leaf.tick`, so it still ends as FAILURE with the fault as
the feedback — never as a traceback out of the tree. Every fault is also a stopping fault
of the mission (recorded in the mission log, read by the runner after each tick): a plugin
that raised once is not trusted again, and retrying it only repeats the failure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from earthcut.plugins.planning.results import PHASES, CyclePlan, Outcome

from .errors import TaskError


class PluginFault(Exception):
    """A plugin call that raised or answered with garbage, as the leaf that made it reports it."""

    def __init__(self, code: TaskError, family: str, plugin: str, method: str, message: str) -> None:
        self.code, self.family, self.plugin, self.method, self.message = code, family, plugin, method, message
        super().__init__(self.text)

    @property
    def text(self) -> str:
        """The sentence for the operator: ``planning plugin 'dfs_astar' raised IndexError in plan_cycle(): ...``."""
        return f"{self.family} plugin {self.plugin!r} {self.message}"

    def feedback(self) -> str:
        """The leaf's feedback message: the code's tag and the text."""
        return f"{self.code.tag()} {self.text}"


def plugin_name(plugin: Any) -> str:
    """A plugin's entry-point name (its class name when it has none, as test doubles may)."""
    return str(getattr(plugin, "name", "") or type(plugin).__name__)


def guarded(plugin: Any, family: str, method: str, passthrough: tuple[type[BaseException], ...] = (),
            on_fault: Callable[[PluginFault], None] | None = None) -> Callable[..., Any]:
    """``plugin.method`` wrapped so that what goes wrong in it becomes a :class:`PluginFault`.

    An exception (any but ``passthrough``, which the caller handles itself, e.g. a
    ``NotImplementedError`` that means "not supported") is ``PLUGIN_RAISED``; an answer that
    :data:`RESULT_CHECKS` finds garbage is ``PLUGIN_GARBAGE``. Safe to call from a worker
    thread: the fault then surfaces where the job's result is taken up. ``on_fault`` hears of
    each fault before it is raised (:meth:`~.leaf.Leaf.guarded` records it for the runner).
    """
    name = plugin_name(plugin)

    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            result = getattr(plugin, method)(*args, **kwargs)
        except passthrough:
            raise
        except Exception as error:  # noqa: BLE001 - a plugin's failure is reported, never a traceback
            fault = PluginFault(TaskError.PLUGIN_RAISED, family, name, method,
                                f"raised {type(error).__name__} in {method}(): {error}")
            if on_fault is not None:
                on_fault(fault)
            raise fault from error
        check = RESULT_CHECKS.get((family, method))
        if check is not None:
            try:
                problem = check(result)
            except Exception as error:  # noqa: BLE001 - an answer that cannot even be read is garbage too
                problem = f"an unreadable {type(result).__name__} ({type(error).__name__}: {error})"
            if problem is not None:
                fault = PluginFault(TaskError.PLUGIN_GARBAGE, family, name, method,
                                    f"returned garbage from {method}(): {problem}")
                if on_fault is not None:
                    on_fault(fault)
                raise fault
        return result

    return call


# ---------------------------------------------------------------------- garbage checks of plugin answers


def _array_problem(what: str, value: Any, shape: tuple[int, ...] | None = None, allow_nan: bool = False,
                   allow_inf: bool = False) -> str | None:
    """Why ``value`` is not a float array of ``shape`` (None: any) with only finite values (or the allowed ones)."""
    array = np.asarray(value, dtype=float)
    if shape is not None and array.shape != shape:
        return f"{what}: shape {array.shape}, not {shape}"
    bad = np.zeros(array.shape, dtype=bool)
    if not allow_nan:
        bad |= np.isnan(array)
    if not allow_inf:
        bad |= np.isinf(array)
    if bad.any():
        return f"{what}: {int(bad.sum())} non-finite value(s) of {array.size} ({array.ravel()[bad.ravel()][0]})"
    return None


def _number_problem(what: str, value: Any, low: float = -math.inf, high: float = math.inf) -> str | None:
    number = float(value)
    if not math.isfinite(number) or not low <= number <= high:
        bounds = f" in [{low:g}, {high:g}]" if math.isfinite(low) or math.isfinite(high) else ""
        return f"{what} {value!r} is not a finite number{bounds}"
    return None


def _first(*problems: str | None) -> str | None:
    return next((p for p in problems if p is not None), None)


def check_mpc_result(result: Any) -> str | None:
    """An MPC tick's answer: a usable result carries a finite (4,) command, a positive hold and a finite start."""
    missing = [a for a in ("ok", "command", "hold", "trajectory") if not hasattr(result, a)]
    if missing:
        return f"a {type(result).__name__} without {', '.join(missing)}, not an MPC result"
    if not result.ok:
        return None  # a safe stop: the leaf sends neutral, whatever came with it
    return _first(_array_problem("the command", result.command, (4,)),
                  _number_problem("the hold time", result.hold, 1e-6),
                  _number_problem("the local trajectory's start time", np.asarray(result.trajectory.times)[0]))


def check_cycle_plan(plan: Any) -> str | None:
    """A cycle plan: a known outcome, and when OK five phases of finite (K,) times and (K, 4) knots."""
    if not isinstance(plan, CyclePlan):
        return f"a {type(plan).__name__}, not a CyclePlan"
    try:
        Outcome(plan.outcome)
    except ValueError:
        return f"unknown outcome {plan.outcome!r}"
    if not plan.ok:
        return None
    if len(plan.phases) != len(PHASES):
        return f"{len(plan.phases)} phase trajectories, not {len(PHASES)}"
    for name, phase in zip(PHASES, plan.phases):
        t = np.asarray(phase.t, dtype=float)
        if t.ndim != 1 or len(t) == 0:
            return f"phase {name}: times of shape {t.shape}"
        problem = _first(_array_problem(f"phase {name}'s times", t),
                         _array_problem(f"phase {name}'s knots", phase.q, (len(t), 4)))
        if problem is not None:
            return problem
    return _number_problem("the expected volume", plan.expected_volume, 0.0)


def check_height_map(height_map: Any) -> str | None:
    """A height map: heights (NaN: unknown, never inf) and variances (never negative) of the grid's shape."""
    shape = tuple(height_map.grid.shape)
    problem = _array_problem("the heights", height_map.heights, shape, allow_nan=True)
    if problem is None and height_map.variance is not None:
        problem = _array_problem("the variances", height_map.variance, shape, allow_nan=True, allow_inf=True)
        if problem is None and np.any(np.asarray(height_map.variance, dtype=float) < 0.0):
            problem = "the variances have negative values"
    return problem


def check_error_stats(stats: Any) -> str | None:
    """Error statistics: a coverage in [0, 1] and, over a non-empty set of cells, finite figures."""
    problem = _first(_number_problem("the cell count", stats.cells, 0.0),
                     _number_problem("the coverage", stats.coverage, 0.0, 1.0))
    if problem is not None or int(stats.cells) == 0:
        return problem
    return _first(_number_problem("the fraction within", stats.fraction_within, 0.0, 1.0),
                  *(_number_problem(name.replace("_", " "), getattr(stats, name))
                    for name in ("rms", "max_above", "max_below")))


def check_update_stats(stats: Any) -> str | None:
    """A map update's counts (what the feedback quotes)."""
    return _first(*(_number_problem(f"the {name} count", getattr(stats, name), 0.0)
                    for name in ("points", "fused", "rejected_body", "cells_swept")))


def check_reconstruction(reconstruction: Any) -> str | None:
    """A reconstruction, through the height map the leaf judges and fuses."""
    return check_height_map(reconstruction.height_map())


#: the answers :func:`guarded` checks, by (family, method); other answers are passed on as they are
RESULT_CHECKS: dict[tuple[str, str], Callable[[Any], str | None]] = {
    ("mpc", "step"): check_mpc_result,
    ("mpc", "track"): check_mpc_result,
    ("planning", "plan_cycle"): check_cycle_plan,
    ("mapping", "estimate"): check_height_map,
    ("mapping", "update"): check_update_stats,
    ("mapping", "coverage"): lambda value: _number_problem("the coverage", value, 0.0, 1.0),
    ("mapping", "error_against"): check_error_stats,
    ("mapping", "fuse"): lambda value: _number_problem("the count of cells fused", value, 0.0),
    ("inspection", "reconstruct"): check_reconstruction,
}
