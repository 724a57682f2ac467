"""The durable log of measured points: CSV and GeoJSON, on disk before anyone is told.

ROS-free. Every point is appended to two files in the log directory and both are flushed and
fsynced before :meth:`MeasurementLog.append` returns, so a point the node announces survives
a crash or a power cut right after.

Files
-----
``points.csv``
    The record of truth: one row a point, every field (header below, units in the names;
    stamps as integer ns of host time, covariance as its six distinct entries).
``points.geojsonl``
    The same points as newline-delimited GeoJSON Features (GeoJSON Lines, read by GDAL/QGIS
    as "GeoJSONSeq"). Coordinates are the local frame of the point (``frame_id``, metres,
    x/y/z), not WGS84: the frame is in the properties.
``.lock``
    Held (flock) while a node writes, so two writers cannot mix numbers.

Why appended lines and not one FeatureCollection rewritten atomically: appending a line and
fsyncing is O(1) per point, whereas rewriting the collection is O(N) per point and would grow
without bound during a long kinematic path at a few points a second. A crash can tear at most
the last line, which was never announced (the announcement comes after the fsync); on the
next start a torn tail is moved to ``<file>.torn`` (kept, never deleted) and the file is cut
back to its last complete line, so both files stay valid line by line. A row in the CSV
without its Feature (a crash between the two writes) gets its Feature rewritten from the CSV.
Numbering continues from the largest id found.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from rtsins_fusion.measurement.tip_sample import TipMeasurement

CSV_NAME = "points.csv"
GEOJSON_NAME = "points.geojsonl"
LOCK_NAME = ".lock"
MODES = ("static", "kinematic")
MAX_LABEL_CHARS = 200
# upper triangle of the 3x3 covariance, row-major
COV_INDICES = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
COV_FIELDS = tuple(f"cov_{'xyz'[i]}{'xyz'[j]}_m2" for i, j in COV_INDICES)
CSV_FIELDS = (
    "id", "mode", "label", "path_id", "frame_id", "stamp_ns", "stamp_utc", "start_ns",
    "end_ns", "x_m", "y_m", "z_m", *COV_FIELDS, "sample_count", "tilt_rad", "scatter_rms_m",
    "logged_utc",
)


def clean_label(label: str) -> str:
    """Return the label on one line (no control characters), at most MAX_LABEL_CHARS long."""
    return "".join(c if c.isprintable() else " " for c in label)[:MAX_LABEL_CHARS]


def utc_text(t_s: float) -> str:
    """Return a Unix time as ISO 8601 UTC with milliseconds."""
    return datetime.fromtimestamp(t_s, UTC).isoformat(timespec="milliseconds")


def _json_number(value: float) -> float | None:
    """Return value, or None for NaN/inf (JSON has no NaN)."""
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class LoggedPoint:
    """A point as it stands in the log.

    Attributes
    ----------
    id : int
        Consecutive number, unique in the log (static and kinematic points share it).
    mode : str
        ``"static"`` or ``"kinematic"``.
    label : str
        User label or point code.
    path_id : int
        Path number of a kinematic point, 0 for a static point.
    frame_id : str
        Frame of the position (e.g. ``rts_enu``).
    measurement : TipMeasurement
        Position, covariance, window, epochs, tilt, scatter.
    logged_utc : str
        When it was written, ISO 8601 UTC.
    """

    id: int
    mode: str
    label: str
    path_id: int
    frame_id: str
    measurement: TipMeasurement
    logged_utc: str

    def to_row(self) -> dict[str, str]:
        """Return the CSV row (text; floats in repr so they read back bit for bit)."""
        m = self.measurement
        row = {
            "id": str(self.id),
            "mode": self.mode,
            "label": self.label,
            "path_id": str(self.path_id),
            "frame_id": self.frame_id,
            "stamp_ns": str(round(m.mid_s * 1e9)),
            "stamp_utc": utc_text(m.mid_s),
            "start_ns": str(round(m.start_s * 1e9)),
            "end_ns": str(round(m.end_s * 1e9)),
            "x_m": repr(float(m.position_m[0])),
            "y_m": repr(float(m.position_m[1])),
            "z_m": repr(float(m.position_m[2])),
            "sample_count": str(m.sample_count),
            "tilt_rad": repr(float(m.tilt_rad)),
            "scatter_rms_m": repr(float(m.scatter_rms_m)),
            "logged_utc": self.logged_utc,
        }
        for name, (i, j) in zip(COV_FIELDS, COV_INDICES, strict=True):
            row[name] = repr(float(m.covariance_m2[i, j]))
        return row

    @classmethod
    def from_row(cls, row: dict[str, str]) -> LoggedPoint:
        """Parse a CSV row; raises ValueError (or KeyError) for a malformed one."""
        cov_m2 = np.zeros((3, 3))
        for name, (i, j) in zip(COV_FIELDS, COV_INDICES, strict=True):
            cov_m2[i, j] = cov_m2[j, i] = float(row[name])
        measurement = TipMeasurement(
            position_m=np.array([float(row["x_m"]), float(row["y_m"]), float(row["z_m"])]),
            covariance_m2=cov_m2,
            start_s=int(row["start_ns"]) * 1e-9,
            end_s=int(row["end_ns"]) * 1e-9,
            sample_count=int(row["sample_count"]),
            tilt_rad=float(row["tilt_rad"]),
            scatter_rms_m=float(row["scatter_rms_m"]),
        )
        return cls(
            int(row["id"]), row["mode"], row["label"], int(row["path_id"]), row["frame_id"],
            measurement, row["logged_utc"],
        )

    def to_feature(self) -> dict[str, object]:
        """Return the GeoJSON Feature (local coordinates, frame in the properties)."""
        m = self.measurement
        sigma_m = np.sqrt(np.clip(np.diag(m.covariance_m2), 0.0, None))
        return {
            "type": "Feature",
            "id": self.id,
            "geometry": {"type": "Point", "coordinates": [float(v) for v in m.position_m]},
            "properties": {
                "id": self.id,
                "mode": self.mode,
                "label": self.label,
                "path_id": self.path_id,
                "frame_id": self.frame_id,
                "stamp_utc": utc_text(m.mid_s),
                "stamp_ns": round(m.mid_s * 1e9),
                "sigma_x_m": float(sigma_m[0]),
                "sigma_y_m": float(sigma_m[1]),
                "sigma_z_m": float(sigma_m[2]),
                "covariance_m2": [float(v) for v in m.covariance_m2.ravel()],
                "sample_count": m.sample_count,
                "tilt_rad": _json_number(float(m.tilt_rad)),
                "scatter_rms_m": _json_number(float(m.scatter_rms_m)),
                "logged_utc": self.logged_utc,
            },
        }


def _fsync_directory(directory: Path) -> None:
    """Make the directory's entries (new files, truncations) durable."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _append_durably(path: Path, data: bytes) -> None:
    """Append bytes to a file and fsync it before returning."""
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _cut_torn_tail(path: Path) -> bytes:
    """Move an incomplete last line to ``<path>.torn`` and cut the file back; return the tail."""
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return b""
    keep = data.rfind(b"\n") + 1
    tail = data[keep:]
    _append_durably(path.with_name(path.name + ".torn"), tail + b"\n")
    with path.open("r+b") as f:
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    return tail


