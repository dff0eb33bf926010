"""The operator station against the simulator: a lost heartbeat and ``earthcut stop`` stop the machine mid-cut.

The quick mission runs in a thread of this process with ``executive.operator_station`` on;
the test is the operator station, over real datagrams on the loopback. Once the bucket is
in the cut (the ``Cut`` phase running), the heartbeat stops (or ``earthcut stop RUN`` is
sent): the run ends ``stopped`` with the fault's code and reason in report.json, exit
status 1, and the valves are neutral within 100 ms of machine time of the trigger
(``neutral_after_ms``, the sim's own figure for the e-stop the runner called). And a pause:
the two-cycle ``missions/benchmarks/short/level_patch.yaml`` paused mid-cut and resumed ends
as the same mission run without a pause, cycle for cycle and cell for cell.
"""

from __future__ import annotations

import json
import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from earthcut.executive import run as run_module
from earthcut.executive.cli import main
from earthcut.executive.operator_station import FILE_NAME, Kind, OperatorSender, read_run_file

ROOT = Path(__file__).resolve().parents[1]

pytestmark = [pytest.mark.slow(wall_s=100)]


QUICK = ROOT / "missions" / "quick.yaml"
#: two dig cycles, no inspection: the pause's mission, run paused and uninterrupted
LEVEL_PATCH = ROOT / "missions" / "benchmarks" / "short" / "level_patch.yaml"


def mission(tmp: Path, block: str | None, seconds: float = 120.0, base: Path = QUICK) -> Path:
    """``base`` with ``executive.operator_station: block`` (none: left out) and a machine-time limit."""
    text = base.read_text()
    station = f"\n  operator_station: {block}" if block else ""
    text, replaced = re.subn(r"max_duration_s: \d+", f"max_duration_s: {seconds:g}{station}", text)
    assert replaced == 1
    path = tmp / f"{base.stem}-operator.yaml"
    path.write_text(text)
    return path


class Run:
    """``run_mission`` in a thread; ``roots`` has its tree once built (for the test to see which phase runs)."""

    def __init__(self, path: Path, out: Path, monkeypatch):
        self.out, self.roots, self.status = out, [], None
        real = run_module._operator_station

        def spy(mission, out, built):
            self.roots.append(built.root)
            return real(mission, out, built)

        monkeypatch.setattr(run_module, "_operator_station", spy)
        self.thread = threading.Thread(target=self._run, args=(path,), daemon=True)
        self.thread.start()

    def _run(self, path: Path) -> None:
        self.status = run_module.run_mission(path, out=self.out, seed=0, handle_signals=False,
                                             progress_display=False, run_log=False)

    def phase_running(self, name: str) -> bool:
        return bool(self.roots) and any(n.name == name and n.status.value == "RUNNING" and not n.children
                                        for n in self.roots[0].iterate())

    def wait_for(self, name: str, timeout: float = 300.0) -> None:
        deadline = time.monotonic() + timeout
        while not self.phase_running(name):
            assert self.thread.is_alive(), "the run ended before the phase"
            assert time.monotonic() < deadline, f"no {name} within {timeout} s"
            time.sleep(0.01)

    def report(self, timeout: float = 120.0) -> dict:
        self.thread.join(timeout)
        assert not self.thread.is_alive()
        return json.loads((self.out / "report.json").read_text())


def _fault(report: dict, code: int) -> dict:
    return next(f for f in report["faults"] if f["code"] == code)


