"""What the driver reports on /diagnostics, as plain key/value pairs (ROS-free)."""

from __future__ import annotations

import math

from rts_driver import return_codes as rc
from rts_driver.ntp_status import NtpStatus
from rts_driver.tracking import DriverStatus

OK, WARN, ERROR = 0, 1, 2
_WARN_STATES = frozenset(
    {"starting", "connecting", "setting_up", "searching", "lock_lost", "silent"}
)
_ERROR_STATES = frozenset({"reconnecting", "port_lost", "stopped"})


def _fmt(value: float, unit_scale: float = 1.0, digits: int = 3) -> str:
    return "nan" if not math.isfinite(value) else f"{value * unit_scale:.{digits}f}"


def level_and_message(status: DriverStatus, ntp: NtpStatus) -> tuple[int, str]:
    """Diagnostic level (0 OK, 1 WARN, 2 ERROR) and a one-line summary."""
    if status.state in _ERROR_STATES:
        return ERROR, f"{status.state}: {status.message}"
    if status.state in _WARN_STATES:
        return WARN, f"{status.state}: {status.message}"
    if ntp.available and not ntp.synchronised:
        return WARN, f"{status.state}, host clock not NTP-synchronised ({ntp.state})"
    return OK, f"{status.state}, {status.rate_hz:.1f} Hz"


def key_values(status: DriverStatus, ntp: NtpStatus) -> list[tuple[str, str]]:
    """Everything the operator and the tests look at: rate, counts, lock, link, clocks."""
    pairs = [
        ("state", status.state),
        ("message", status.message),
        ("instrument", status.instrument),
        ("connected", str(status.connected)),
        ("lock_state", str(status.lock_state)),
        ("rate_hz", f"{status.rate_hz:.2f}"),
    ]
    for name in (
        "replies",
        "published",
        "full",
        "angles_only",
        "errors",
        "duplicates",
        "rejected_values",
        "suppressed_unlocked",
        "timeouts",
        "decode_errors",
        "lock_losses",
        "reacquisitions",
        "edm_restarts",
        "reconnects",
        "reconnect_attempts",
        "port_losses",
    ):
        pairs.append((name, str(getattr(status, name))))
    for code, count in sorted(status.counts_by_code.items()):
        pairs.append((f"rc_{code}_{rc.code_name(code)}", str(count)))
    pairs += [
        ("clock_offset_ms", _fmt(status.clock_offset_s, 1e3)),
        ("clock_drift_ppm", _fmt(status.clock_drift_ppm, 1.0, 2)),
        ("clock_fit_rms_ms", _fmt(status.clock_residual_rms_s, 1e3)),
        ("clock_fit_pairs", str(status.clock_pairs)),
        ("ntp_available", str(ntp.available)),
        ("ntp_synchronised", str(ntp.synchronised)),
        ("ntp_state", ntp.state),
        ("ntp_estimated_error_ms", _fmt(ntp.estimated_error_s, 1e3)),
        ("ntp_maximum_error_ms", _fmt(ntp.maximum_error_s, 1e3)),
    ]
    return pairs
