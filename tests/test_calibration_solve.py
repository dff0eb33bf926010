"""``earthcut calibrate solve CAPTURE_DIR``, issue 15: a capture's files alone give the calibration, exactly as the
simulator's capture in memory does, without the simulator; captures that cannot be used say why.

The end-to-end part runs ``calibrate sim`` once at 640 x 360 with 4 LiDAR revolutions per pose (every step:
stereo, LiDAR-to-camera, the three sweeps, LiDAR-to-LiDAR, sensors-to-vehicle), saves the capture, and solves
it again from the files. At that size the camera is looser than at the machine file's (see
docs/calibration.md), so its goals are checked at the machine file's size by
tests/test_calibration_lidar_camera.py; here the bounds are looser.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from earthcut.executive.calibrate import run_calibrate, solve_capture_dir
from earthcut.executive.calibrate_cli import add_calibrate_parser
from earthcut.model.calibration.board import BoardSpec
from earthcut.model.calibration.capture import MANIFEST, Capture, Epoch, load_capture, save_capture
from earthcut.model.calibration.errors import CalibrationError

SMALL = ["--width", "640", "--height", "360", "--lidar-scans", "4"]


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="earthcut")
    add_calibrate_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["calibrate", *argv])


def test_a_capture_saved_and_loaded_is_the_same_bit_for_bit(tmp_path):
    rng = np.random.default_rng(0)
    image = lambda: rng.integers(0, 256, (36, 64), dtype=np.uint8)  # noqa: E731
    scans = lambda: {"cabin_lidar": rng.standard_normal((50, 3)).astype(np.float32),  # noqa: E731
                     "boom_lidar": rng.standard_normal((40, 3)).astype(np.float32)}
    joints = lambda: rng.standard_normal(4)  # noqa: E731
    capture = Capture(BoardSpec(5, 8, 0.08, 0.04), "machines/x.yaml", {"kind": "test", "noise_scale": 0.5},
                      [Epoch(image(), image(), joints(), scans()) for _ in range(2)],
                      {"boom": [Epoch(image(), image(), joints(), scans())],
                       "stick": [Epoch(image(), image(), joints())]},
                      {"boom_angle_bias_deg": 0.35, "mounts": {"a": {"R": np.eye(3).tolist(), "t": [0.1, 0.2, 1 / 3]}}})
    save_capture(capture, tmp_path)
    back = load_capture(tmp_path)
    assert back.board == capture.board and back.machine == capture.machine and back.source == capture.source
    assert back.truth == capture.truth
    for group in ("views", "boom", "stick"):
        for a, b in zip(capture.groups()[group], back.groups()[group]):
            assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
            assert np.array_equal(a.joints, b.joints)  # exact: radians as written
            assert a.scans.keys() == b.scans.keys()
            assert all(np.array_equal(a.scans[k], b.scans[k]) and b.scans[k].dtype == np.float32 for k in a.scans)
    assert "swing" not in back.sweeps


def test_a_folder_that_is_not_a_capture_is_refused(tmp_path, capsys):
    with pytest.raises(CalibrationError, match="holds no manifest.yaml") as err:
        load_capture(tmp_path)
    assert err.value.problem == "mismatched_capture"
    (tmp_path / MANIFEST).write_text("kind: something.else\n")
    assert run_calibrate(parse(["solve", str(tmp_path)])) == 2
    assert "not an earthcut calibration capture" in capsys.readouterr().err


# ----------------------------------------------------------------------------- one simulated capture, saved

@pytest.fixture(scope="module")
def saved(tmp_path_factory, quick_mission_file):
    """``calibrate sim`` at 640 x 360 with its capture saved: (figures, capture folder, output folder)."""
    root = tmp_path_factory.mktemp("calibrate")
    args = parse(["sim", str(quick_mission_file), *SMALL, "--json", "--save-capture", str(root / "capture"),
                  "--out", str(root / "out")])
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = run_calibrate(args)
    figures = json.loads(out.getvalue())
    return status, figures, root / "capture", root / "out"


SLOW = pytest.mark.slow(wall_s=35)


@SLOW
def test_the_reduced_simulated_calibration_runs_every_step(saved):
    status, figures, _, out = saved
    assert status in (0, 1)  # the goals are set at the machine file's size; here only bounds
    assert figures["calibration.stereo_rms_px"] < 0.3
    assert figures["calibration.boom_angle_offset_error_deg"] < 0.15
    assert abs(figures["calibration.boom_angle_offset_deg"] - 0.35) < 0.15
    assert figures["calibration.max_translation_error_m"] < 0.012
    assert figures["calibration.max_rotation_error_deg"] < 0.15
    assert abs(figures["calibration.boom_lidar_radius_m"] - 4.43) < 0.05
    assert figures["calibration.lidar_lidar_rms_mm"] < 2.0 and figures["calibration.board_still_max_mm"] < 5.0
    for sensor in ("cabin_lidar", "boom_lidar", "stereo_camera"):
        assert f"calibration.{sensor}_b0_translation_error_m" in figures
    doc = yaml.safe_load((out / "calibration.yaml").read_text())
    assert set(doc) >= {"lidar_camera", "lidar_lidar", "sensors_to_vehicle", "comparison"}
    assert abs(doc["lidar_lidar"]["boom_angle_offset_deg"] - figures["calibration.boom_angle_offset_deg"]) < 1e-4
    assert len(doc["lidar_lidar"]["residuals"]["boom_angles_deg"]) >= 5
    sensors = doc["sensors_to_vehicle"]["sensors"]
    assert set(sensors) == {"cabin_lidar", "boom_lidar", "stereo_camera"} and sensors["boom_lidar"]["link"] == "boom"
    assert "comparison" in doc and "boom_angle_offset_error_deg" in doc["comparison"]


@SLOW
def test_a_saved_capture_solves_to_the_same_figures(saved):
    _, figures, capture, _ = saved
    again = solve_capture_dir(capture).figures
    figures = {k: v for k, v in figures.items() if k != "calibration.time_s"}
    assert again.keys() == figures.keys()
    for key, value in figures.items():
        assert again[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


@SLOW
def test_the_solve_command_runs_without_the_simulator(saved):
    """``earthcut calibrate solve`` from a fresh interpreter imports nothing of earthcut.backends.sim."""
    _, figures, capture, _ = saved
    code = ("import json, sys\n"
            "from earthcut.executive.cli import main\n"
            f"status = main(['calibrate', 'solve', {str(capture)!r}, '--json'])\n"
            "sim = sorted(m for m in sys.modules if m.startswith('earthcut.backends.sim'))\n"
            "print(json.dumps({'status': status, 'sim': sim}))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    lines = done.stdout.strip().splitlines()
    solved, report = json.loads(lines[-2]), json.loads(lines[-1])
    assert report["sim"] == [] and report["status"] in (0, 1)
    assert solved["calibration.boom_angle_offset_deg"] == pytest.approx(figures["calibration.boom_angle_offset_deg"],
                                                                         rel=1e-9)


@SLOW
def test_a_capture_without_truth_gives_the_calibration_but_no_comparison(saved, tmp_path):
    _, figures, capture, _ = saved
    manifest = yaml.safe_load((capture / MANIFEST).read_text())
    del manifest["truth"]
    for path in capture.iterdir():  # the same files, a manifest without the truth
        if path.name != MANIFEST:
            (tmp_path / path.name).symlink_to(path)
    (tmp_path / MANIFEST).write_text(yaml.safe_dump(manifest, sort_keys=False))
    run = solve_capture_dir(tmp_path)
    assert not any("error" in key for key in run.figures) and "comparison" not in run.document
    assert run.figures["calibration.boom_angle_offset_deg"] == pytest.approx(
        figures["calibration.boom_angle_offset_deg"], rel=1e-9)
    assert "lidar_lidar" in run.document and "sensors_to_vehicle" in run.document


@SLOW
def test_captures_that_cannot_fix_the_offset_are_refused_clearly(saved, tmp_path, capsys):
    """Without the stick sweep, or with the boom sweep started away from the capture pose, the solve stops with
    the reason, not a wrong offset."""
    _, _, capture, _ = saved
    loaded = load_capture(capture)
    no_stick = Capture(loaded.board, loaded.machine, loaded.source, loaded.views,
                       {k: v for k, v in loaded.sweeps.items() if k != "stick"}, loaded.truth)
    save_capture(no_stick, tmp_path / "no_stick")
    assert run_calibrate(parse(["solve", str(tmp_path / "no_stick")])) == 2
    message = capsys.readouterr().err
    assert "the stick sweep is missing" in message and "pitch on its bracket" in message
    boom = list(loaded.sweeps["boom"])
    moved = boom[0]
    boom[0] = Epoch(moved.left, moved.right, moved.joints + np.array([0.0, math.radians(1.0), 0.0, 0.0]), moved.scans)
    shifted = Capture(loaded.board, loaded.machine, loaded.source, loaded.views, {**loaded.sweeps, "boom": boom},
                      loaded.truth)
    save_capture(shifted, tmp_path / "shifted")
    with pytest.raises(CalibrationError, match="not at the capture pose") as err:
        solve_capture_dir(tmp_path / "shifted")
    assert err.value.problem == "mismatched_capture"
