"""Between processes: the socketcand-compatible loopback hub, and ``earthcut emulate`` in its own process."""

from __future__ import annotations

import time

import can
import pytest

from can_rig import boom_rise
from earthcut.backends.can import faults as F
from earthcut.backends.can.backend import CanBackend
from earthcut.backends.can.codec import Codec
from earthcut.backends.can.hub import SocketcandHub
from earthcut.backends.can.protocol import VcState


def test_hub_relays_frames_to_the_other_clients_only():
    hub = SocketcandHub(port=0).start()
    buses = [can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="earthcut") for _ in range(3)]
    other = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="elsewhere")
    try:
        msg = Codec().encode("SWING", {"Angle": 12.5, "Rate": -3.0, "Status": 0}, 7)
        buses[0].send(msg)
        for bus in buses[1:]:
            got = bus.recv(2.0)
            assert got is not None and got.arbitration_id == msg.arbitration_id and got.is_extended_id
            assert bytes(got.data) == bytes(msg.data)
        assert buses[0].recv(0.2) is None and other.recv(0.2) is None  # not echoed, not across channels
    finally:
        for bus in (*buses, other):
            bus.shutdown()
        hub.stop()


def test_hub_binds_loopback_only():
    with pytest.raises(ValueError):
        SocketcandHub(host="0.0.0.0", port=0)


@pytest.mark.slow
def test_backend_against_the_emulator_in_its_own_process():
    from earthcut.executive.emulate import EmulatorProcess
    from earthcut.executive.mission import load_mission
    from earthcut.executive.mission.runtime import site_setup

    mission = load_mission("missions/quick.yaml")
    emulator = EmulatorProcess(mission.path)
    config = {**emulator.backend_config(), "deadline_periods": 10.0}  # the emulator's LiDARs hold its loop
    backend = CanBackend(mission.machine, site_setup(mission), config)
    listener = can.Bus(interface="socketcand", host=emulator.can_host, port=emulator.can_port, channel="earthcut")
    try:
        backend.start()
        assert backend.io.expect_armed, backend.faults()
        assert boom_rise(backend) > 0.02, backend.faults()  # the boom rose, over the loopback
        assert backend.lidar_scans()  # LiDAR revolutions over the sensor stream
        assert backend.true_state().q[1] == pytest.approx(backend.state().q[1], abs=0.01)  # truth side channel
        assert not backend.faults()
        # the executive's I/O stops (as a paused interpreter would): the controller's watchdog ends it
        backend._thread.stop()
        codec, status_id = Codec(), Codec().frame_id("VC_STATUS")
        end, state = time.monotonic() + 2.0, None
        while time.monotonic() < end and state != VcState.TIMEOUT:
            msg = listener.recv(0.5)
            if msg is not None and msg.arbitration_id == status_id:
                state = VcState(int(codec.decode(msg)[1]["State"]))
        assert state == VcState.TIMEOUT
        backend.advance(0.1)
        assert any(f.code == F.FAULT_CAN_IO_STALL for f in backend.faults())
    finally:
        backend.close()
        listener.shutdown()
        emulator.stop()


def test_a_client_joins_a_busy_bus():
    """python-can's socketcand client takes its "< ok >" in one read: frames streaming on the bus must not arrive
    in the same read (it refused the bus with "Expected '< ok >' got: '< ok >< frame ...'" on a loaded host)."""
    import threading

    hub = SocketcandHub(port=0).start()
    sender = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="earthcut")
    msg = Codec().encode("SWING", {"Angle": 12.5, "Rate": -3.0, "Status": 0}, 7)
    stop = threading.Event()

    def flood():
        while not stop.is_set():
            sender.send(msg)

    thread = threading.Thread(target=flood, daemon=True)
    thread.start()
    try:
        for _ in range(10):
            bus = can.Bus(interface="socketcand", host=hub.host, port=hub.port, channel="earthcut")
            try:
                got = bus.recv(2.0)
                assert got is not None and got.arbitration_id == msg.arbitration_id
            finally:
                bus.shutdown()
    finally:
        stop.set()
        thread.join(2.0)
        sender.shutdown()
        hub.stop()
