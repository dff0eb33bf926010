"""``NothingMoreToDig?``: the planner has said, for every profile the tree may ask, that it can do no more here.

A dig cycle fails when its plan does: the planner answers why (:class:`Outcome`). Most
failures are worth another try — the next map is different, the A* may find its way —
but some say the share itself is done *for this planner from this base location*: no
grading pass has soil above the planner's ``done_tolerance`` left to take
(``NOTHING_TO_DIG``), normal digging finds no cut (``NO_FEASIBLE_PROFILE``) or no part of
the target in reach (``TARGET_UNREACHABLE``). Repeating the cycle then spends planning
time until ``max_dig_cycles`` runs out and the base location is left unfinished, though
the map may show it within ``tolerances.final`` (only the mean criterion,
``tolerances.final_mean``, unmet).

:func:`nothing_more_to_dig` reads that from the cycle log; the leaf turns it into a
condition, and :class:`~earthcut.behaviours.mapping.WithinTolerance` drops its mean
criterion on it (the cells' criterion still holds).

Truth table of ``NothingMoreToDig?``, read from the log's last cycle records (a dig cycle that
failed at planning is one record per profile tried, all in one tick: tip grading first when the
tree allowed it, then normal digging):

=============================================================  =========
last records                                                    status
=============================================================  =========
none, or the last is at another base location                   FAILURE
the last is not a normal-digging plan that failed               FAILURE
normal digging failed with a nothing-left outcome, tip          SUCCESS
grading not tried in that cycle (the share is above its
threshold)
normal digging and the tip grading tried in the same cycle      SUCCESS
both failed with a nothing-left outcome
tip grading in that cycle planned (and its phases failed)       FAILURE
or failed for another reason
=============================================================  =========
"""

from __future__ import annotations

from collections.abc import Sequence

from py_trees.common import Status

from earthcut.plugins.planning.results import Outcome

from . import keys
from .leaf import Leaf, Port
from .state import current_share
from .telemetry import CycleRecord

#: planner outcomes that say the planner can do no more in the share (not worth a retry on the same ground)
NOTHING_LEFT = frozenset({Outcome.NOTHING_TO_DIG.name, Outcome.NO_FEASIBLE_PROFILE.name,
                          Outcome.TARGET_UNREACHABLE.name})
#: machine time within which two records belong to one tick [s]
SAME_TICK = 1e-6


def _nothing_left(cycle: CycleRecord, base_index: int, kind: str) -> bool:
    return (cycle.base_index == base_index and cycle.kind == kind and not cycle.planned_kind
            and cycle.status == "failure" and cycle.outcome in NOTHING_LEFT)


def _answer(cycle: CycleRecord) -> str:
    return f"{cycle.outcome}: {cycle.message}" if cycle.message else cycle.outcome


def nothing_more_to_dig(cycles: Sequence[CycleRecord], base_index: int) -> str | None:
    """Why the planner can do no more at ``base_index`` (the last dig cycle's answers), or None if a retry may dig."""
    if not cycles or not _nothing_left(cycles[-1], base_index, "normal_digging"):
        return None
    last = cycles[-1]
    said = f"normal digging {_answer(last)}"
    before = cycles[-2] if len(cycles) > 1 else None
    if before is not None and before.base_index == base_index and before.kind == "tip_grading" \
            and abs(before.end - last.start) < SAME_TICK:  # tip grading was tried in the same dig cycle
        if not _nothing_left(before, base_index, "tip_grading"):
            return None
        said = f"tip grading {_answer(before)}; {said}"
    return f"the planner can do no more here ({said})"


class NothingMoreToDig(Leaf):
    """SUCCESS when the planner's last answers at this base location say it can dig no more there."""

    summary = "the planner can do no more in this share"
    condition = True
    INPUT_PORTS = {"shares": Port(keys.WORK_SHARES, "each base location's share of the ROI"),
                   "base": Port(keys.BASE_LOCATION, "base location being worked")}

    def update(self) -> Status:
        share = current_share(self)
        index = share.index if share is not None else self.context.log.base_index
        why = nothing_more_to_dig(self.context.log.cycles, index)
        if why is None:
            self.feedback_message = "the planner may still dig here"
            return Status.FAILURE
        self.feedback_message = why
        return Status.SUCCESS
