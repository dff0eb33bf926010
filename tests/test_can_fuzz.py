"""100,000 random frames on the backend's bus: nothing crashes, every invalid frame is rejected, every valid one used.

The frames: random ids (the machine's, the executive's, unknown, 11-bit), random
lengths and payloads, a third of them given a correct CRC so that the counter and range
checks get work too, and a few error frames. Which are valid is decided here,
independently of the codec: a CRC-8 SAE J1850 table written in numpy over all frames at
once, cantools for the ranges, the counter rule for the rest.
"""

from __future__ import annotations

import can
import cantools
import numpy as np
import pytest

from earthcut.backends.can.backend import CanBackend
from earthcut.backends.can.protocol import SENSOR_FRAMES
from earthcut.backends.sim import scenarios

from can_rig import StepClock

N = 100_000
DBC = cantools.database.load_file(str(__import__("earthcut.backends.can.codec", fromlist=["DBC_PATH"]).DBC_PATH))


def crc_table() -> np.ndarray:
    table = np.zeros(256, dtype=np.uint8)
    for i in range(256):
        c = i
        for _ in range(8):
            c = ((c << 1) ^ 0x1D) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[i] = c
    return table


def crc8_many(ids: np.ndarray, data: np.ndarray) -> np.ndarray:
    """CRC-8 SAE J1850 (poly 0x1D, init and final xor 0xFF) of id (4 bytes LE) + 7 data bytes, for all rows."""
    table = crc_table()
    stream = np.concatenate([ids.astype("<u4").view(np.uint8).reshape(-1, 4), data[:, :7]], axis=1)
    crc = np.full(len(ids), 0xFF, dtype=np.uint8)
    for k in range(stream.shape[1]):
        crc = table[crc ^ stream[:, k]]
    return crc ^ 0xFF


def test_crc_table_matches_the_codecs():
    from earthcut.backends.can.codec import crc8

    rng = np.random.default_rng(1)
    ids = rng.integers(0, 2**29, 50, dtype=np.uint32)
    data = rng.integers(0, 256, (50, 8), dtype=np.uint8)
    assert list(crc8_many(ids, data)) == [crc8(int(i), bytes(d[:7])) for i, d in zip(ids, data)]


@pytest.mark.parametrize("n", [10_000, pytest.param(N, marks=pytest.mark.slow)])
def test_random_frames_are_survived_and_every_invalid_one_rejected(machine, n):
    rng = np.random.default_rng(2026 + n)
    N = n
    sensor_ids = np.array([DBC.get_message_by_name(n).frame_id for n in SENSOR_FRAMES], dtype=np.uint32)
    other_ids = np.array([m.frame_id for m in DBC.messages if m.name not in SENSOR_FRAMES], dtype=np.uint32)
    kind = rng.choice(4, N, p=[0.8, 0.05, 0.1, 0.05])  # machine's id, executive's id, unknown 29-bit, 11-bit
    ids = np.where(kind == 0, rng.choice(sensor_ids, N), rng.choice(other_ids, N))
    ids = np.where(kind == 2, rng.integers(0, 2**29, N, dtype=np.uint32), ids)
    ids = np.where(kind == 3, rng.integers(0, 2**11, N, dtype=np.uint32), ids)
    extended = kind != 3
    lengths = np.where(rng.random(N) < 0.9, 8, rng.integers(0, 9, N))
    data = rng.integers(0, 256, (N, 8), dtype=np.uint8)
    fix = rng.random(N) < 0.33
    data[fix, 7] = crc8_many(ids[fix], data[fix])
    error = rng.random(N) < 0.001

    # -- what is valid, decided here
    known = np.isin(ids, sensor_ids) & extended & ~error
    crc_ok = crc8_many(ids, data) == data[:, 7]
    candidate = np.flatnonzero(known & (lengths == 8) & crc_ok)
    valid = np.zeros(N, dtype=bool)
    last_counter: dict[int, int] = {}
    last_valid: dict[int, bytes] = {}
    for i in candidate:  # a few thousand: decode, range, counter
        message = DBC.get_message_by_frame_id(int(ids[i]))
        payload = bytes(data[i])
        values = message.decode(payload, decode_choices=False)
        limited = (s for s in message.signals if s.name not in ("Counter", "CRC"))
        if not all(s.minimum <= values[s.name] <= s.maximum for s in limited):
            continue
        counter, previous = int(values["Counter"]), last_counter.get(int(ids[i]))
        last_counter[int(ids[i])] = counter
        if previous is None or 1 <= (counter - previous) % 16 <= 2:
            valid[i] = True
            last_valid[int(ids[i])] = payload
    assert N / 1000 < valid.sum() < 0.1 * N  # the mix exercises both sides

    # -- the backend, with nobody else on the bus (it cannot arm; it must keep listening)
    channel = "fuzz"
    bus, sender = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    clock = StepClock()
    backend = CanBackend(machine, scenarios.flat_site(), {"arming_timeout_s": 0.05, "sensor_stream": None}, bus=bus,
                         clock=clock)
    backend.start()
    rows = data.tolist()
    for start in range(0, N, 2000):
        for i in range(start, min(start + 2000, N)):
            n = int(lengths[i])
            sender.send(can.Message(arbitration_id=int(ids[i]), is_extended_id=bool(extended[i]), dlc=n,
                                    data=rows[i][:n], is_error_frame=bool(error[i])))
        clock.wait_until(clock.now() + 0.01)  # one I/O cycle drains them
    io = backend.io
    assert io.received == N
    assert io.accepted == int(valid.sum())
    assert io.ignored == int((~np.isin(ids, sensor_ids) & ~error).sum())  # (no 11-bit id is a machine's id)
    assert io.ignored + sum(io.rejected.values()) + io.accepted + int(error.sum()) == N
    for frame_id, payload in last_valid.items():  # what the decoder holds is the last valid frame of each
        name = DBC.get_message_by_frame_id(frame_id).name
        expected = DBC.get_message_by_frame_id(frame_id).decode(payload, decode_choices=False)
        assert io.decoder.values[name] == expected, name
    assert backend.estopped and backend.faults()  # it stopped the machine, and said why
    assert len(backend.faults()) < 100  # once per reason and frame, not once per frame
    backend.state()  # and still answers
    backend.close()
    bus.shutdown()
    sender.shutdown()
