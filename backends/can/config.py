"""``CanBackend``'s settings (the mission's ``backend:`` section when ``kind: can``).

Apart from the backend so that checking a mission loads them alone: this module imports
pydantic, not python-can or cantools. The entry point ``can`` in ``earthcut.backends.config``
names :class:`CanConfig`; :mod:`.backend` re-exports it.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field

from earthcut.backends.base import BackendConfig

#: the bus's bit rate [bit/s] (docs/can-protocol.md)
BITRATE = 250_000


class CanConfig(BackendConfig):
    """``CanBackend.Config``: the mission's ``backend:`` section when ``kind: can``."""

    interface: str = Field("socketcand", description="python-can interface: socketcan (a machine), socketcand "
                                                     "(the emulator's hub, the default), virtual, ...")
    channel: str = Field("earthcut", description="python-can channel (socketcan: can0)")
    bitrate: int = Field(BITRATE, description="[bit/s]")
    bus_options: dict[str, Any] = Field(default_factory=lambda: {"host": "127.0.0.1", "port": 29536},
                                        description="further python-can Bus arguments (socketcand: host, port)")
    sensor_stream: str | None = Field("127.0.0.1:29537", description="host:port of the emulator's LiDAR/camera "
                                      "stream (None: no LiDAR or camera, or their drivers given in code)")
    valve_table: str | None = Field(None, description="valve calibration table (default: the shipped HX300 table)")
    dry_run: bool = Field(False, description="compute and log every command, valves held neutral")
    freshness_s: Annotated[float, Field(gt=0, le=1)] = Field(
        0.05, description="the control loop may be away from advance() this long before commands go neutral [s]")
    deadline_periods: Annotated[float, Field(ge=1.5, le=20)] = Field(3.0, description="input deadline in periods")
    arming_timeout_s: Annotated[float, Field(gt=0, le=30)] = Field(2.0, description="[s]")
    io_stall_s: Annotated[float, Field(gt=0, le=5)] = Field(
        0.1, description="the I/O thread's cycle may be this late before it is a fault [s]")
    error_frames_per_s: Annotated[float, Field(ge=0)] = Field(5.0, description="error frames tolerated per second")
    log_format: Literal["blf", "asc"] = Field("blf", description="frame log format")
    mission_id: Annotated[int, Field(ge=0, le=65535)] = 0
    time_scale: Annotated[float, Field(gt=0, le=1)] = Field(
        1.0, description="machine seconds per wall second: 1 on a machine; below 1 an emulated machine in slow "
                         "motion (earthcut emulate --time-scale, the same value)")



__all__ = ["BITRATE", "CanConfig"]
