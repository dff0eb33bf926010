"""The constraint-free baseline tracker for the paper's ablation (Fig. 10c).

Exactly the MPC's problem — same prediction model, same cost, same linearisation
and solver — with every physical limit removed: no flow, power, stroke or velocity
bounds, and no limit on how fast a velocity changes (the valve lag stays in the
prediction as a model; the swing's acceleration limit and the valves' reachable
velocities go); only the sign of the input split stays, a modelling device, not a
limit. Whatever it commands is what an unconstrained tracker would ask the pumps
for; comparing its flow and power with the MPC's shows what the constraints buy.
"""

from __future__ import annotations

from .osqp_mpc import OsqpMpc


class UnconstrainedTracker(OsqpMpc):
    """Tracks the reference with the MPC's cost and no physical constraints."""

    name = "unconstrained"
    physical_constraints = False
