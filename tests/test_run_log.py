"""run.mcap: the run log beside report.json (executive/run_log.py).

A few seconds of the quick mission in the simulator (its survey: the map, LiDAR points,
commands) read back with the mcap package's own readers; and `earthcut run` with the
fake backend for --no-log and for a log that fails.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jsonschema
import numpy as np
import py_trees
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Message

from executive_fakes import FakeBackend, Recorder, fake_registry

from earthcut.executive import run_log_topics as topics
from earthcut.executive.cli import main
from earthcut.executive.registry import using
from earthcut.executive.run import run_mission
from earthcut.executive.run_log import RunLog, read_log

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
REQUIRED = {"/tree", "/machine/state", "/machine/command", "/hydraulics", "/map/elevation", "/map/error",
            "/lidar/points", "/site"}
MACHINE_SECONDS = 4.0


def short_mission(tmp: Path, seconds: float, backend: str = "{kind: sim}", tree: str = "") -> Path:
    text = (MISSIONS / "quick.yaml").read_text()
    text = text.replace("max_duration_s: 900", f"max_duration_s: {seconds:g}").replace("backend: {kind: sim}",
                                                                                     f"backend: {backend}")
    path = tmp / "mission.yaml"
    path.write_text(text + tree)
    return path


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """The first seconds of the quick mission in the simulator (preflight and the survey under way)."""
    tmp = tmp_path_factory.mktemp("short")
    out = tmp / "run"
    run_mission(short_mission(tmp, MACHINE_SECONDS), out=out, handle_signals=False, progress_display=False)
    return out, json.loads((out / "report.json").read_text())


def messages_by_topic(path: Path) -> dict[str, list[tuple[object, object, Message]]]:
    found: dict[str, list] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            found.setdefault(channel.topic, []).append((schema, channel, message))
    return found


slow = pytest.mark.slow


@slow
def test_the_log_has_every_topic_and_a_tree_message_per_tick(short_run):
    out, report = short_run
    assert report["files"]["run_log"] == "run.mcap" and report["timing"]["run_log"]["error"] is None
    found = messages_by_topic(out / "run.mcap")
    assert REQUIRED <= set(found), sorted(found)
    trees = found["/tree"]
    assert len(trees) == report["ticks"] == int(round(MACHINE_SECONDS * report["tick_rate_hz"]))
    # log time is machine time: tick k at k / rate seconds of the simulator's clock (which starts at 0)
    times = [m.log_time / 1e9 for _, _, m in trees]
    assert times == pytest.approx([(k + 1) / report["tick_rate_hz"] for k in range(len(trees))])
    nodes = json.loads(trees[-1][2].data)["nodes"]
    assert {n["path"] for n in nodes} >= {"Mission", "Mission/Task/Preflight/MapCoversRoi"}
    assert all({"path", "name", "status", "feedback"} <= set(n) for n in nodes)
    assert len(nodes) == len(report["behaviours"])  # every node of the tree
    assert len(found["/machine/state"]) == report["ticks"]


@slow
def test_every_topic_has_a_json_schema_and_its_messages_validate(short_run):
    out, _ = short_run
    found = messages_by_topic(out / "run.mcap")
    names = {topic: entries[0][0].name for topic, entries in found.items()}
    assert names["/map/elevation"] == names["/map/error"] == "foxglove.Grid"
    assert names["/lidar/points"] == "foxglove.PointCloud"
    assert names["/site"] == names["/tracking/tip"] == "foxglove.SceneUpdate"
    for topic, entries in found.items():
        schema, channel, message = entries[-1]
        assert channel.message_encoding == "json" and schema.encoding == "jsonschema", topic
        jsonschema.validate(json.loads(message.data), json.loads(schema.data))


@slow
def test_the_map_and_points_decode_to_what_the_run_saw(short_run):
    out, _ = short_run
    contents = read_log(out / "run.mcap", ["/map/elevation", "/map/error", "/lidar/points"])
    assert contents.complete
    grid, elevation = topics.decode_grid(contents.messages["/map/elevation"][-1].data)
    _, error = topics.decode_grid(contents.messages["/map/error"][-1].data)
    assert elevation.shape == grid.shape and np.isfinite(elevation).sum() > 100
    known = np.isfinite(elevation)
    np.testing.assert_allclose(error[known], elevation[known], atol=1e-6)  # the quick mission's target is z = 0
    points = topics.decode_points(contents.messages["/lidar/points"][-1].data)
    assert 100 < len(points) <= 4000
    # in the site frame: within the site's area (x -6..12, y -7..7), on the ground or on the machine's arm
    assert np.all((points[:, 0] > -6.5) & (points[:, 0] < 12.5) & (np.abs(points[:, 1]) < 7.5))
    assert np.all((points[:, 2] > -1.0) & (points[:, 2] < 8.0))
    assert np.mean(points[:, 2] < 1.2) > 0.25  # a good part on the ground (the rest: the machine, which the map rejects)


@slow
def test_the_log_stays_within_its_size_budget(short_run):
    out, report = short_run
    size = (out / "run.mcap").stat().st_size
    per_minute = size / 1e6 / (report["machine_time_s"] / 60.0)
    assert per_minute < 20.0, f"{per_minute:.1f} MB per machine-minute"


@slow
def test_a_log_cut_short_is_readable_up_to_its_last_chunk(short_run, tmp_path):
    out, report = short_run
    whole = out / "run.mcap"
    total = sum(len(v) for v in read_log(whole).messages.values())
    with open(whole, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 2  # chunks were written as the run went, not all at the end
    for chunk in chunks[1:]:  # cut in the middle of a chunk: the ones before it are whole
        cut = tmp_path / f"cut{chunk.chunk_start_offset}.mcap"
        shutil.copy(whole, cut)
        with open(cut, "r+b") as f:
            f.truncate(chunk.chunk_start_offset + chunk.chunk_length // 2)
        # mcap's own sequential reader gets every message of the whole chunks, then hits the cut
        seen = 0
        with open(cut, "rb") as f, pytest.raises(Exception):  # noqa: B017 - whichever the cut record raises
            for record in StreamReader(f).records:
                seen += isinstance(record, Message)
        assert 0 < seen < total
        contents = read_log(cut)
        assert not contents.complete
        assert sum(len(v) for v in contents.messages.values()) == seen
        assert contents.messages["/tree"], "the tree's first ticks are in the first chunk"


# ----------------------------------------------------------------------------- with the fake backend

TREE = """
tree:
  root:
    Sequence:
      name: Job
      children:
        - BackendHealthy
        - {Recorder: {ticks: 5}}
        - {Wait: {duration: 0.5}}
