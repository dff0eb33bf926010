"""The default task tree driven through its branches against a scripted world (tests/task_world.py).

The tree is the one `earthcut run` builds for missions/quick.yaml; only the plugins and the
backend are scripted, so the leaves (PlanCycle, the five phases, the map checks, the
guard) run as they do in a mission.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from earthcut.executive.mission import load_mission
from task_world import SoilLevel, run_scripted


@pytest.fixture(scope="module")
def mission():
    return load_mission("missions/quick.yaml")


def run(mission, world: SoilLevel, mpc_fail_in: str | None = None, stroke_breach_at: float | None = None,
        max_duration: float = 400.0):
    r = run_scripted(mission, world, max_duration, mpc_fail_in=mpc_fail_in, stroke_breach_at=stroke_breach_at)
    return r.outcome, r.log, r.planner, r.backend


def test_normal_digging_then_tip_grading_then_back_after_a_landslip(mission):
    # 0.8 m of soil: two normal cycles (0.3 each) leave 0.2 m, under the 0.3 m threshold -> tip grading
    # (0.12) leaves 0.08; a landslip after that third cut puts 0.4 m back (0.48) -> normal digging again
    # (0.18), then tip grading (0.06, within the 0.1 m tolerance: done).
    world = SoilLevel(excess=0.8, landslip_after_cycle=3, landslip=0.4)
    outcome, log, planner, _ = run(mission, world)
    assert outcome.status == "success", outcome.reason
    assert planner.kinds == ["normal_digging", "normal_digging", "tip_grading", "normal_digging", "tip_grading"]
    assert world.excess <= mission.spec.tolerances.final
    assert [c.status for c in log.cycles] == ["success"] * 5
    assert all([p.phase for p in c.phases] == ["approach", "cut", "lift", "convey", "dump"] for c in log.cycles)
    # every tick of a phase sent a command that was recorded against its reference
    dig_samples = [s for s in log.samples if s.phase != "inspect"]  # the inspection sweep is tracked too
    assert len(dig_samples) == sum(p.ticks for c in log.cycles for p in c.phases)


def test_nothing_to_dig_when_the_share_is_already_within_tolerance(mission):
    world = SoilLevel(excess=0.02)
    outcome, log, planner, _ = run(mission, world)
    assert outcome.status == "success"
    assert planner.kinds == [] and log.cycles == []


def test_a_failed_phase_sends_neutral_and_the_cycle_is_retried(mission):
    # within the grading threshold: tip grading, whose lift fails every time; the soil never goes (no cut
    # completes its removal in this world), so the planner always has work
    world = SoilLevel(excess=0.25, removal={"normal_digging": 0.0, "tip_grading": 0.0})
    outcome, log, planner, backend = run(mission, world, mpc_fail_in="lift", max_duration=200.0)
    limit = mission.spec.executive.max_dig_cycles
    failed = [p for c in log.cycles for p in c.phases if p.status == "failure"]
    assert failed and all(p.phase == "lift" and p.code == 703 for p in failed)
    # the tree tried again after each failure, up to the mission's max_dig_cycles; tip grading first,
    # then (the TipGrade branch having failed) normal digging in the same cycle
    first_round = log.cycles[: 2 * limit]
    assert [c.kind for c in first_round] == ["tip_grading", "normal_digging"] * limit
    assert all(c.planned_kind and [p.phase for p in c.phases][-1] == "lift" for c in first_round)
    assert outcome.status != "success"  # the soil stays: nothing finishes it
    # the last command of the tick the lift failed in (after the cut's) is neutral
    lift_end = failed[0].end
    at_failure = [c for c in backend.commands if abs(c.time - lift_end) < 1e-9]
    assert np.all(at_failure[-1].velocities == 0.0)


def test_digging_ends_when_the_planner_can_do_no_more_and_the_map_is_within(mission):
    """The cuts remove their soil before each lift fails: after one dig cycle (tip grading, then normal
    digging, both failing in the lift) the soil is down to the target, both profiles answer that nothing is
    left, and NothingMoreToDig? ends the digging at once (not max_dig_cycles later); the map being within
    tolerance, it inspects and the mission succeeds."""
    world = SoilLevel(excess=0.25)
    outcome, log, planner, backend = run(mission, world, mpc_fail_in="lift", max_duration=200.0)
    assert [(c.kind, c.planned_kind, c.outcome) for c in log.cycles] == [
        ("tip_grading", "tip_grading", "OK"), ("normal_digging", "normal_digging", "OK"),
        ("tip_grading", "", "NOTHING_TO_DIG"), ("normal_digging", "", "NOTHING_TO_DIG")]
    assert outcome.status == "success" and len(log.inspections) == 1
    assert log.inspections[0].start >= max(c.end for c in log.cycles)
    said = [t.feedback for t in outcome.history if t.node.endswith("NothingMoreToDig?") and t.new == "SUCCESS"]
    assert said and "can do no more" in said[0] and "NOTHING_TO_DIG" in said[0]


def _with_final_mean(tmp_path, value: float, field: str = "final_mean"):
    text = open("missions/quick.yaml").read()
    for old, new in (("machine: hx300", "machine: " + str(Path("missions/machines/hx300.yaml").resolve())),
                     ("  final: 0.10", f"  final: 0.10\n  {field}: {value}")):
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "final_mean.yaml"
    path.write_text(text)
    return load_mission(path)


def test_a_mean_tolerance_keeps_digging_a_share_whose_every_cell_is_within(tmp_path):
    """5 cm of soil everywhere is within the 10 cm tolerance, but not within a 3 cm mean: one tip-grading
    cycle takes it down, then the share is finished."""
    world = SoilLevel(excess=0.05)
    outcome, log, planner, _ = run(_with_final_mean(tmp_path, 0.03), world)
    assert outcome.status == "success"
    assert planner.kinds == ["tip_grading"] and [c.status for c in log.cycles] == ["success"]
    assert world.excess == 0.0


def test_the_mean_tolerance_gives_way_when_the_planner_can_do_no_more(tmp_path):
    """The planner finds no cut and no grading pass anywhere: the mean criterion would keep the tree digging in
    vain; after one dig cycle's answers it is dropped, the cells' criterion holds, and the share is inspected."""
    world = SoilLevel(excess=0.05)
    r = run_scripted(_with_final_mean(tmp_path, 0.03), world, 400.0, planner_fails_at=lambda base: True)
    assert r.outcome.status == "success", r.outcome.reason
    assert [c.kind for c in r.log.cycles] == ["tip_grading", "normal_digging"]
    assert len(r.log.inspections) == 1 and world.excess == 0.05
    said = [t.feedback for t in r.outcome.history if t.node.endswith("WithinTolerance?") and t.new == "SUCCESS"]
    assert said and "mean |error| 5.0 cm (need 3.0 cm) stands: the planner can do no more here" in said[-1]


def test_a_percentile_tolerance_keeps_digging_a_share_whose_every_cell_is_within(tmp_path):
    """The same for ``final_p95``: 7 cm left everywhere (a toe strip left high, on the whole share) is within
    10 cm but not within a 6 cm 95th percentile: one tip-grading cycle takes it down."""
    world = SoilLevel(excess=0.07)
    outcome, log, planner, _ = run(_with_final_mean(tmp_path, 0.06, "final_p95"), world)
    assert outcome.status == "success"
    assert planner.kinds == ["tip_grading"] and world.excess == 0.0


def test_the_percentile_tolerance_gives_way_when_the_planner_can_do_no_more(tmp_path):
    world = SoilLevel(excess=0.07)
    r = run_scripted(_with_final_mean(tmp_path, 0.06, "final_p95"), world, 400.0, planner_fails_at=lambda base: True)
    assert r.outcome.status == "success", r.outcome.reason
    said = [t.feedback for t in r.outcome.history if t.node.endswith("WithinTolerance?") and t.new == "SUCCESS"]
    assert said and "95 % of |error| within 7.0 cm (need 6.0 cm) stands: the planner can do no more" in said[-1]


def test_the_guard_stops_the_machine_mid_phase(mission):
    world = SoilLevel(excess=0.8)
    outcome, log, planner, backend = run(mission, world, stroke_breach_at=6.0)
    assert outcome.status == "failure"
    stopped = [p for c in log.cycles for p in c.phases if p.status == "stopped"]
    assert len(stopped) == 1 and stopped[0].start < 6.0 <= stopped[0].end + 0.1
    # the valves went neutral in the tick the guard failed, before anything else was commanded
    last = backend.commands[-1]
    assert np.all(last.velocities == 0.0) and last.time == pytest.approx(stopped[0].end)
    failed_guard = [t for t in outcome.history if t.node.endswith("WithinWorkspace?") and t.new == "FAILURE"]
    assert failed_guard and "710" in failed_guard[0].feedback


def two_base_mission(tmp_path):
    """missions/quick.yaml with two base locations 1.2 m apart (and a smaller sweep, to be quick)."""
    text = open("missions/quick.yaml").read()
    for old, new in (("machine: hx300", "machine: " + str(Path("missions/machines/hx300.yaml").resolve())),
                     ("  - {x: 0.0, y: 0.0}", "  - {x: 0.0, y: -0.6}\n  - {x: 0.0, y: 0.6}"),
                     ("radius: 2.3", "radius: 1.9"),  # the dump area clear of the tail swing at both
                     ("swing_range: 60", "swing_range: 40"), ("stereo_pairs: 12", "stereo_pairs: 6")):
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "two_bases.yaml"
    path.write_text(text)
    return load_mission(path)


def test_a_base_location_the_planner_cannot_work_is_passed_over_and_the_mission_goes_on(tmp_path):
    """The planner finds nothing at the first base location: its rounds fail, it is recorded as unfinished with the
    planner's reason, and the second is worked. Its digging lowers the soil the first shares (one soil level in
    this scripted world), so in the revisit round the first is within tolerance, is inspected, and the mission
    succeeds."""
    world = SoilLevel(excess=0.25)
    run = run_scripted(two_base_mission(tmp_path), world, 1800.0, planner_fails_at=lambda base: base.y < 0.0)
    assert run.outcome.status == "success", (run.outcome.stopped_at, run.log.unfinished)
    assert {c.base_index for c in run.log.cycles if c.status == "success"} == {1}
    failed = [c for c in run.log.cycles if c.base_index == 0]
    assert failed and all(c.status != "success" for c in failed)
    assert [r.base_index for r in run.log.inspections] == [1, 0] and all(r.passed for r in run.log.inspections)
    assert not run.log.unfinished  # finished after all, on the revisit


def test_when_base_locations_cannot_be_finished_the_mission_fails_after_trying_them_all_and_says_why(tmp_path):
    world = SoilLevel(excess=0.25)
    run = run_scripted(two_base_mission(tmp_path), world, 3600.0, planner_fails_at=lambda base: True)
    assert run.outcome.status == "failure"
    assert {c.base_index for c in run.log.cycles} == {0, 1}  # both were tried, in both rounds
    assert set(run.log.unfinished) == {0, 1}
    tip = run.outcome.stopped_at  # where the tree failed, and what it said (the report's stopped_at)
    assert tip["node"].endswith("AllBaseLocationsFinished?"), tip
    for number in (1, 2):
        assert f"base location {number} unfinished" in tip["feedback"], tip
    assert "no grading pass reaches from this base" in tip["feedback"]
    # each base location's reason carries its code, in the failure and as a warning in the report's faults
    assert tip["feedback"].count("[713 TARGET_UNREACHABLE]") == 2, tip
    unfinished = [f for f in run.log.faults if f.source.startswith("base location")]
    assert {f.source for f in unfinished} == {"base location 1", "base location 2"}
    assert all(f.code == 713 and f.severity.name == "WARNING" and np.isfinite(f.time) for f in unfinished)


def test_a_share_that_falls_out_of_tolerance_after_its_base_location_is_done_is_dug_again(tmp_path):
    """Two base locations; soil slips back in after both are done and inspected (as soil a neighbour sheds runs
    into a finished lane): the revisit round drives back to the first, digs and inspects again, and passes the
    second over once the soil is gone."""
    path = two_base_mission(tmp_path)
    world = SoilLevel(excess=0.25, landslip=0.25)
    world.landslip_after_inspections = 2  # the first round's two inspections
    run = run_scripted(path, world, 900.0)
    assert run.outcome.status == "success", run.outcome.reason
    inspections = run.log.inspections
    assert [r.base_index for r in inspections] == [0, 1, 0]  # the first base location again, not the second
    assert all(r.passed for r in inspections)
    second_round = [c for c in run.log.cycles if c.start > inspections[1].end]
    assert second_round and all(c.base_index == 0 for c in second_round)
    assert world.excess <= 0.1


def test_the_revisit_round_is_repeated_while_a_finished_share_falls_out_of_tolerance_again(tmp_path):
    """Soil slips in (over both shares: one soil level in this world) after the first round's inspections, after
    the first base location's revisit and after the second's: the recheck that ends the revisit round finds the
    first share out of tolerance again, and a second round digs it once more (which lowers the second's soil
    too, so it is passed over); then both are within and the rounds end."""
    path = two_base_mission(tmp_path)
    world = SoilLevel(excess=0.25, landslip=0.25)
    world.landslip_after_inspections = (2, 3, 4)
    run = run_scripted(path, world, 2400.0)
    assert run.outcome.status == "success", run.outcome.reason
    inspections = run.log.inspections
    assert [r.base_index for r in inspections] == [0, 1, 0, 1, 0]  # round 1; revisit round 1; revisit round 2
    assert all(r.passed for r in inspections)
    assert [c for c in run.log.cycles if c.start > inspections[3].end]  # dug again in the second revisit round
    assert world.excess <= 0.1
