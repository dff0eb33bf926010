"""The CAN protocol: the DBC as documented, round trips of every frame, CRC over data and id, counters, ranges."""

from __future__ import annotations

import cantools.j1939
import numpy as np
import pytest
from crccheck.crc import Crc8SaeJ1850

from earthcut.backends.can.codec import (AliveCounter, Codec, FrameError, bus_load, crc8, frame_bits)
from earthcut.backends.can.protocol import pilot_from_signals, pilot_signals


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec()


def random_values(codec: Codec, name: str, rng: np.random.Generator) -> dict[str, float]:
    """In-range values of every payload signal, on the signal's own quantisation grid."""
    message = codec.db.get_message_by_name(name)
    values = {}
    for s in message.signals:
        if s.name in ("Counter", "CRC"):
            continue
        lo, hi = float(s.minimum), float(s.maximum)
        steps = int(round((hi - lo) / s.scale))
        values[s.name] = lo + int(rng.integers(0, steps + 1)) * s.scale
    return values


def test_frames_are_j1939_proprietary_b_at_250_kbit(codec):
    for spec in codec.specs.values():
        message = codec.db.get_message_by_name(spec.name)
        assert message.is_extended_frame and message.length == 8 and message.protocol == "j1939"
        unpacked = cantools.j1939.frame_id_unpack(spec.frame_id)
        pgn = (unpacked.pdu_format << 8) | unpacked.pdu_specific
        assert 0xFF00 <= pgn <= 0xFFFF, spec.name
        assert spec.period > 0
    assert codec.specs["VALVE_CMD_1"].period == codec.specs["VALVE_CMD_2"].period == 0.01  # 100 Hz
    prio = {n: cantools.j1939.frame_id_unpack(codec.frame_id(n)).priority
            for n in ("HEARTBEAT", "VALVE_CMD_1", "PRESSURE_1")}
    assert prio["HEARTBEAT"] < prio["VALVE_CMD_1"] < prio["PRESSURE_1"]  # lower number wins arbitration


@pytest.mark.parametrize("name", sorted(Codec().specs))
def test_every_frame_round_trips(codec, name):
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    for counter in range(20):
        values = random_values(codec, name, rng)
        msg = codec.encode(name, values, counter)
        spec, decoded, got_counter = codec.decode(msg)
        assert spec.name == name and got_counter == counter % 16
        for key, value in values.items():
            assert decoded[key] == pytest.approx(value, abs=1e-9), key


def test_crc_is_sae_j1850_over_id_and_data(codec):
    msg = codec.encode("HEARTBEAT", {"State": 1, "EstopRequest": 0, "DryRun": 0, "MissionId": 7}, 3)
    assert msg.data[7] == Crc8SaeJ1850.calc(msg.arbitration_id.to_bytes(4, "little") + bytes(msg.data[:7]))
    # the CRC check value of the standard: "123456789" -> 0x4B
    assert Crc8SaeJ1850.calc(b"123456789") == 0x4B
    assert crc8(0, b"") != crc8(1, b"")


def test_the_same_payload_under_another_id_fails_its_crc(codec):
    """A frame copied under another id (a gateway mix-up) is caught by the data id in the CRC."""
    imu = codec.encode("IMU_BOOM", {"Pitch": 10.0, "Roll": 0.0, "PitchRate": 1.0, "Status": 0}, 1)
    moved = imu.__class__(arbitration_id=codec.frame_id("IMU_STICK"), is_extended_id=True, data=imu.data)
    with pytest.raises(FrameError) as info:
        codec.decode(moved)
    assert info.value.reason == "bad_crc"


def test_every_single_bit_flip_is_detected(codec):
    msg = codec.encode("VALVE_CMD_1", {"BoomUp": 12.5, "BoomDown": 0, "StickIn": 0, "StickOut": 33.3, "Mode": 1}, 9)
    for byte in range(8):
        for bit in range(8):
            data = bytearray(msg.data)
            data[byte] ^= 1 << bit
            with pytest.raises(FrameError):
                codec.decode(msg.__class__(arbitration_id=msg.arbitration_id, is_extended_id=True, data=data))


def test_out_of_range_values_with_a_valid_crc_are_rejected(codec):
    """cantools decodes 40.95 bar from a 12-bit 0xFFF without complaint; the codec does not accept it."""
    message = codec.db.get_message_by_name("VALVE_CMD_1")
    data = bytearray(message.encode({"BoomUp": 40.95, "BoomDown": 0, "StickIn": 0, "StickOut": 0, "Mode": 1,
                                     "Counter": 1, "CRC": 0}, strict=False))
    assert message.decode(bytes(data))["BoomUp"] == pytest.approx(40.95)  # cantools itself does not range-check
    data[7] = crc8(message.frame_id, data[:7])
    with pytest.raises(FrameError) as info:
        codec.decode(msg_of(message.frame_id, data))
    assert info.value.reason == "out_of_range"
    with pytest.raises(Exception):  # and encoding refuses it
        codec.encode("VALVE_CMD_1", {"BoomUp": 41.0, "BoomDown": 0, "StickIn": 0, "StickOut": 0, "Mode": 1}, 0)


def msg_of(frame_id: int, data, extended: bool = True):
    import can

    return can.Message(arbitration_id=frame_id, is_extended_id=extended, data=data)


def test_short_frames_standard_ids_and_unknown_ids_are_rejected(codec):
    msg = codec.encode("SWING", {"Angle": 1.0, "Rate": 0.0, "Status": 0}, 0)
    reasons = []
    for bad in (msg_of(msg.arbitration_id, msg.data[:7]), msg_of(msg.arbitration_id, msg.data, extended=False),
                msg_of(0x1234567, msg.data)):
        with pytest.raises(FrameError) as info:
            codec.decode(bad)
        reasons.append(info.value.reason)
    assert reasons == ["bad_length", "not_extended", "unknown_id"]


def test_alive_counter_must_advance():
    alive = AliveCounter()
    assert alive.accept(1, 14)  # the first is taken
    assert alive.accept(1, 15) and alive.accept(1, 0)  # +1, wrapping at 16
    assert not alive.accept(1, 0)  # frozen
    assert alive.accept(1, 2)  # one lost: accepted
    assert not alive.accept(1, 6)  # three lost: rejected ...
    assert alive.accept(1, 7)  # ... and the next one is good again
    assert alive.accept(2, 5)  # per id


def test_pilot_signals_round_trip_to_the_frame_grid():
    pilot = np.array([[0.0, 12.345], [40.0, 0.0], [7.77, 0.0], [0.0, 0.004]])
    back = pilot_from_signals(pilot_signals(pilot))
    np.testing.assert_allclose(back, np.round(pilot, 2))


def test_bus_load_as_documented(codec):
    """docs/can-protocol.md states these figures; 970 frames/s of 8 bytes at 250 kbit/s."""
    assert frame_bits(8, "none") == 131 and frame_bits(8, "worst") == 160
    frames_per_s = sum(1 / s.period for s in codec.specs.values())
    assert frames_per_s == pytest.approx(890.0)
    assert bus_load(codec, stuffing="none") == pytest.approx(890 * 131 / 250e3)
    assert bus_load(codec, stuffing="worst") < 0.6
