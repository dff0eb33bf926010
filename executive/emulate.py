"""``earthcut emulate MISSION``: the excavator of a mission, emulated behind CAN, in its own process.

Builds the mission's site in the simulator (its ``backend:`` section when that is the
simulator's, the simulator's defaults otherwise), puts the CAN emulator in front of it
(valve controller, sensors, travel controller: ``backends/can/emulator.py``) on a
socketcand-compatible hub bound to 127.0.0.1, and the LiDARs, camera and truth on the
loopback sensor stream. Steps paced by the wall clock until SIGINT or SIGTERM, so a
pause of the executive's interpreter is seen by the controller's watchdog as it would
be on a machine. The first line on stdout says where to connect:

    earthcut emulate: quick ready: can socketcand 127.0.0.1:29536 channel earthcut; sensors 127.0.0.1:29537
"""

from __future__ import annotations

import logging
import signal
import sys
import threading
from pathlib import Path

#: the line's start a parent process waits for
READY = "earthcut emulate:"


def emulate(path: str | Path, *, port: int, sensor_port: int, seed: int = 0, duration: float | None = None,
            time_scale: float = 1.0) -> int:
    import can

    from earthcut.backends.can.emulator import Emulator
    from earthcut.backends.can.hub import SocketcandHub
    from earthcut.backends.can.sensor_stream import SensorStreamServer
    from earthcut.backends.sim.backend import SimBackend
    from earthcut.backends.sim.config import SimConfig

    from .mission import load_mission
    from .mission.runtime import site_setup

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)  # split TCP reads: not news
    mission = load_mission(path)
    config = mission.backend.config if mission.backend.name == "sim" else SimConfig()
    sim = SimBackend(mission.machine, site_setup(mission), config, seed)
    sim.start()
    hub = SocketcandHub(port=port).start()
    bus = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="earthcut")
    emulator = Emulator(sim, bus, seed=seed)
    stream = SensorStreamServer(sim, port=sensor_port)
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda *_: stop.set())

    def after_step() -> None:
        for scan in emulator.sensors.scans():
            stream.publish(scan)
        stream.publish_truth()
        stream.service()

    print(f"{READY} {mission.name} ready: can socketcand {hub.host}:{hub.port} channel earthcut; "
          f"sensors {stream.host}:{stream.port}; time scale {time_scale:g}", flush=True)
    try:
        emulator.run_realtime(duration, stop=stop, after_step=after_step, time_scale=time_scale)
    finally:
        stream.close()
        bus.shutdown()
        hub.stop()
        sim.close()
    print(f"{READY} {mission.name} stopped at {emulator.now():.1f} s of machine time "
          f"(controller {emulator.controller.state.name.lower()})", file=sys.stderr, flush=True)
    return 0


def emulator_config(host: str, port: int, sensors: str, time_scale: float) -> dict[str, object]:
    """The CAN backend's settings for an emulator at these addresses.

    Deadlines of 10 periods, not 3: the emulator's simulator holds its loop for tens of ms
    while it casts a LiDAR revolution, which a machine's own sensors never do.
    """
    return {"interface": "socketcand", "channel": "earthcut", "deadline_periods": 10.0, "time_scale": time_scale,
            "bus_options": {"host": host, "port": port}, "sensor_stream": sensors}


def attached_config(time_scale: float = 1.0) -> dict[str, object]:
    """Settings for an ``earthcut emulate`` started by hand on its default ports."""
    from earthcut.backends.can.hub import DEFAULT_PORT
    from earthcut.backends.can.sensor_stream import DEFAULT_PORT as SENSOR_PORT

    return emulator_config("127.0.0.1", DEFAULT_PORT, f"127.0.0.1:{SENSOR_PORT}", time_scale)


class EmulatorProcess:
    """``earthcut emulate`` started as a child process for ``earthcut run --emulate``; stopped with SIGTERM."""

    def __init__(self, mission: str | Path, seed: int = 0, timeout: float = 60.0, time_scale: float = 1.0):
        import subprocess

        self.time_scale = time_scale
        cmd = [sys.executable, "-m", "earthcut.executive.cli", "emulate", str(mission), "--port", "0",
               "--sensor-port", "0", "--seed", str(seed), "--time-scale", repr(time_scale)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        line = self._ready_line(timeout)
        # "... ready: can socketcand HOST:PORT channel earthcut; sensors HOST:PORT"
        words = line.replace(";", " ").split()
        self.can_host, can_port = words[words.index("socketcand") + 1].rsplit(":", 1)
        self.sensors = words[words.index("sensors") + 1]
        self.can_port = int(can_port)

    def _ready_line(self, timeout: float) -> str:
        result: list[str] = []
        reader = threading.Thread(target=lambda: result.append(self.proc.stdout.readline()), daemon=True)
        reader.start()
        reader.join(timeout)
        if not result or not result[0].startswith(READY):
            self.stop()
            raise RuntimeError(f"the emulator did not come up within {timeout:.0f} s")
        return result[0].strip()

    def backend_config(self) -> dict[str, object]:
        """The CAN backend's settings that reach this emulator."""
        return emulator_config(self.can_host, self.can_port, self.sensors, self.time_scale)

    def stop(self) -> None:
        import subprocess

        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
