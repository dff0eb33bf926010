"""The topics of ``run.mcap``: their JSON schemas and the messages, built from plain values.

Every channel is JSON-encoded with a JSON Schema. Where Foxglove has a well-known schema
for the data (``foxglove.Grid``, ``foxglove.PointCloud``, ``foxglove.SceneUpdate``) the
schema carries its name and the message its field layout, so the 3D and map panels
show it without any configuration; the rest are earthcut's own (``earthcut.*``), for
the Plot, Raw Messages and State Transitions panels. Binary fields (grid cells, points)
are base64 strings, as Foxglove's JSON encoding wants. Times are machine time:
``{"sec", "nsec"}`` in messages, nanoseconds as the log time.

Nothing here reads the backend, the tree or the blackboard; :mod:`.run_log` does and
hands over arrays and numbers.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from earthcut.model.frames import BasePose
from earthcut.model.grid import GridSpec

FloatArray = NDArray[np.float64]

#: the frame every position is in (the mission's site frame)
FRAME = "site"

# Foxglove's NumericType and LinePrimitive type values
FLOAT32 = 7
LINE_STRIP, LINE_LOOP = 0, 1


# ----------------------------------------------------------------------------- JSON Schema pieces

_NUMBER: dict[str, Any] = {"type": "number"}
_INTEGER: dict[str, Any] = {"type": "integer"}
_STRING: dict[str, Any] = {"type": "string"}
_BOOLEAN: dict[str, Any] = {"type": "boolean"}
_TIME: dict[str, Any] = {"type": "object", "title": "time",
                         "properties": {"sec": {"type": "integer", "minimum": 0},
                                        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}
_DURATION: dict[str, Any] = {"type": "object", "title": "duration",
                             "properties": {"sec": _INTEGER, "nsec": {"type": "integer", "minimum": 0}}}


def _object(title: str | None = None, required: Sequence[str] = (), **properties: Any) -> dict[str, Any]:
    schema: dict[str, Any] = {"type": "object", "properties": properties}
    if title:
        schema["title"] = title
    if required:
        schema["required"] = list(required)
    return schema


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


_VECTOR2 = _object("foxglove.Vector2", ("x", "y"), x=_NUMBER, y=_NUMBER)
_VECTOR3 = _object("foxglove.Vector3", ("x", "y", "z"), x=_NUMBER, y=_NUMBER, z=_NUMBER)
_POINT3 = _object("foxglove.Point3", ("x", "y", "z"), x=_NUMBER, y=_NUMBER, z=_NUMBER)
_QUATERNION = _object("foxglove.Quaternion", ("x", "y", "z", "w"), x=_NUMBER, y=_NUMBER, z=_NUMBER, w=_NUMBER)
_POSE = _object("foxglove.Pose", ("position", "orientation"), position=_VECTOR3, orientation=_QUATERNION)
_COLOR = _object("foxglove.Color", ("r", "g", "b", "a"), r=_NUMBER, g=_NUMBER, b=_NUMBER, a=_NUMBER)
_FIELD = _object("foxglove.PackedElementField", ("name", "offset", "type"), name=_STRING,
                 offset={"type": "integer", "minimum": 0},
                 type={"title": "foxglove.NumericType", "type": "integer", "minimum": 0, "maximum": 8})
_BYTES: dict[str, Any] = {"type": "string", "contentEncoding": "base64"}

_LINE = _object("foxglove.LinePrimitive", ("type", "pose", "thickness", "scale_invariant", "points", "color"),
                type={"title": "foxglove.LineType", "type": "integer", "minimum": 0, "maximum": 2},
                pose=_POSE, thickness=_NUMBER, scale_invariant=_BOOLEAN, points=_array(_POINT3), color=_COLOR,
                colors=_array(_COLOR), indices=_array({"type": "integer", "minimum": 0}))
_CUBE = _object("foxglove.CubePrimitive", ("pose", "size", "color"), pose=_POSE, size=_VECTOR3, color=_COLOR)
_CYLINDER = _object("foxglove.CylinderPrimitive", ("pose", "size", "bottom_scale", "top_scale", "color"),
                    pose=_POSE, size=_VECTOR3, bottom_scale=_NUMBER, top_scale=_NUMBER, color=_COLOR)
_TEXT = _object("foxglove.TextPrimitive", ("pose", "billboard", "font_size", "scale_invariant", "color", "text"),
                pose=_POSE, billboard=_BOOLEAN, font_size=_NUMBER, scale_invariant=_BOOLEAN, color=_COLOR,
                text=_STRING)
_KEY_VALUE = _object("foxglove.KeyValuePair", ("key", "value"), key=_STRING, value=_STRING)
_ENTITY = _object("foxglove.SceneEntity", ("timestamp", "frame_id", "id", "lifetime", "frame_locked"),
                  timestamp=_TIME, frame_id=_STRING, id=_STRING, lifetime=_DURATION, frame_locked=_BOOLEAN,
                  metadata=_array(_KEY_VALUE), arrows=_array({"type": "object"}), cubes=_array(_CUBE),
                  spheres=_array({"type": "object"}), cylinders=_array(_CYLINDER), lines=_array(_LINE),
                  triangles=_array({"type": "object"}), texts=_array(_TEXT), models=_array({"type": "object"}))
_DELETION = _object("foxglove.SceneEntityDeletion", ("timestamp", "type", "id"), timestamp=_TIME,
                    type={"type": "integer", "minimum": 0, "maximum": 1}, id=_STRING)

GRID_SCHEMA = _object("foxglove.Grid", ("timestamp", "frame_id", "pose", "column_count", "cell_size", "row_stride",
                                        "cell_stride", "fields", "data"),
                      timestamp=_TIME, frame_id=_STRING, pose=_POSE, column_count=_INTEGER, cell_size=_VECTOR2,
                      row_stride=_INTEGER, cell_stride=_INTEGER, fields=_array(_FIELD), data=_BYTES)
POINT_CLOUD_SCHEMA = _object("foxglove.PointCloud", ("timestamp", "frame_id", "pose", "point_stride", "fields",
                                                     "data"),
                             timestamp=_TIME, frame_id=_STRING, pose=_POSE, point_stride=_INTEGER,
                             fields=_array(_FIELD), data=_BYTES)
SCENE_UPDATE_SCHEMA = _object("foxglove.SceneUpdate", ("deletions", "entities"), deletions=_array(_DELETION),
                              entities=_array(_ENTITY))

_JOINTS = {"type": "array", "items": _NUMBER, "minItems": 4, "maxItems": 4,
           "description": "swing [rad], boom, stick, bucket cylinder lengths [m] (rates: per second)"}
_BASE = _object(None, ("x", "y", "z", "yaw"), x=_NUMBER, y=_NUMBER, z=_NUMBER, yaw=_NUMBER, roll=_NUMBER,
                pitch=_NUMBER)
_STATE = _object(None, ("q", "q_rate", "base"), q=_JOINTS, q_rate=_JOINTS, base=_BASE, tip=_array(_NUMBER),
                 moving_base=_BOOLEAN)
_NODE = _object("earthcut.NodeStatus", ("path", "name", "status"), path=_STRING, name=_STRING, type=_STRING,
                status={"type": "string", "enum": ["INVALID", "RUNNING", "SUCCESS", "FAILURE"]}, feedback=_STRING)
_OPTIONAL_NUMBER: dict[str, Any] = {"type": ["number", "null"]}

TREE_SCHEMA = _object("earthcut.TreeStatus", ("timestamp", "tick", "nodes"), timestamp=_TIME, tick=_INTEGER,
                      status=_STRING, nodes=_array(_NODE))
MACHINE_STATE_SCHEMA = _object("earthcut.MachineState", ("timestamp", "measured"), timestamp=_TIME,
                               measured=_STATE, estimate=_STATE, true=_STATE)
COMMAND_SCHEMA = _object("earthcut.MachineCommand", ("timestamp", "velocities"), timestamp=_TIME,
                         velocities=_JOINTS, phase={"type": ["string", "null"]})
HYDRAULICS_SCHEMA = _object(
    "earthcut.Hydraulics", ("timestamp", "pressures_bar", "relief_pressure_bar"), timestamp=_TIME,
    pressures_bar=_array(_array(_NUMBER)), relief_pressure_bar=_NUMBER, pressure_ratio_max=_NUMBER,
    measured_flow_ratio=_NUMBER, measured_power_ratio=_NUMBER, demanded_flow_ratio=_OPTIONAL_NUMBER,
    demanded_power_ratio=_OPTIONAL_NUMBER, demanded_velocity_ratio=_OPTIONAL_NUMBER,
    pump_flow_max_l_min=_NUMBER, power_max_kw=_NUMBER)
TRACKING_SCHEMA = _object("earthcut.TipTracking", ("timestamp", "tip", "reference", "error_m"), timestamp=_TIME,
                          phase=_STRING, tip=_array(_NUMBER), reference=_array(_NUMBER), error_m=_NUMBER)
RECORD_SCHEMA = _object("earthcut.Record", ("timestamp",), timestamp=_TIME)  # cycles, inspections, faults


@dataclass(frozen=True)
class Topic:
    name: str
    schema: dict[str, Any]
    description: str


TOPICS: tuple[Topic, ...] = (
    Topic("/tree", TREE_SCHEMA, "every node's path, name, type, status and feedback, one message per tick"),
    Topic("/machine/state", MACHINE_STATE_SCHEMA, "joints, base pose and tip: measured, estimated, true (sim)"),
    Topic("/machine/command", COMMAND_SCHEMA, "the velocities last commanded, each tick"),
    Topic("/hydraulics", HYDRAULICS_SCHEMA, "measured pressures, flow and power against the machine's limits"),
    Topic("/map/elevation", GRID_SCHEMA, "the mapping plugin's elevation estimate (m), decimated in time"),
    Topic("/map/error", GRID_SCHEMA, "the map minus the target (m; positive: soil left), with /map/elevation"),
    Topic("/lidar/points", POINT_CLOUD_SCHEMA, "the LiDAR scans of a tick in the site frame, decimated"),
    Topic("/plan/tip_path", SCENE_UPDATE_SCHEMA, "each cycle plan's tip path, one line per phase"),
    Topic("/tracking/tip", SCENE_UPDATE_SCHEMA, "the tip's path as measured over the cycle under way"),
    Topic("/tracking/error", TRACKING_SCHEMA, "the tip against the phase's reference, each tracked tick"),
    Topic("/site", SCENE_UPDATE_SCHEMA, "ROI, dump site, base locations (crawler footprints) and the machine"),
    Topic("/cycles", RECORD_SCHEMA, "each dig cycle's record (report.json's cycles.list), when it ends"),
    Topic("/inspections", RECORD_SCHEMA, "each inspection's record, when it ends"),
    Topic("/faults", RECORD_SCHEMA, "each backend fault, when it is raised"),
)


# ----------------------------------------------------------------------------- message pieces


def stamp(t: float) -> dict[str, int]:
    """Machine time as Foxglove's ``time`` (negative times clamp to zero)."""
    ns = max(int(round(t * 1e9)), 0)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def nanoseconds(t: float) -> int:
    return max(int(round(t * 1e9)), 0)


