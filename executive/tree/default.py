"""The default excavation task tree, generated from a mission that has no ``tree:`` section.

The paper's task (section III) at every base location: dig cycles until the map says
the ROI is within tolerance — each cycle tip grading when within the tip-grading
threshold, normal digging otherwise — then inspect; a failed inspection re-enters
digging. Around it: the landscape estimate runs all along (a Parallel beside the task,
so every leaf sees a current map), preflight checks, and a safety guard over all base
locations. The tree is produced as a YAML tree document and parsed like a written
one, so ``earthcut tree --format yaml`` shows an author exactly what to start from::

    Mission (Parallel: succeeds when Task does)
    ├── EstimateState                        -- joint-state filter, every tick
    ├── UpdateLandscape                      -- mapping, every tick
    └── Task (Sequence, memory)
        ├── Preflight: BackendHealthy?, CalibrationLoaded?, TargetReachable?, MapCoversRoi
        ├── SafetyGuard (EternalGuard: EstopClear?, SensorsFresh?, WithinWorkspace?[, AreaClear? with area_watch])
        │   └── BaseLocations (Sequence, memory)
        │       ├── ForEachBaseLocation (ForEach /mission/base_locations)
        │       │   └── AtBaseLocation (Sequence, memory)
        │       │       ├── MoveBase
        │       │       └── RedigUntilInspectionPasses (Retry max_inspections)
        │       │           └── DigAndInspect (Sequence, memory)
        │       │               ├── DigUntilWithinTolerance (Selector, memory)
        │       │               │   ├── WithinTolerance?              -- nothing to do here
        │       │               │   └── DigCycles (Retry max_dig_cycles)
        │       │               │       └── DigThenCheck (Sequence, memory)
        │       │               │           ├── DigOrNothingMore (Selector, memory)
        │       │               │           │   ├── DigCycle (Selector, memory)
        │       │               │           │   │   ├── TipGrading: WithinTipGradingThreshold?, TipGrade
        │       │               │           │   │   └── NormalDig
        │       │               │           │   └── NothingMoreToDig?   -- the planner can do no more here
        │       │               │           └── WithinTolerance?        -- the mean criterion drops then
        │       │               ├── Inspect
        │       │               └── InspectionPassed?      -- failure re-enters digging
        │       ├── RevisitRoundsDone (FailureIsSuccess)
        │       │   └── RevisitRounds (Retry REVISIT_ROUNDS)
        │       │       └── RevisitRound (Sequence, memory)
        │       │           ├── RevisitBaseLocations (ForEach /mission/base_locations)
        │       │           │   └── RevisitIfNeeded (Selector, memory)
        │       │           │       ├── FinishedEarlier?, WithinTolerance?   -- still within: passed over
        │       │           │       └── AtBaseLocationAgain: MoveBase, RedigUntilInspectionPasses (as above)
        │       │           └── RecheckBaseLocations (ForEach): NotFinishedEarlier or WithinTolerance?
        │       └── AllBaseLocationsFinished?
        └── Report

Soil that a later base location's cycles shed (at the crest of a face it runs down to the
toe, into a lane already finished; the edges of a bucket wider than the lanes' spacing) is why
the revisit rounds exist; a base location whose share the map still shows within tolerance
is not driven to again. A round is repeated (at most ``REVISIT_ROUNDS`` in all) while the
recheck after it finds a share that was finished out of tolerance again: on slope45 the last
lane revisited put the first two back to 95-96 % of their cells within tolerance.

    TipGrade / NormalDig (Sequence, memory):
        PlanCycle(profile), Approach, Cut, Lift, Convey, Dump   -- each phase MPC-tracked

Without an ``inspection:`` section, or with ``plugins.inspection: none``, the inspection
steps (and their Retry) are left out.
The DigCycle selector has memory: the choice between tip grading and normal digging is
made at the start of each cycle and held until the cycle ends (never switching with a
full bucket), and re-made every cycle — which is how the switch back from tip grading
to normal digging (soil piling up, micro-landslips) falls out.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Any

from earthcut.behaviours import keys

if TYPE_CHECKING:  # the mission package imports this module; no import back at run time
    from ..mission.schema import Mission


#: revisit rounds at most: each goes round the base locations whose share is out of tolerance again
REVISIT_ROUNDS = 2


def _sequence(name: str, children: list[Any], memory: bool = True) -> dict[str, Any]:
    return {"Sequence": {"name": name, "memory": memory, "children": children}}


def _dig_subtree(name: str, profile: str) -> dict[str, Any]:
    """A dig cycle of one profile: plan it, then its five phases, each a visible node."""
    return _sequence(name, [{"PlanCycle": {"profile": profile}}, "Approach", "Cut", "Lift", "Convey", "Dump"])


def default_tree_document(mission: Mission) -> dict[str, Any]:
    """The default tree for ``mission`` as a YAML tree document (``{root:, subtrees:}``).

    Leaf parameters that the mission sets (tolerances, thresholds) are left out: the
    leaves read them from the mission when they run, and retry counts name the mission's
    ``executive`` limits, so a tree written from this one follows later edits of the mission.
    """
    dig_cycle = {"Selector": {"name": "DigCycle", "memory": True, "children": [
        _sequence("TipGrading", ["WithinTipGradingThreshold", {"Subtree": "TipGrade"}]),
        {"Subtree": "NormalDig"},
    ]}}
    until_within_tolerance = {"Selector": {"name": "DigUntilWithinTolerance", "memory": True, "children": [
        "WithinTolerance",
        {"Retry": {"name": "DigCycles", "num_failures": "max_dig_cycles",
                   "child": _sequence("DigThenCheck", [
                       # a cycle, or the planner's word that it can do no more here (nothing_more.py)
                       {"Selector": {"name": "DigOrNothingMore", "memory": True,
                                     "children": [{"Subtree": "DigCycle"}, "NothingMoreToDig"]}},
                       "WithinTolerance"])}},
    ]}}
    if mission.inspection is not None and mission.plugins.inspection is not None:
        work = {"Retry": {"name": "RedigUntilInspectionPasses", "num_failures": "max_inspections",
                          "child": _sequence("DigAndInspect", [
                              until_within_tolerance,
                              "Inspect",  # the sweep's parameters from the mission's inspection section
                              "InspectionPassed",
                          ])}}
    else:
        work = until_within_tolerance
    # a base location whose work fails is recorded and the round goes on to the next (base_outcome.py)
    per_base = {"Selector": {"name": "AtBaseLocationOrGoOn", "memory": True, "children": [
        _sequence("AtBaseLocation", ["MoveBase", work, "BaseLocationFinished"]),
        "BaseLocationUnfinished"]}}
    # then once more round the base locations whose share the map shows out of tolerance again (soil a later
    # base location's cycles shed can run down into a finished lane); the others are passed over
    revisit = {"Selector": {"name": "RevisitIfNeeded", "memory": True, "children": [
        _sequence("StillWithinTolerance", ["FinishedEarlier", "WithinTolerance"]),
        _sequence("AtBaseLocationAgain", ["MoveBase", copy.deepcopy(work), "BaseLocationFinished"]),
        "BaseLocationUnfinished"]}}
    # the revisit round again (REVISIT_ROUNDS in all) while a share finished before is out of tolerance once more:
    # the last base location revisited sheds soil into its neighbours' lanes too; a share left unfinished does not
    # call for another round (it is worked again only with the others)
    recheck = {"Selector": {"name": "StillWithinOrUnfinished", "memory": True, "children": [
        {"Inverter": {"name": "NotFinishedEarlier", "child": "FinishedEarlier"}}, "WithinTolerance"]}}
    revisit_round = _sequence("RevisitRound", [
        {"ForEach": {"name": "RevisitBaseLocations", "source": keys.BASE_LOCATIONS, "target": keys.BASE_LOCATION,
                     "child": revisit}},
        {"ForEach": {"name": "RecheckBaseLocations", "source": keys.BASE_LOCATIONS, "target": keys.BASE_LOCATION,
                     "child": recheck}},
    ])
    rounds = _sequence("BaseLocations", [
        {"ForEach": {"name": "ForEachBaseLocation", "source": keys.BASE_LOCATIONS, "target": keys.BASE_LOCATION,
                     "child": per_base}},
        {"FailureIsSuccess": {"name": "RevisitRoundsDone", "child": {
            "Retry": {"name": "RevisitRounds", "num_failures": REVISIT_ROUNDS, "child": revisit_round}}}},
        "AllBaseLocationsFinished",
    ])
    conditions = ["EstopClear", "SensorsFresh", "WithinWorkspace"]
    if mission.executive.area_watch:  # people and vehicles in the envelope hold the machine (behaviours/intrusion.py)
        conditions.append("AreaClear")
    guard = {"EternalGuard": {"name": "SafetyGuard",
                              "conditions": conditions,
                              "child": rounds}}
    task = _sequence("Task", [{"Subtree": "Preflight"}, guard, "Report"])
    root = {"Parallel": {"name": "Mission", "policy": "success_on_selected", "selected": ["Task"],
                         "synchronise": False, "children": ["EstimateState", "UpdateLandscape", task]}}
    return {
        "root": root,
        "subtrees": {
            "Preflight": _sequence("Preflight", ["BackendHealthy", "CalibrationLoaded", "TargetReachable",
                                                 "MapCoversRoi"]),
            "DigCycle": dig_cycle,
            "TipGrade": _dig_subtree("TipGrade", "tip_grading"),
            "NormalDig": _dig_subtree("NormalDig", "normal_digging"),
        },
    }
