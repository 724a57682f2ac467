"""Stamp arithmetic, duplicates and sigmas of one reply, on hand-made replies (no I/O)."""

from __future__ import annotations

import math

import pytest

from rts_driver.geocom_session import RawMeasurement
from rts_driver.tracking import DriverConfig, Observation, TrackingDriver

BAUD = 115200
BYTE_S = 10 / BAUD


def _driver(**overrides: object) -> tuple[TrackingDriver, list[Observation]]:
    published: list[Observation] = []
    config = DriverConfig.from_dict({"baudrate": BAUD, "latency_s": 0.010, **overrides})
    return TrackingDriver(config, published.append), published


def _raw(**values: float) -> RawMeasurement:
    base = {
        "return_code": 0,
        "hz_rad": 1.0,
        "zenith_rad": 1.5,
        "slope_distance_m": 20.0,
        "dist_time_ms": 5_000_000.0,
        "send_time_s": 1000.000,
        "request_bytes": 20,
        "receive_time_s": 1000.030,
        "reply_bytes": 100,
    }
    base.update(values)
    code = int(base.pop("return_code"))
    reply_bytes, request_bytes = int(base.pop("reply_bytes")), int(base.pop("request_bytes"))
    return RawMeasurement(
        return_code=code, reply_bytes=reply_bytes, request_bytes=request_bytes, **base
    )


def test_stamp_is_receive_less_transmission_less_latency() -> None:
    driver, _ = _driver()
    obs = driver.handle_reply(_raw(), lock_state=1)
    assert obs is not None
    assert obs.stamp_s == pytest.approx(1000.030 - 100 * BYTE_S - 0.010, abs=1e-9)
    assert obs.receive_time_s == 1000.030
    assert obs.instrument_time_s == 5000.0


def test_request_side_bounds_a_late_read() -> None:
    driver, _ = _driver(request_to_epoch_s=0.0)
    on_time = driver.handle_reply(
        _raw(receive_time_s=1000.0 + 20 * BYTE_S + 0.010 + 100 * BYTE_S), 1
    )
    late = driver.handle_reply(_raw(receive_time_s=1000.080, dist_time_ms=5_000_050.0), 1)
    assert on_time is not None and late is not None
    epoch_s = 1000.0 + 20 * BYTE_S
    assert on_time.stamp_s == pytest.approx(epoch_s, abs=1e-9)
    assert late.stamp_s == pytest.approx(epoch_s, abs=1e-9)  # the 50 ms late read is ignored


def test_tcp_has_no_transmission_time() -> None:
    driver, _ = _driver(connection="tcp")
    obs = driver.handle_reply(_raw(), 1)
    assert obs is not None and obs.stamp_s == pytest.approx(1000.020, abs=1e-9)


def test_duplicate_distance_is_marked_and_not_passed_on() -> None:
    driver, published = _driver()
    first = driver.handle_reply(_raw(), 1)
    repeat = driver.handle_reply(_raw(hz_rad=1.001, receive_time_s=1000.06), 1)
    fresh = driver.handle_reply(_raw(dist_time_ms=5_000_050.0, slope_distance_m=20.01), 1)
    assert first is not None and repeat is not None and fresh is not None
    assert first.distance_valid and first.distance_new
    assert not repeat.distance_valid and not repeat.distance_new
    assert math.isnan(repeat.slope_distance_m) and math.isnan(repeat.instrument_time_s)
    assert fresh.distance_new and fresh.slope_distance_m == 20.01
    assert [o.sequence for o in published] == [1, 2, 3]
    assert driver.status().duplicates == 1


@pytest.mark.parametrize("code", [1285, 1288, 1289, 1291, 1292])
def test_angle_only_codes_publish_angles_without_distance(code: int) -> None:
    driver, _ = _driver()
    obs = driver.handle_reply(_raw(return_code=code), 1)
    assert obs is not None and obs.return_code == code
    assert not obs.distance_valid and math.isnan(obs.slope_distance_m)
    assert obs.hz_rad == 1.0


@pytest.mark.parametrize("code", [1290, 1293, 3074, 3077, 8])
def test_error_codes_publish_nothing(code: int) -> None:
    driver, published = _driver()
    assert driver.handle_reply(_raw(return_code=code), 1) is None
    assert published == []


def test_unlocked_angles_are_suppressed_and_counted() -> None:
    driver, published = _driver()
    assert driver.handle_reply(_raw(return_code=1292), lock_state=0) is None
    assert published == [] and driver.status().suppressed_unlocked == 1


def test_implausible_values_are_rejected_and_counted() -> None:
    driver, published = _driver()
    assert driver.handle_reply(_raw(hz_rad=math.nan), 1) is None
    assert driver.handle_reply(_raw(zenith_rad=-0.1), 1) is None
    zero = driver.handle_reply(_raw(slope_distance_m=0.0), 1)  # a "full" reply without distance
    assert zero is not None and not zero.distance_valid
    assert driver.status().rejected_values == 3
    assert len(published) == 1


def test_face_two_is_given_as_face_one() -> None:
    driver, _ = _driver()
    obs = driver.handle_reply(_raw(hz_rad=4.0, zenith_rad=2 * math.pi - 1.5), 1)
    assert obs is not None
    assert obs.hz_rad == pytest.approx(4.0 - math.pi)
    assert obs.zenith_rad == pytest.approx(1.5)


def test_sigmas_include_atr_at_the_distance_and_ppm() -> None:
    driver, _ = _driver(
        sigma_angle_rad=5e-6, sigma_atr_m=0.002, sigma_distance_m=0.001, sigma_distance_ppm=2.0
    )
    obs = driver.handle_reply(_raw(slope_distance_m=100.0, zenith_rad=math.pi / 2), 1)
    assert obs is not None
    assert obs.sigma_zenith_rad == pytest.approx(math.hypot(5e-6, 0.002 / 100.0))
    assert obs.sigma_hz_rad == pytest.approx(math.hypot(5e-6, 0.002 / 100.0))
    assert obs.sigma_distance_m == pytest.approx(0.001 + 2e-6 * 100.0)
