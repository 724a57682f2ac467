"""Accelerometer calibration file: ``a = M (raw - b)`` in the IMU's sensor frame.

The file is YAML, as the calibration tool writes it::

    # imu_driver accelerometer calibration (sensor frame: x forward, y left, z up)
    model: I2                       # informational (I0/I1/I2 of the calibration paper)
    bias_m_s2: [0.012, -0.004, 0.020]
    matrix:                         # 3x3, row major, dimensionless
      - [1.0005, 0.0002, 0.0]
      - [0.0,    0.9993, 0.0001]
      - [0.0,    0.0,    1.0011]

The calibration tool's file (``type: smartpole/accelerometer_calibration``, with ``frame``,
``parameters``, ``sigmas``, test results ...) is read as is; a ``type`` other than that, or a
``frame`` other than ``imu_link`` (the FLU sensor frame the driver reports), is refused. The
keys may also sit under a top-level ``accelerometer:`` mapping. Missing ``matrix`` means the
identity, missing ``bias_m_s2`` means zero.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

FILE_TYPE = "smartpole/accelerometer_calibration"
SENSOR_FRAME = "imu_link"


class CalibrationFileError(ValueError):
    """The calibration file is missing, malformed or not finite."""


@dataclass(frozen=True)
class AccelCalibration:
    """Affine accelerometer correction."""

    bias_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))
    matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    model: str = "identity"

    def apply(self, raw_m_s2: np.ndarray) -> np.ndarray:
        """Calibrated specific force of one sample (3,) or of rows (n, 3)."""
        return (np.asarray(raw_m_s2, float) - self.bias_m_s2) @ self.matrix.T

    @classmethod
    def from_yaml(cls, path: str | Path) -> AccelCalibration:
        """Read a calibration file (format in the module docstring).

        Raises
        ------
        CalibrationFileError
            If the file cannot be read or its values have the wrong shape or are not finite.
        """
        try:
            doc = yaml.safe_load(Path(path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise CalibrationFileError(f"cannot read calibration file {path}: {exc}") from exc
        if not isinstance(doc, dict):
            raise CalibrationFileError(f"{path}: expected a mapping")
        doc = doc.get("accelerometer", doc)
        if doc.get("type", FILE_TYPE) != FILE_TYPE:
            raise CalibrationFileError(f"{path}: type {doc['type']!r} is not {FILE_TYPE!r}")
        if doc.get("frame", SENSOR_FRAME) != SENSOR_FRAME:
            raise CalibrationFileError(
                f"{path}: calibration for frame {doc['frame']!r}; the driver needs "
                f"{SENSOR_FRAME!r} (FLU sensor axes)")
        try:
            bias = np.asarray(doc.get("bias_m_s2", [0.0, 0.0, 0.0]), float).reshape(3)
            matrix = np.asarray(doc.get("matrix", np.eye(3).tolist()), float).reshape(3, 3)
        except (TypeError, ValueError) as exc:
            raise CalibrationFileError(f"{path}: bias_m_s2 needs 3 values, matrix 3x3") from exc
        if not (np.isfinite(bias).all() and np.isfinite(matrix).all()):
            raise CalibrationFileError(f"{path}: values must be finite")
        return cls(bias, matrix, str(doc.get("model", "affine")))
