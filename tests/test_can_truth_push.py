"""The emulator pushes the simulator's true joint state over the sensor stream; the backend reads it without asking.

A fake simulator behind a real ``SensorStreamServer`` on the loopback, a real ``StreamSensors``
client: once the first pushed state has arrived, ``true_state()`` answers from it (no ``truth?``
request reaches the emulator), and the server pushes one state per ``TRUTH_PERIOD_S`` of machine
time however often it is called. Before any push the client still asks.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from earthcut.backends.can.sensor_stream import TRUTH_PERIOD_S, SensorStreamServer, StreamSensors
from earthcut.model.frames import BasePose
from earthcut.model.messages import MachineState


@dataclass
class FakeSim:
    """Only what the stream's truth needs: a true state whose time the test sets."""

    time: float = 0.0
    asked: list[float] = field(default_factory=list)

    def true_state(self) -> MachineState:
        return MachineState(time=self.time, q=np.array([self.time, 1.0, 2.0, 3.0]), q_rate=np.zeros(4),
                            pressures=np.zeros(8), base=BasePose(0.0, 0.0, 0.0, 0.0), moving_base=False)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(condition, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline
        time.sleep(0.005)


@pytest.fixture
def stream():
    sim = FakeSim()
    server = SensorStreamServer(sim, port=free_port())
    client = StreamSensors(port=server.port, request_timeout=2.0)
    wait_for(lambda: server._client is not None)
    yield sim, server, client
    client.close()
    server.close()


def test_the_pushed_state_answers_without_a_round_trip(stream):
    sim, server, client = stream
    sim.time = 1.0
    server.publish_truth()
    wait_for(lambda: client._pushed_truth is not None)
    state = client.true_state()
    assert state.q[0] == pytest.approx(1.0)
    time.sleep(0.05)
    assert server._requests.empty()  # nothing was asked of the emulator


def test_one_state_per_period_of_machine_time(stream):
    sim, server, client = stream
    sent = []
    send = server._truth

    def recorded(to, terrain, pushed=False):
        sent.append((sim.time, terrain, pushed))
        send(to, terrain, pushed)

    server._truth = recorded
    for k in range(50):  # 0.5 s of emulator steps of 10 ms, each followed by a publish
        sim.time = 2.0 + 0.01 * k
        server.publish_truth()
    times = np.array([t for t, terrain, pushed in sent])
    assert all(pushed and not terrain for _, terrain, pushed in sent)
    assert len(times) == pytest.approx(0.5 / TRUTH_PERIOD_S, abs=1)
    assert np.all(np.diff(times) >= TRUTH_PERIOD_S - 1e-6) and np.all(np.diff(times) <= TRUTH_PERIOD_S + 0.01 + 1e-6)
    wait_for(lambda: client._pushed_truth is not None and client._pushed_truth[0]["time"] == times[-1])
    assert client.true_state().q[0] == pytest.approx(times[-1])  # the latest pushed


def test_before_any_push_the_client_asks(stream):
    sim, server, client = stream
    sim.time = 3.0
    answers = []

    def serve():  # the emulator's loop: answer requests between its steps
        while not answers:
            server.service()
            time.sleep(0.002)

    worker = threading.Thread(target=serve, daemon=True)
    worker.start()
    answers.append(client.true_state())
    worker.join(2.0)
    assert answers[0] is not None and answers[0].q[0] == pytest.approx(3.0)
