"""Calibration file: the calibration tool's format is read; wrong frames or shapes are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imu_driver.accel_calibration import AccelCalibration, CalibrationFileError

TOOL_FILE = """\
type: smartpole/accelerometer_calibration
version: 1
model: I2
frame: imu_link
bias_m_s2: [0.01, -0.02, 0.03]
matrix: [[1.001, 0.002, 0.0], [0.0, 0.999, 0.001], [0.0, 0.0, 1.002]]
parameters: {b_x_m_s2: 0.01}
g_m_s2: 9.80884
"""


def test_reads_the_calibration_tools_file(tmp_path: Path) -> None:
    path = tmp_path / "accel.yaml"
    path.write_text(TOOL_FILE)
    cal = AccelCalibration.from_yaml(path)
    raw = np.array([0.5, -0.3, 9.8])
    want = np.array([[1.001, 0.002, 0.0], [0.0, 0.999, 0.001], [0.0, 0.0, 1.002]]) @ (
        raw - np.array([0.01, -0.02, 0.03]))
    assert np.allclose(cal.apply(raw), want)
    assert np.allclose(cal.apply(np.vstack([raw, raw])), [want, want])
    assert cal.model == "I2"


@pytest.mark.parametrize("text", [
    TOOL_FILE.replace("frame: imu_link", "frame: body_frd"),
    TOOL_FILE.replace("type: smartpole/accelerometer_calibration", "type: smartpole/imu_noise"),
    "bias_m_s2: [1, 2]\n",
    "matrix: [[1, 0], [0, 1]]\n",
    "bias_m_s2: [.nan, 0, 0]\n",
    "- just a list\n",
])
def test_refuses_bad_files(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CalibrationFileError):
        AccelCalibration.from_yaml(path)


def test_missing_file_is_a_calibration_error(tmp_path: Path) -> None:
    with pytest.raises(CalibrationFileError):
        AccelCalibration.from_yaml(tmp_path / "nope.yaml")
