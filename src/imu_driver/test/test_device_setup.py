"""Device setup payloads: identity, firmware, port configuration, output configuration."""

from __future__ import annotations

import pytest

from imu_driver.device_setup import (
    DeviceError,
    check_acked_outputs,
    encode_output_configuration,
    imu_outputs,
    parse_device_id,
    parse_firmware,
    parse_output_configuration,
    port_config_payload,
)
from imu_driver.mtdata2 import FLOAT64, Xdi


def test_device_id_in_both_lengths() -> None:
    assert parse_device_id(bytes.fromhex("03880D2E")) == 0x03880D2E
    assert parse_device_id(bytes.fromhex("0000000002301234")) == 0x02301234
    with pytest.raises(DeviceError):
        parse_device_id(b"\x01\x02")


def test_firmware_old_and_new_forms() -> None:
    assert parse_firmware(bytes((1, 8, 2))) == "1.8.2"
    assert parse_firmware(bytes((1, 12, 0)) + (115).to_bytes(4, "big")
                          + (105208).to_bytes(4, "big")) == "1.12.0 build 115 rev 105208"


def test_port_config_matches_the_trigger_guide_example() -> None:
    assert port_config_payload(921600) == bytes.fromhex("000100800001008000000000")
    with pytest.raises(ValueError):
        port_config_payload(1234)


def test_output_configuration_round_trip_and_ack_check() -> None:
    pairs = imu_outputs(400, number_format=FLOAT64)
    assert (Xdi.DELTA_Q | FLOAT64, 400) in pairs
    payload = encode_output_configuration(pairs)
    assert parse_output_configuration(payload) == pairs
    check_acked_outputs(pairs, pairs)
    with pytest.raises(DeviceError, match="missing"):
        check_acked_outputs(pairs, pairs[:-1])
    changed = [(x, 200 if r == 400 else r) for x, r in pairs]
    with pytest.raises(DeviceError, match="200"):
        check_acked_outputs(pairs, changed)


def test_a_changed_temperature_rate_is_a_warning_not_a_failure() -> None:
    pairs = imu_outputs(400)
    acked = [(x, 100 if (x & 0xF8F0) == Xdi.TEMPERATURE else r) for x, r in pairs]
    (warning,) = check_acked_outputs(pairs, acked)
    assert "100 Hz" in warning
