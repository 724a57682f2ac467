"""MTData2 codec: every number format round-trips, unknown packets are skipped by size."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imu_driver.driver import DriverConfig, MtiDriver, gyro_from_delta_q
from imu_driver.emulator import delta_q
from imu_driver.mtdata2 import (
    FLOAT32,
    FLOAT64,
    FP1220,
    FP1632,
    MtData2Error,
    UtcTime,
    Xdi,
    codec,
    decode_mtdata2,
    decode_packets,
    encode_mtdata2,
    output_label,
)
from imu_driver.xbus_framing import Frame, Mid

OUTPUT_XDIS = [Xdi.PACKET_COUNTER, Xdi.SAMPLE_TIME_FINE, Xdi.UTC_TIME, Xdi.STATUS_WORD,
               Xdi.DELTA_Q, Xdi.DELTA_V | FP1632, Xdi.RATE_OF_TURN | FLOAT64,
               Xdi.ACCELERATION | FP1220, Xdi.TEMPERATURE, Xdi.GNSS_PVT_DATA]
SIZES = {x: c.size_b for x in OUTPUT_XDIS if (c := codec(x)) is not None}
STEP = {FLOAT32: 1e-6, FP1220: 2.0**-20, FP1632: 2.0**-32, FLOAT64: 1e-15}


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([FLOAT32, FP1220, FP1632, FLOAT64]),
       st.lists(st.floats(-2000, 2000, allow_nan=False), min_size=3, max_size=3),
       st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4))
def test_float_outputs_round_trip_in_every_format(fmt: int, vec: list[float],
                                                 quat: list[float]) -> None:
    payload = encode_mtdata2([(Xdi.RATE_OF_TURN | fmt, vec), (Xdi.DELTA_Q | fmt, quat),
                              (Xdi.TEMPERATURE | fmt, 31.25)])
    got = decode_mtdata2(payload)
    tol = STEP[fmt]
    for a, b in zip(got["rate_of_turn"], vec, strict=True):
        assert abs(a - b) <= tol * max(1.0, abs(b)) + tol
    for a, b in zip(got["delta_q"], quat, strict=True):
        assert abs(a - b) <= tol * 2
    assert got["temperature"] == 31.25


def test_fp1632_negative_values_and_label() -> None:
    payload = encode_mtdata2([(Xdi.VELOCITY_XYZ | 0x4 | FP1632, (-1.5, -0.25, 3.0))])
    (packet,) = decode_packets(payload)
    assert packet.value == (-1.5, -0.25, 3.0)
    assert output_label(packet.xdi) == "velocity_xyz(NorthEastDown,FP1632)"


def test_unknown_packets_are_skipped_by_size() -> None:
    payload = encode_mtdata2([(0x0A50, bytes(200)), (Xdi.PACKET_COUNTER, 9),
                              (0x7777, b"\x01\x02"), (Xdi.SAMPLE_TIME_FINE, 123)])
    assert decode_mtdata2(payload) == {"packet_counter": 9, "sample_time_fine": 123}
    names = [p.name for p in decode_packets(payload)]
    assert names == [None, "packet_counter", None, "sample_time_fine"]


def test_fixed_outputs() -> None:
    utc = UtcTime(121_900_000, 2019, 1, 20, 13, 47, 24, 7)
    payload = encode_mtdata2([(Xdi.UTC_TIME, utc), (Xdi.STATUS_WORD, 0x00481401)])
    got = decode_mtdata2(payload)
    assert got["utc_time"] == utc and got["utc_time"].iso() == "2019-01-20T13:47:24.1219Z"
    assert got["status_word"] == 0x00481401


@pytest.mark.parametrize("payload", [bytes.fromhex("1020"), bytes.fromhex("1020 03 0001"),
                                     bytes.fromhex("1020 04 00010203")])
def test_malformed_payloads_raise_the_codec_error(payload: bytes) -> None:
    with pytest.raises(MtData2Error):
        decode_mtdata2(payload)


def test_delta_q_and_rate_are_consistent() -> None:
    """The emulator's DeltaQ and the driver's inverse agree (spec: q1 = gyr_x * dt / 2)."""
    gyro = [-0.0054, 0.3, 2.0]
    q = delta_q(__import__("numpy").array(gyro), 0.0025)
    assert math.isclose(q[1], gyro[0] * 0.0025 / 2, rel_tol=1e-4)
    back = gyro_from_delta_q(q, 0.0025)
    assert max(abs(a - b) for a, b in zip(back, gyro, strict=True)) < 1e-12


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(sorted({*OUTPUT_XDIS, 0x0A50, 0xFFFF})).flatmap(
           lambda x: st.tuples(st.just(x), st.one_of(
               st.binary(max_size=40),  # mostly the wrong size, or exactly the right one:
               st.binary(min_size=SIZES.get(x, 3), max_size=SIZES.get(x, 3))))),
           max_size=6),
       st.binary(max_size=4))
def test_decoder_and_driver_survive_any_packet_contents(packets, tail: bytes) -> None:
    """Random sizes and contents for known XDIs: a codec error or a value, never a crash."""
    payload = b"".join(bytes((x >> 8, x & 0xFF, len(d))) + d for x, d in packets) + tail
    try:
        decode_mtdata2(payload)
    except MtData2Error:
        pass
    driver = MtiDriver(DriverConfig(port="unused"), lambda m: None)
    driver._handle(Frame(0xFF, Mid.MTDATA2, payload), 1.8e9)  # counts, never raises