def plain(value: Any) -> Any:
    """JSON-ready: numpy to Python, NaN and infinities to None (JSON has neither)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    return str(value)


def number(value: Any, digits: int = 4) -> float | None:
    """A rounded float (NaN and infinities: None)."""
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


def floats(values: Any, digits: int = 5) -> list[float | None]:
    """A short list of rounded floats (NaN and infinities: None)."""
    return [round(v, digits) if math.isfinite(v) else None for v in np.asarray(values, dtype=float).ravel().tolist()]


def base_dict(base: BasePose) -> dict[str, float]:
    return {"x": round(base.x, 4), "y": round(base.y, 4), "z": round(base.z, 4), "yaw": round(base.yaw, 5),
            "roll": round(base.roll, 5), "pitch": round(base.pitch, 5)}


def _quaternion_yaw(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": float(x), "y": float(y), "z": float(z)}, "orientation": _quaternion_yaw(yaw)}


def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


def line(points: FloatArray, rgba: dict[str, float], *, loop: bool = False, thickness: float = 0.05) -> dict[str, Any]:
    """A ``foxglove.LinePrimitive`` through site points (N, 3)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return {"type": LINE_LOOP if loop else LINE_STRIP, "pose": pose(), "thickness": thickness,
            "scale_invariant": False, "points": [{"x": round(x, 3), "y": round(y, 3), "z": round(z, 3)}
                                                 for x, y, z in pts.tolist()],
            "color": rgba, "colors": [], "indices": []}