"""


@pytest.fixture
def fakes():
    py_trees.blackboard.Blackboard.storage.clear()
    Recorder.calls.clear()
    FakeBackend.instances.clear()
    with using(fake_registry()) as registry:
        yield registry


def test_run_writes_the_log_and_no_log_turns_it_off(fakes, tmp_path, capsys):
    mission = short_mission(tmp_path, 60, "{kind: fake}", TREE)
    assert main(["run", str(mission), "--out", str(tmp_path / "a")]) == 0
    contents = read_log(tmp_path / "a" / "run.mcap")
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert contents.complete and len(contents.messages["/tree"]) == report["ticks"] == 10
    assert contents.metadata["outcome"]["status"] == "success"
    assert contents.metadata["run"]["mission"] == "quick"
    # the fake backend's clock starts at 100 s: log time is its clock
    assert contents.messages["/tree"][0].time == pytest.approx(100.1)
    feedback = [n["feedback"] for m in contents.messages["/tree"] for n in m.data["nodes"] if n["name"] == "Recorder"]
    assert "tick 3" in feedback
    assert main(["run", str(mission), "--out", str(tmp_path / "b"), "--no-log"]) == 0
    assert not (tmp_path / "b" / "run.mcap").exists()
    assert "run_log" not in json.loads((tmp_path / "b" / "report.json").read_text())["files"]
    capsys.readouterr()


def test_a_failing_log_never_stops_the_run(fakes, tmp_path, capsys, monkeypatch):
    def broken(self, tick, now):
        raise RuntimeError("disk full")

    monkeypatch.setattr(RunLog, "_tree", broken)
    mission = short_mission(tmp_path, 60, "{kind: fake}", TREE)
    assert main(["run", str(mission), "--out", str(tmp_path / "a")]) == 0
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["status"] == "success"
    assert "disk full" in report["timing"]["run_log"]["error"]
    assert "the run log stopped" in capsys.readouterr().err
    assert read_log(tmp_path / "a" / "run.mcap").complete  # what it had is still a valid file