@pytest.fixture(scope="module")
def heartbeat_lost(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("operator_lost")
    with pytest.MonkeyPatch.context() as monkeypatch:
        run = Run(mission(tmp, "{heartbeat_timeout_s: 0.5}"), tmp / "run", monkeypatch)
        deadline = time.monotonic() + 120
        while not (tmp / "run" / FILE_NAME).is_file():
            assert time.monotonic() < deadline
            time.sleep(0.05)
        sender = OperatorSender(read_run_file(tmp / "run"))
        beating = threading.Event()
        beating.set()

        def heartbeat():
            while beating.is_set():
                sender.send(Kind.HEARTBEAT)
                time.sleep(0.1)

        beater = threading.Thread(target=heartbeat, daemon=True)
        beater.start()
        run.wait_for("Cut")
        time.sleep(0.5)  # well into the cut
        assert run.phase_running("Cut")
        lost_at = time.monotonic()
        beating.clear()
        beater.join()
        report = run.report()
        sender.close()
    return run, report, lost_at


def test_a_lost_heartbeat_stops_the_machine_mid_cut(heartbeat_lost):
    run, report, _ = heartbeat_lost
    assert run.status == 1 and report["status"] == "stopped"
    assert "fault 801 from operator_station" in report["reason"] and "HEARTBEAT_LOST" in report["reason"]
    assert report["stopped_at"]["node"].endswith("/Cut")  # the bucket was in the cut when it stopped
    lost, estop = _fault(report, 801), _fault(report, 100)
    assert estop["time"] == lost["time"]  # e-stopped at the tick it tripped, before the sim stepped again
    assert 0.0 < lost["neutral_after_ms"] <= 100.0  # the spools were open: centred one control step later
    assert report["operator_station"]["stopped"] == 801 and report["operator_station"]["ignored"] == {}


def test_the_heartbeat_trips_after_its_timeout_of_wall_time(heartbeat_lost):
    _, report, _ = heartbeat_lost
    message = _fault(report, 801)["message"]
    overdue = float(message.split("none for ")[1].split(" s")[0])
    assert 0.5 < overdue < 0.5 + 1.0  # at most a tick's wall time late (the loop checks before each step)


@pytest.fixture(scope="module")
def stopped_from_a_terminal(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("operator_stop")
    with pytest.MonkeyPatch.context() as monkeypatch:
        run = Run(mission(tmp, "{heartbeat: false}"), tmp / "run", monkeypatch)
        run.wait_for("Cut")
        time.sleep(0.3)
        status = main(["stop", str(tmp / "run")])
        report = run.report()
    return run, report, status


def test_earthcut_stop_stops_the_machine_mid_cut(stopped_from_a_terminal):
    run, report, status = stopped_from_a_terminal
    assert status == 0  # the stop was acknowledged
    assert run.status == 1 and report["status"] == "stopped" and "fault 800" in report["reason"]
    assert report["stopped_at"]["node"].endswith("/Cut")
    assert 0.0 < _fault(report, 800)["neutral_after_ms"] <= 100.0
    # the run folder says the station ended: a later stop is told so, not left waiting
    assert main(["stop", str(run.out)]) == 2


@pytest.fixture(scope="module")
def paused_and_resumed(tmp_path_factory):
    """A two-cycle mission paused from a terminal mid-cut in its first cycle and resumed after 3 s held; and
    the same mission uninterrupted."""
    tmp = tmp_path_factory.mktemp("operator_pause")
    with pytest.MonkeyPatch.context() as monkeypatch:
        run = Run(mission(tmp, "{heartbeat: false}", seconds=300, base=LEVEL_PATCH), tmp / "run", monkeypatch)
        run.wait_for("Cut")
        asked_in_cut = run.phase_running("Cut")
        assert main(["pause", str(tmp / "run"), "--wait"]) == 0  # returns once the machine holds
        held = [n.name for n in run.roots[0].iterate() if not n.children and n.status.value == "RUNNING"]
        time.sleep(3.0)
        assert main(["resume-run", str(tmp / "run")]) == 0
        report = run.report(timeout=900)
    uninterrupted = tmp / "uninterrupted"
    run_module.run_mission(mission(tmp, None, seconds=300, base=LEVEL_PATCH), out=uninterrupted, seed=0,
                           handle_signals=False, progress_display=False, run_log=False)
    reference = json.loads((uninterrupted / "report.json").read_text())
    reference["_out"] = str(uninterrupted)
    return run, report, asked_in_cut, held, reference


def test_a_paused_and_resumed_mission_ends_as_the_uninterrupted_one(paused_and_resumed):
    run, report, asked_in_cut, held, uninterrupted = paused_and_resumed
    assert uninterrupted["status"] == "success" and len(uninterrupted["cycles"]["list"]) >= 2
    assert asked_in_cut and run.status == 0 and report["status"] == "success", report["reason"]
    (pause,) = report["operator_station"]["pauses"]
    assert pause["wall_s"] >= 3.0
    first = report["cycles"]["list"][0]
    assert first["end"] <= pause["start_machine_s"] < report["cycles"]["list"][1]["start"]  # after the cycle
    assert set(held) <= {"EstimateState", "UpdateLandscape"}  # no task leaf ran while it held: bucket out of the cut
    assert abs(report["final_error"]["mean_abs_m"] - uninterrupted["final_error"]["mean_abs_m"]) <= 0.01
    # the simulator's world waited with its clock: the run is the uninterrupted one, cycle for cycle
    keys = ("index", "kind", "start", "end", "status")
    assert [{k: c[k] for k in keys} for c in report["cycles"]["list"]] == [{k: c[k] for k in keys}
                                                                          for c in uninterrupted["cycles"]["list"]]
    ours = np.load(Path(run.out) / "grids.npz")
    theirs = np.load(Path(uninterrupted["_out"]) / "grids.npz")
    assert np.max(np.abs(ours["true_terrain"] - theirs["true_terrain"])) <= 0.01  # the final landscape, cell by cell, within 1 cm