def text(label: str, x: float, y: float, z: float, rgba: dict[str, float], size: float = 0.5) -> dict[str, Any]:
    return {"pose": pose(x, y, z), "billboard": True, "font_size": size, "scale_invariant": False, "color": rgba,
            "text": label}


def entity(t: float, id_: str, *, lines: Sequence[dict[str, Any]] = (), cubes: Sequence[dict[str, Any]] = (),
           cylinders: Sequence[dict[str, Any]] = (), texts: Sequence[dict[str, Any]] = (),
           metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` in the site frame that stays until replaced (same ``id``)."""
    return {"timestamp": stamp(t), "frame_id": FRAME, "id": id_, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False, "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
            "arrows": [], "cubes": list(cubes), "spheres": [], "cylinders": list(cylinders), "lines": list(lines),
            "triangles": [], "texts": list(texts), "models": []}


def scene(entities: Sequence[dict[str, Any]]) -> dict[str, Any]:
    return {"deletions": [], "entities": list(entities)}


def grid_message(t: float, grid: GridSpec, values: FloatArray, field: str) -> dict[str, Any]:
    """A ``foxglove.Grid`` of one float32 field over ``grid`` (rows along y; NaN where unknown)."""
    ny, nx = grid.shape
    data = np.ascontiguousarray(np.asarray(values, dtype="<f4").reshape(ny, nx))
    return {"timestamp": stamp(t), "frame_id": FRAME, "pose": pose(grid.origin[0], grid.origin[1], 0.0),
            "column_count": int(nx), "cell_size": {"x": float(grid.cell), "y": float(grid.cell)},
            "row_stride": int(4 * nx), "cell_stride": 4,
            "fields": [{"name": field, "offset": 0, "type": FLOAT32}],
            "data": base64.b64encode(data.tobytes()).decode("ascii")}


def decode_grid(message: dict[str, Any]) -> tuple[GridSpec, FloatArray]:
    """The grid and values of a :func:`grid_message` (for readers and tests)."""
    nx = int(message["column_count"])
    values = np.frombuffer(base64.b64decode(message["data"]), dtype="<f4").astype(float)
    ny = values.size // nx if nx else 0
    position = message["pose"]["position"]
    grid = GridSpec((position["x"], position["y"]), float(message["cell_size"]["x"]), (ny, nx))
    return grid, values.reshape(ny, nx)


def points_message(t: float, points: FloatArray) -> dict[str, Any]:
    """A ``foxglove.PointCloud`` of site points (N, 3) as float32 x, y, z."""
    data = np.ascontiguousarray(np.asarray(points, dtype="<f4").reshape(-1, 3))
    return {"timestamp": stamp(t), "frame_id": FRAME, "pose": pose(), "point_stride": 12,
            "fields": [{"name": "x", "offset": 0, "type": FLOAT32}, {"name": "y", "offset": 4, "type": FLOAT32},
                       {"name": "z", "offset": 8, "type": FLOAT32}],
            "data": base64.b64encode(data.tobytes()).decode("ascii")}


def decode_points(message: dict[str, Any]) -> FloatArray:
    return np.frombuffer(base64.b64decode(message["data"]), dtype="<f4").astype(float).reshape(-1, 3)


#: colours of the plan's phases on /plan/tip_path
PHASE_COLOURS = {"approach": color(0.6, 0.6, 0.6), "cut": color(0.9, 0.3, 0.1), "lift": color(0.2, 0.7, 0.2),
                 "convey": color(0.2, 0.4, 0.9), "dump": color(0.7, 0.3, 0.8)}
