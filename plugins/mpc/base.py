"""The MPC family: a local planner that turns the planner's reference into limit-respecting motion.

Each tick a behaviour calls :meth:`MpcPlugin.step` with the measured (better:
filtered, :mod:`earthcut.model.joint_filter`) configuration, actuator velocities
and cylinder pressures and the time-allocated reference (paper section VI-B); it
gets back an :class:`~earthcut.plugins.mpc.result.MpcResult` whose first part (the
``command``, valid for ``hold`` seconds) goes to the backend. :meth:`MpcPlugin.reset`
drops the warm start when a new reference begins. ``step`` never raises: a failure
is a safe-stop result with a reason code.
"""

from __future__ import annotations

import abc

from numpy.typing import ArrayLike

from earthcut.model.frames import BasePose
from earthcut.model.messages import MachineState
from earthcut.model.trajectory import Trajectory
from earthcut.model.zones import SiteZones
from earthcut.plugins.base import Plugin

from .config import MpcConfig
from .result import MpcResult


class MpcPlugin(Plugin, abc.ABC):
    """Base of the ``earthcut.mpc`` family."""

    family = "mpc"
    Config = MpcConfig

    @abc.abstractmethod
    def step(self, time: float, q_measured: ArrayLike, pressures: ArrayLike, reference: Trajectory,
             t_ref: float, q_rate: ArrayLike | None = None) -> MpcResult:
        """Plan from the measured state at machine ``time``.

        ``pressures`` are the measured (4, 2) extend/retract pressures [Pa], held over
        the horizon; ``t_ref`` is the time along ``reference`` that corresponds to
        ``time`` (the reference is sampled at ``t_ref + k dt``). ``q_rate`` are the
        actuators' current velocities, where the prediction starts from; without them
        the previous plan's velocity at ``time`` (standing still after a reset). Within one
        reference the constrained plugins start from the valves' openings their own
        commands imply instead (:mod:`.spool_state`).
        """

    def track(self, state: MachineState, reference: Trajectory, t_ref: float) -> MpcResult:
        """:meth:`step` from a backend's (preferably filtered) :class:`MachineState`, rates included."""
        return self.step(state.time, state.q, state.pressures, reference, t_ref, q_rate=state.q_rate)

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget the previous solution (warm start, linearisation) before a new reference."""

    def bound_solve_time(self, realtime: bool) -> None:
        """Bound each :meth:`step`'s solve by a wall-time budget when ``realtime`` (the backend's clock is the wall
        clock: a solve that outlasts the tick leaves the valves on a stale command), and by iterations alone when not
        (a simulator waits for the tick, and its results must not depend on the host's speed). The executive calls it
        before each reference; a plugin whose solve has no budget to set keeps this default, which does nothing."""

    def keep_out(self, zones: SiteZones | None, base: BasePose | None) -> None:
        """Keep the plan out of the site's ``zones`` (exclusion zones, overhead lines, buried services) with the machine
        at ``base``, from the next :meth:`step` on; None or empty: no zones. The executive calls it before each
        reference. This default takes none: the plugin tracks the planner's reference, which keeps out of them, and
        ``WithinWorkspace?`` stops the machine at a zone's margin (``osqp``, ``cvxpy`` and ``ilqr_al`` take them)."""