class MeasurementLog:
    """The durable, numbered log of one measurement directory.

    Parameters
    ----------
    directory : str or Path
        Where the files live; created if missing.

    Raises
    ------
    RuntimeError
        When another process holds the log.
    ValueError
        When ``points.csv`` has a header this version does not write.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory).expanduser()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.directory / CSV_NAME
        self.geojson_path = self.directory / GEOJSON_NAME
        self._lock_fd = os.open(self.directory / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(self._lock_fd)
            raise RuntimeError(
                f"measurement log {self.directory} is in use by another process"
            ) from exc
        self.torn_lines = 0
        self.unreadable_rows = 0
        self.repaired_features = 0
        self._recover()

    def _recover(self) -> None:
        """Repair torn tails, re-create missing Features, find where numbering continues."""
        header = ",".join(CSV_FIELDS).encode() + b"\r\n"
        if not self.csv_path.exists() or self.csv_path.stat().st_size == 0:
            _append_durably(self.csv_path, header)
        self.geojson_path.touch(exist_ok=True)
        for path in (self.csv_path, self.geojson_path):
            if _cut_torn_tail(path):
                self.torn_lines += 1
        _fsync_directory(self.directory)
        rows = self._read_rows()
        feature_ids = self._feature_ids()
        ids, path_ids = [0], [0]
        for row in rows:
            try:
                point = LoggedPoint.from_row(row)
            except (KeyError, ValueError, TypeError):
                self.unreadable_rows += 1
                if (row.get("id") or "").isdigit():
                    ids.append(int(row["id"]))
                continue
            ids.append(point.id)
            path_ids.append(point.path_id)
            if point.id not in feature_ids:
                self._append_feature(point)
                self.repaired_features += 1
        self.next_id = max(ids) + 1
        self._next_path_id = max(path_ids) + 1

    def _read_rows(self) -> list[dict[str, str]]:
        """Return the CSV's rows; raises ValueError for a foreign header."""
        with self.csv_path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != CSV_FIELDS:
                raise ValueError(
                    f"{self.csv_path} has columns {reader.fieldnames}, expected {CSV_FIELDS}: "
                    "use another log_directory"
                )
            return list(reader)

    def _feature_ids(self) -> set[int]:
        """Return the ids of the readable Features in the GeoJSON file."""
        ids: set[int] = set()
        for line in self.geojson_path.read_text(encoding="utf-8").splitlines():
            try:
                ids.add(int(json.loads(line)["id"]))
            except (ValueError, KeyError, TypeError):
                continue
        return ids

    def _append_feature(self, point: LoggedPoint) -> None:
        line = json.dumps(point.to_feature(), separators=(",", ":"), allow_nan=False)
        _append_durably(self.geojson_path, line.encode() + b"\n")

    def new_path_id(self) -> int:
        """Reserve and return the number of a new path."""
        path_id, self._next_path_id = self._next_path_id, self._next_path_id + 1
        return path_id

    def append(
        self,
        mode: str,
        measurement: TipMeasurement,
        *,
        label: str = "",
        path_id: int = 0,
        frame_id: str = "rts_enu",
    ) -> LoggedPoint:
        """Number a point and write it to both files, fsynced; return it as logged.

        Raises
        ------
        ValueError
            For an unknown mode or a non-finite position (nothing is written).
        OSError
            When the disk refuses a write. A failed CSV write is cut back (the number is not
            used up); after the CSV row is down, a failed Feature is re-created at restart.
        """
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not np.all(np.isfinite(measurement.position_m)):
            raise ValueError("refusing to log a non-finite position")
        point = LoggedPoint(
            self.next_id, mode, clean_label(label), path_id, frame_id, measurement,
            datetime.now(UTC).isoformat(timespec="milliseconds"),
        )
        text = io.StringIO()
        csv.DictWriter(text, CSV_FIELDS).writerow(point.to_row())
        try:
            _append_durably(self.csv_path, text.getvalue().encode())
        except OSError:
            _cut_torn_tail(self.csv_path)  # a partial row must not glue onto the next one
            raise
        self.next_id += 1
        self._append_feature(point)
        return point

    def points(self) -> list[LoggedPoint]:
        """Read back every readable point of the log, in file order."""
        points = []
        for row in self._read_rows():
            try:
                points.append(LoggedPoint.from_row(row))
            except (KeyError, ValueError, TypeError):
                continue
        return points

    def close(self) -> None:
        """Release the lock (the files are always complete on disk)."""
        if self._lock_fd >= 0:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = -1
