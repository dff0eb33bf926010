"""CAN benchmark: frame codec cost, the I/O thread's command rate and jitter, and fault-to-neutral time.

Figures (median over repeats; ``_p99`` the 99th percentile):

* ``can.encode_us``, ``can.decode_us`` — one valve-command frame encoded (counter, CRC)
  and one IMU frame decoded with every check (length, CRC, ranges), per frame, wall
  clock;
* ``can.command_rate_hz``, ``can.command_jitter_p99_ms`` — the backend's I/O thread
  sending on python-can's ``virtual`` bus for a few seconds of wall time: the rate of
  VALVE_CMD_1 frames as a listener receives them and the 99th percentile of
  ``|period - 10 ms|`` (``can.command_gap_max_ms`` the longest gap: this VM stalls now
  and then);
* ``can.fault_to_neutral_ms`` — machine time from a fault injected by the emulator (a
  dropped, frozen, corrupted or out-of-range sensor frame, a dead sensor, lost valve
  commands) to the valves really being neutral, over runs at different phases, on the
  lockstep rig; ``can.fault_to_neutral_max_ms`` the worst.
"""

from __future__ import annotations

import math
import time

import can
import numpy as np

from earthcut.backends.can.backend import CanBackend
from earthcut.backends.can.codec import Codec
from earthcut.backends.can.injection import Injection
from earthcut.backends.can.rig import lockstep_rig
from earthcut.backends.sim import scenarios
from earthcut.backends.sim.backend import SimBackend
from earthcut.bench import timed
from earthcut.model import load_machine
from earthcut.model.messages import ActuatorCommand

MOVING = np.array([0.2, 0.05, -0.1, 0.15])
#: (kind, frames, direction) of the faults whose time to neutral is measured
FAULTS = [("drop", ("IMU_BOOM",), "tx"), ("freeze", ("SWING",), "tx"), ("corrupt", ("PRESSURE_2",), "tx"),
          ("out_of_range", ("IMU_STICK",), "tx"), ("dead_sensor", ("IMU_BUCKET",), "tx"),
          ("drop", ("VALVE_CMD_2",), "rx")]


def _codec_figures(repeats: int) -> dict[str, float]:
    codec = Codec()
    batch = 1000
    signals = {"BoomUp": 12.34, "BoomDown": 0.0, "StickIn": 0.0, "StickOut": 20.5, "Mode": 1}
    imu = codec.encode("IMU_BOOM", {"Pitch": 31.5, "Roll": 0.2, "PitchRate": -4.0, "Status": 0}, 3)
    enc_med, enc_p99, _ = timed(lambda: [codec.encode("VALVE_CMD_1", signals, k) for k in range(batch)], repeats)
    dec_med, dec_p99, _ = timed(lambda: [codec.decode(imu) for _ in range(batch)], repeats)
    return {"can.encode_us": enc_med, "can.encode_us_p99": enc_p99,  # ms per 1000 frames = us per frame
            "can.decode_us": dec_med, "can.decode_us_p99": dec_p99}


def _rate_figures(seconds: float, repeats: int) -> dict[str, float]:
    """The real I/O thread on the wall clock, with a listener on the same virtual channel."""
    machine = load_machine()
    codec = Codec()
    valve_id = codec.frame_id("VALVE_CMD_1")
    rates, periods, gaps = [], [], []
    for r in range(repeats):
        channel = f"bench-rate-{r}"
        exec_bus, listener = (can.Bus(interface="virtual", channel=channel) for _ in range(2))
        backend = CanBackend(machine, scenarios.flat_site(), {"arming_timeout_s": 0.05, "sensor_stream": None},
                             bus=exec_bus)
        backend.start()  # nobody arms it: neutral frames at 100 Hz all the same
        stamps = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = listener.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id == valve_id:
                stamps.append(msg.timestamp)
        backend.close()
        exec_bus.shutdown()
        listener.shutdown()
        d = np.diff(stamps)
        rates.append((len(stamps) - 1) / (stamps[-1] - stamps[0]))
        periods.extend(np.abs(d - 0.01) * 1e3)
        gaps.append(d.max() * 1e3)
    return {"can.command_rate_hz": float(np.median(rates)),
            "can.command_jitter_p99_ms": float(np.percentile(periods, 99)),
            "can.command_jitter_median_ms": float(np.median(periods)),
            "can.command_gap_max_ms": float(max(gaps))}


def _fault_figures(runs_per_fault: int) -> dict[str, float]:
    machine = load_machine()
    site = scenarios.flat_site()
    delays = []
    for kind, frames, direction in FAULTS:
        for k in range(runs_per_fault):
            sim = SimBackend(machine, site, scenarios.quiet(noise_scale=1.0, repose_rate=0.0), seed=k)
            sim.start()
            sim.place_arm(machine.kinematics.ik_one(7.0, 2.0, math.radians(-90.0)))
            rig = lockstep_rig(machine, site, sim)
            backend = rig.backend
            backend.start()
            for _ in range(30 + 7 * k):  # a different phase of the frames' cycles for each run
                backend.command(ActuatorCommand(backend.now(), MOVING, 0.2))
                backend.advance(0.01)
            t0 = rig.emulator.now()
            rig.emulator.add(Injection(kind=kind, frames=frames, at_s=t0, direction=direction))
            while rig.emulator.applied.any() and rig.emulator.now() < t0 + 1.0:
                backend.command(ActuatorCommand(backend.now(), MOVING, 0.2))
                backend.advance(0.01)
            delays.append((rig.emulator.now() - t0) * 1e3)
            rig.close()
    return {"can.fault_to_neutral_ms": float(np.median(delays)),
            "can.fault_to_neutral_p99_ms": float(np.percentile(delays, 99)),
            "can.fault_to_neutral_max_ms": float(np.max(delays))}


def run(quick: bool = False) -> dict[str, float]:
    figures: dict[str, float] = {}
    figures.update(_codec_figures(5 if quick else 20))
    figures.update(_rate_figures(1.0 if quick else 3.0, 2 if quick else 3))
    figures.update(_fault_figures(2 if quick else 5))
    return figures
