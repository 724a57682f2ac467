"""Real MTi-G-710 captures (einride/xsens-go testdata) decode to their golden values.

Sets 1-4 carry the same outputs in Float32, FP1220, FP1632 and Float64. Every message of every
capture is compared packet by packet: label (output, coordinates, number format) and value.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from imu_driver.device_setup import parse_output_configuration
from imu_driver.mtdata2 import decode_packets, output_label
from imu_driver.xbus_framing import FrameParser, Mid

# the shared material sits beside the project (../shared)
DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "xsens-mti-g-710"

GOLDEN_NAMES = {
    "PacketCounter": "packet_counter", "SampleTimeFine": "sample_time_fine",
    "UTCTime": "utc_time", "StatusWord": "status_word", "StatusByte": "status_byte",
    "EulerAngles": "euler_angles", "Acceleration": "acceleration", "DeltaV": "delta_v",
    "RateOfTurn": "rate_of_turn", "DeltaQ": "delta_q", "LatLon": "lat_lon",
    "AltitudeEllipsoid": "altitude_ellipsoid", "VelocityXYZ": "velocity_xyz",
    "GNSSPVTData": "gnss_pvt_data",
}
FORMATS = {"1": "Float32", "2": "FP1220", "3": "FP1632", "4": "Float64"}


def read_golden(path: Path) -> list[list[tuple[str, list[str]]]]:
    """Golden file -> messages -> [(label, value lines)]."""
    messages: list[list[tuple[str, list[str]]]] = []
    current: list[tuple[str, list[str]]] = []
    for line in path.read_text().splitlines():
        if not line.strip():
            if current:
                messages.append(current)
            current = []
        elif line.startswith("  "):
            current[-1][1].append(line.strip())
        else:
            current.append((line.rstrip(":"), []))
    if current:
        messages.append(current)
    return messages


def expected_value(name: str, lines: list[str]) -> object:
    """The golden text of one packet as the value our decoder returns."""
    if name in ("packet_counter", "sample_time_fine"):
        return int(lines[0])
    if name in ("status_word", "status_byte"):
        return int(lines[0], 2)
    if name == "utc_time":
        return lines[0]
    if name == "gnss_pvt_data":
        return {k: int(v) for k, v in (item.split(":") for item in lines)}
    if name == "altitude_ellipsoid":
        return float(lines[0])
    return tuple(float(item.split(":")[1]) for item in lines)


@pytest.mark.parametrize("capture", sorted(FORMATS))
def test_every_message_matches_golden(capture: str) -> None:
    parser = FrameParser()
    frames = parser.feed((DATA / capture / "output.bin").read_bytes())
    golden = read_golden(DATA / capture / "output.golden")
    mtdata = [f for f in frames if f.mid == Mid.MTDATA2]
    assert parser.stats.checksum_errors == 0
    assert len(mtdata) == len(golden) == 100
    seen_formats: set[str] = set()
    for frame, message in zip(mtdata, golden, strict=True):
        packets = decode_packets(frame.data)
        assert len(packets) == len(message)
        for packet, (label, lines) in zip(packets, message, strict=True):
            base = label.split("(")[0]
            assert packet.name == GOLDEN_NAMES[base]
            if "(" in label:
                ours = output_label(packet.xdi)
                assert ours.split("(")[1] == label.split("(")[1], (ours, label)
                seen_formats.add(label.rstrip(")").split(",")[-1].split("(")[-1])
            want = expected_value(packet.name, lines)
            got = packet.value.iso() if packet.name == "utc_time" else packet.value
            # floats must match to the bit: golden values are the exact doubles
            assert got == want, (label, got, want)
    assert seen_formats == {FORMATS[capture]}


def test_output_configuration_capture() -> None:
    """The recorded SetOutputConfiguration payload: XDI/rate pairs as in its golden file."""
    pairs = parse_output_configuration((DATA / "1" / "outputconfig.bin").read_bytes())
    golden = read_golden(DATA / "1" / "outputconfig.golden")[0]
    assert len(pairs) == len(golden)
    for (xdi, rate_hz), (label, lines) in zip(pairs, golden, strict=True):
        assert output_label(xdi).split("(")[0] == GOLDEN_NAMES[label.split("(")[0]]
        assert (rate_hz is None) == (lines[0] == "Max")
        if rate_hz is not None:
            assert f"{rate_hz} Hz" == lines[0]


def test_mti_dump_prints_one_json_object_per_message() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "imu_driver.dump", str(DATA / "2" / "output.bin")],
        capture_output=True, text=True, check=True, timeout=60,
    ).stdout.splitlines()
    rows = [json.loads(line) for line in out]
    assert len(rows) == 100
    golden = read_golden(DATA / "2" / "output.golden")
    first = rows[0]
    assert first["packet_counter"] == int(golden[0][0][1][0])
    assert first["utc_time"] == golden[0][2][1][0]
    assert set(first) >= {"packet_counter", "sample_time_fine", "utc_time", "acceleration",
                          "delta_v", "rate_of_turn", "delta_q"}
    assert len(first["delta_q"]) == 4 and len(first["acceleration"]) == 3
    gnss = [r for r in rows if "gnss_pvt_data" in r]
    assert len(gnss) == 4
