"""A calibration capture as data: images, LiDAR scans and measured joint angles per epoch, saved as files.

What a real machine records and ``earthcut calibrate solve`` reads, and what the simulation
produces in memory (so both run the same solve, :func:`.pipeline.solve_capture`). Epochs come
in four groups: ``views`` (the board moved by the worker between views, the arm still: stereo and
LiDAR-to-camera) and the three sweeps (:mod:`.sweep_plan`): ``boom`` and ``swing`` (the board on
its stand; each starts at the capture pose) and ``stick`` (the board on the bucket).

On disk (:func:`save_capture`, :func:`load_capture`) a folder holds ``manifest.yaml`` (the machine
file, the board, the source, each epoch's files and measured joint angles - swing, boom, stick,
bucket [rad], exact - and, from the simulator, a ``truth`` section) and per epoch
``GROUP/NN_left.png``, ``GROUP/NN_right.png`` (8-bit grey, lossless) and ``GROUP/NN_scans.npz`` (one
array of points in the sensor's frame per LiDAR, several revolutions stacked). A capture saved and
loaded is bit for bit the one saved.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from earthcut.model.lazy import lazy_module

from .board import BoardSpec
from .errors import CalibrationError

cv2 = lazy_module("cv2")

FloatArray = NDArray[np.float64]

KIND = "earthcut.calibration.capture"
VERSION = 1
MANIFEST = "manifest.yaml"
GROUPS = ("views", "boom", "swing", "stick")


@dataclass
class Epoch:
    """One moment: the stereo pair, the machine's measured joint angles (swing, boom, stick, bucket [rad]) and the
    LiDARs' points of the same moment (sensor frame; may be empty)."""

    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    joints: FloatArray
    scans: dict[str, FloatArray] = field(default_factory=dict)


@dataclass
class Capture:
    """Everything a calibration is solved from; ``machine`` is the machine file's path, ``source`` how it was
    captured (``noise_scale`` scales the LiDARs' data-sheet range noise), ``truth`` the simulator's answer."""

    board: BoardSpec
    machine: str
    source: dict[str, Any]
    views: list[Epoch]
    sweeps: dict[str, list[Epoch]] = field(default_factory=dict)
    truth: dict[str, Any] | None = None

    def groups(self) -> dict[str, list[Epoch]]:
        return {"views": self.views, **{k: v for k, v in self.sweeps.items() if v}}


def _write_epoch(folder: Path, group: str, index: int, epoch: Epoch) -> dict[str, Any]:
    stem = f"{group}/{index:02d}"
    (folder / group).mkdir(parents=True, exist_ok=True)
    for side, image in (("left", epoch.left), ("right", epoch.right)):
        if not cv2.imwrite(str(folder / f"{stem}_{side}.png"), np.ascontiguousarray(image)):
            raise OSError(f"could not write {folder / f'{stem}_{side}.png'}")
    entry: dict[str, Any] = {"left": f"{stem}_left.png", "right": f"{stem}_right.png",
                             "joints_rad": [float(v) for v in epoch.joints]}
    if epoch.scans:
        np.savez(folder / f"{stem}_scans.npz", **epoch.scans)  # LiDAR noise does not compress
        entry["scans"] = f"{stem}_scans.npz"
    return entry


def save_capture(capture: Capture, folder: str | Path) -> Path:
    """Write the capture into ``folder`` (made if needed); returns the manifest's path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    b = capture.board
    manifest: dict[str, Any] = {
        "kind": KIND, "version": VERSION, "machine": capture.machine,
        "board": {"rows": b.rows, "cols": b.cols, "square_m": b.square, "border_m": b.border},
        "source": capture.source,
        "epochs": {group: [_write_epoch(folder, group, i + 1, e) for i, e in enumerate(epochs)]
                   for group, epochs in capture.groups().items()}}
    if capture.truth is not None:
        manifest["truth"] = capture.truth
    path = folder / MANIFEST
    path.write_text("# earthcut calibration capture; see docs/calibration.md\n"
                    + yaml.safe_dump(manifest, sort_keys=False, default_flow_style=None, width=110))
    return path


def _read_image(path: Path) -> NDArray[np.uint8]:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError("mismatched_capture", f"the capture's image {path} is missing or not an image")
    return image


def _read_epoch(folder: Path, entry: dict[str, Any]) -> Epoch:
    scans: dict[str, FloatArray] = {}
    if entry.get("scans"):
        with np.load(folder / entry["scans"]) as data:
            scans = {name: data[name] for name in data.files}
    return Epoch(_read_image(folder / entry["left"]), _read_image(folder / entry["right"]),
                 np.asarray(entry["joints_rad"], dtype=float), scans)


def load_capture(folder: str | Path) -> Capture:
    """Read a capture written by :func:`save_capture` (or by a real machine's logger in the same layout)."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise CalibrationError("mismatched_capture", f"{folder} holds no {MANIFEST}: not a calibration capture")
    manifest = yaml.safe_load(path.read_text())
    if not isinstance(manifest, dict) or manifest.get("kind") != KIND:
        raise CalibrationError("mismatched_capture", f"{path} is not an earthcut calibration capture (kind {KIND})")
    b = manifest["board"]
    epochs = {group: [_read_epoch(folder, e) for e in entries] for group, entries in manifest["epochs"].items()}
    return Capture(BoardSpec(int(b["rows"]), int(b["cols"]), float(b["square_m"]), float(b["border_m"])),
                   str(manifest["machine"]), dict(manifest.get("source") or {}), epochs.pop("views", []),
                   epochs, manifest.get("truth"))


__all__ = ["Capture", "Epoch", "GROUPS", "KIND", "MANIFEST", "load_capture", "save_capture"]
