"""Test support: reference trajectories and load profiles for the MPC's tests, bench and plots.

``dig_cycle`` is a dig-lift-swing-dump-return loop whose time allocation is far too
fast for the pumps: about twice the flow the pumps give, and more power than the
engine has while the stick and bucket push through the soil at high pressure
(``digging_load``). ``gentle_motion`` moves every actuator at a fraction of its
reference speed at low pressure, comfortably inside every limit. ``swing_across`` swings the
arm over ``pit_below_bucket``, an exclusion zone whose top a chosen depth below the bucket puts
the reference inside the zone's stopping margin (the MPC's zone rows, :mod:`.zone_rows`).
"""

from __future__ import annotations

import numpy as np

from earthcut.model.machine import Machine
from earthcut.model.trajectory import Trajectory
from earthcut.model.units import BAR
from earthcut.model.zones import ExclusionZone, SiteZones

from .plant import LoadProfile

#: one dig cycle: (time [s], swing [rad], boom, stick, bucket cylinder [m]), inside the
#: default machine's strokes (boom 2.45-3.85, stick 3.32-5.02, bucket 1.79-2.94 m)
_CYCLE = np.array([
    (0.0, 0.0, 3.00, 3.60, 1.99),  # above the point of attack
    (3.0, 0.0, 2.75, 4.75, 2.79),  # dig: stick out, bucket curls, boom down
    (5.0, 0.0, 3.65, 4.40, 2.89),  # lift out of the cut
    (8.0, 1.4, 3.75, 4.20, 2.89),  # swing to the dump site
    (10.0, 1.4, 3.60, 3.60, 1.89),  # dump
    (13.0, 0.0, 3.00, 3.60, 1.99),  # swing back
])
CYCLE_DURATION = float(_CYCLE[-1, 0])

#: the digging phase of a cycle [s], where the load pressures are high
DIG_PHASE = (0.3, 4.7)


def dig_cycle(cycles: int = 2, hold: float = 4.0) -> Trajectory:
    """``cycles`` dig cycles back to back, then standing still for ``hold`` seconds."""
    t = np.concatenate([_CYCLE[:1, 0]] + [c * CYCLE_DURATION + _CYCLE[1:, 0] for c in range(cycles)])
    q = np.concatenate([_CYCLE[:1, 1:]] + [_CYCLE[1:, 1:]] * cycles)
    if hold > 0:
        t = np.append(t, t[-1] + hold)
        q = np.vstack([q, q[-1]])
    return Trajectory(t, q, label=f"{cycles} dig cycles, too fast for the pumps")


def digging_load(cycles: int = 2, idle: float = 120.0, onset: float = 200.0, dig: float = 250.0) -> LoadProfile:
    """Pressures [bar on the supplied sides] that build up through each digging phase.

    Per cycle: ``idle`` until the bucket enters the soil, a quick rise to ``onset``
    within a second, a slow build-up to ``dig`` as the cut deepens, and a fast drop
    when the bucket leaves the soil. At full pump flow the power limit binds above
    ``P_max / Q_max`` = 200 bar, so the flow limit binds while idle and the power
    limit while digging. The MPC holds the measured pressures over its horizon, so
    the plant's power can drift over the limit by the pressure rise within one
    tick: here about 17 bar/s x 0.1 s over 200-250 bar, under 1 %.
    """
    phase = np.array([0.0, DIG_PHASE[0], DIG_PHASE[0] + 1.0, DIG_PHASE[1] - 0.4, DIG_PHASE[1] + 0.3])
    level = np.array([idle, idle, onset, dig, idle])
    times = np.concatenate([c * CYCLE_DURATION + phase[(0 if c == 0 else 1):] for c in range(cycles)])
    levels = np.concatenate([level[(0 if c == 0 else 1):] for c in range(cycles)]) * BAR
    pressures = np.empty((len(times), 4, 2))
    pressures[:, :, 0] = levels[:, None]  # extend side
    pressures[:, :, 1] = 0.6 * levels[:, None]  # retract side
    pressures[:, 0, :] = 0.8 * levels[:, None]  # swing motor
    return LoadProfile(times, pressures)


def gentle_motion(machine: Machine, duration: float = 12.0, fraction: float = 0.3) -> Trajectory:
    """Every actuator out and back at ``fraction`` of its reference speed, from mid stroke."""
    start = machine.mid_stroke()
    speed = fraction * machine.hydraulics.reference_velocity
    half = duration / 2
    out = start + speed * np.array([1.0, 1.0, -1.0, 1.0]) * half
    return Trajectory(np.array([0.0, half, duration]), np.stack([start, out, start]),
                      label="gentle motion within every limit")


def light_load(pressure: float = 100.0) -> LoadProfile:
    """Constant pressure [bar] on every extend side, 60 % of it on the retract sides."""
    p = np.empty((4, 2))
    p[:, 0] = pressure * BAR
    p[:, 1] = 0.6 * pressure * BAR
    return LoadProfile.constant(p)


#: the plan square of ``pit_below_bucket``: ahead of the machine, under the arm at swing 0 [m]
PIT_SQUARE = np.array([[3.0, -1.5], [12.0, -1.5], [12.0, 1.5], [3.0, 1.5]])


def swing_across(machine: Machine) -> Trajectory:
    """The arm at mid stroke swung from -0.6 to +0.6 rad over ``PIT_SQUARE`` in 8 s, held 1 s before and 3 s after."""
    q0, q1 = machine.mid_stroke(-0.6), machine.mid_stroke(0.6)
    return Trajectory(np.array([0.0, 1.0, 9.0, 12.0]), np.stack([q0, q0, q1, q1]), label="swing across the pit")


def pit_below_bucket(machine: Machine, depth: float) -> SiteZones:
    """An exclusion zone under ``PIT_SQUARE`` whose top lies ``depth`` below the bucket's lowest corner at mid stroke
    (the bucket's stopping margin there is ~4.3 m: 3.3 m puts ``swing_across`` 1.2 m inside the margin)."""
    bottom = float(machine.body_boxes(machine.mid_stroke(0.0)).corners()[-1][:, 2].min())
    return SiteZones(exclusions=(ExclusionZone("pit", PIT_SQUARE, -20.0, bottom - depth),))
