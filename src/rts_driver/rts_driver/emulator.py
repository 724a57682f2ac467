"""Leica TS16 GeoCOM emulator on a pseudo-terminal (or TCP), following a prism trajectory.

``ts16-emulator [--motion rts_motion.csv] [--t0 UNIX_S] [--baud 115200] [--fault SPEC]...``

The first stdout line is the port path (a stable symlink to the current pseudo-terminal, so a
dropped port comes back under the same name), the second ``t0 <UNIX_S>``, the third
``control <PATH>`` (a Unix socket taking one command a line, like stdin does).

Control commands (stdin or the control socket), one a line:
``<fault>[:amount]`` (see :mod:`rts_driver.emulator_faults`), ``status`` (JSON), ``quit``.

Timing: the request is taken as received when its last byte would have arrived at the baud
rate; the measurement epoch is then; the first reply byte leaves ``--latency-s`` later and the
last one ``len * 10 / baud`` after that. ``--truth-log`` writes every measurement epoch with
the true and the reported values, so a client's stamps can be checked.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import select
import signal
import socket
import sys
import tempfile
import time
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np
from geocompy.communication import crc16_bytewise

from rts_driver import return_codes as rc
from rts_driver.emulator_faults import FaultSpec, FaultState, parse_fault
from rts_driver.motion import GON_RAD, Trajectory, builtin_circle, load_motion_csv, to_spherical

_REQUEST = re.compile(r"^%R1Q,(\d+)(?:,(\d+))?(?:,(\d+))?:(.*)$", re.ASCII)
PRISM_CONSTANTS_M: dict[int, float] = {0: 0.0, 1: 0.0175, 2: 0.0344, 3: 0.0231, 7: 0.030, 9: 0.0}
# the physical prism on the emulated pole: a GRZ4/GRZ122 360° prism
PHYSICAL_PRISM_CONSTANT_M = PRISM_CONSTANTS_M[3]


@dataclass
class EmulatorConfig:
    """Behaviour of the emulated instrument (defaults: the fusion paper's noise levels)."""

    baud: int = 115200
    bits_per_byte: int = 10
    latency_s: float = 0.010
    sigma_angle_rad: float = 0.3e-3 * GON_RAD
    sigma_atr_m: float = 0.0018
    sigma_distance_m: float = 0.003
    edm_rate_hz: float = 20.0
    clock_drift_ppm: float = 20.0
    uptime_s: float = 5000.0
    accuracy_warning_fraction: float = 0.05
    fine_adjust_s: float = 0.3
    search_s: float = 0.8
    lock_in_s: float = 0.1
    atr_field_rad: float = 0.05
    seed: int = 0


@dataclass
class Reply:
    """A reply body (without terminator) and how long the instrument works before sending."""

    text: str
    work_s: float = 0.0
    truth: dict[str, float] | None = None


@dataclass
class InstrumentState:
    """Settings and motion state of the emulated TS16."""

    precision: int = 15
    prism_type: int = 3
    prism_correction_m: float = PRISM_CONSTANTS_M[3]
    target_type: int = 0
    edm_mode: int = 2
    meas_prg: int = 0
    user_atr: bool = False
    user_lock: bool = False
    lock_on_fly: bool = False
    lock_status: int = 0
    fine_adjusted: bool = False
    measuring: bool = False
    telescope_hz_rad: float = 0.0
    telescope_v_rad: float = math.pi / 2
    search_area: tuple[float, float, float, float, bool] = (0.0, math.pi / 2, 0.6, 0.4, True)
    ps_range_m: tuple[int, int] = (1, 100)
    ps_range_enabled: bool = False
    last_edm_epoch_s: float = -math.inf
    last_distance_m: float = 0.0
    last_dist_time_ms: float = 0.0
    counts: dict[str, int] = field(default_factory=dict)


class TS16Model:
    """The instrument: GeoCOM requests in, replies out; no I/O here.

    Parameters
    ----------
    config : EmulatorConfig
        Noise, timing and clock behaviour.
    trajectory : Trajectory
        Prism centre over trajectory time.
    t0_unix_s : float
        Host time (CLOCK_REALTIME) of trajectory time 0.
    faults : FaultState
        Shared fault state (the server injects, the model consumes).
    """

    def __init__(
        self,
        config: EmulatorConfig,
        trajectory: Trajectory,
        t0_unix_s: float,
        faults: FaultState,
    ) -> None:
        self.config = config
        self.trajectory = trajectory
        self.t0_unix_s = t0_unix_s
        self.faults = faults
        self.state = InstrumentState()
        self.rng = np.random.default_rng(config.seed)
        self._clock_origin_s = time.time()
        hz, v, _ = self.true_direction(self._clock_origin_s)
        # the instrument starts pointed roughly at the prism, as after a manual sighting
        self.state.telescope_hz_rad = (hz + 0.01) % (2 * math.pi)
        self.state.telescope_v_rad = v - 0.005

    # -- clocks and geometry -------------------------------------------------------------------
    def instrument_time_ms(self, t_unix_s: float) -> float:
        """The instrument's SYSTIME (ms since power-on, drifting) at host time ``t_unix_s``."""
        elapsed_s = (t_unix_s - self._clock_origin_s) * (1.0 + self.config.clock_drift_ppm * 1e-6)
        return (self.config.uptime_s + elapsed_s) * 1000.0

    def true_direction(self, t_unix_s: float) -> tuple[float, float, float]:
        """True (Hz, V, slope distance) of the prism centre at host time ``t_unix_s``."""
        return to_spherical(self.trajectory.position_at(t_unix_s - self.t0_unix_s))

    def target_visible(self, t_unix_s: float) -> bool:
        """False while a no-target fault lasts."""
        return not self.faults.active("no_target", t_unix_s)

    def drop_lock(self) -> None:
        """Lose the lock: the telescope stops where it points."""
        self.state.lock_status = 0
        self.state.fine_adjusted = False

    # -- formatting ----------------------------------------------------------------------------
    def fmt(self, value: float) -> str:
        """A double as the instrument sends it: ``precision`` decimals, no trailing zeros."""
        text = f"{value:.{self.state.precision}f}"
        if "." in text:
            text = text.rstrip("0")
            if text.endswith("."):
                text += "0"
        return text

    # -- request handling ----------------------------------------------------------------------
    def handle(self, line: str, t_rx: float) -> Reply | None:
        """Answer one request line (terminator stripped) received at host time ``t_rx``.

        Returns None for an empty line (a bare LF only clears the input buffer).
        """
        line = line.strip("\r\n")
        if not line:
            return None
        match = _REQUEST.match(line) if line.isascii() else None
        if not match:
            return Reply(f"%R1P,{rc.GRC_OK},0:3080")  # COM_CANT_DECODE_REQ
        rpc_text, trid_text, crc_text, params_text = match.groups()
        trid = int(trid_text) if trid_text is not None else 0
        if crc_text is not None:
            unsigned = f"%R1Q,{rpc_text},{trid_text}:{params_text}"
            if int(crc_text) != crc16_bytewise(unsigned):
                return self._frame(3101, trid, "0", crc_text is not None)
        params = params_text.split(",") if params_text else []
        rpc = int(rpc_text)
        self.state.counts[rpc_text] = self.state.counts.get(rpc_text, 0) + 1
        try:
            body, work_s, truth = self._dispatch(rpc, params, t_rx)
        except (ValueError, IndexError):
            body, work_s, truth = "3080", 0.0, None  # bad parameters of a known RPC
        reply = self._frame(0, trid, body, crc_text is not None)
        reply.work_s = work_s
        reply.truth = truth
        return reply

    def _frame(self, com_code: int, trid: int, body: str, with_crc: bool) -> Reply:
        text = f"%R1P,{com_code},{trid}:{body}"
        if with_crc:
            text = f"%R1P,{com_code},{trid},{crc16_bytewise(text)}:{body}"
        return Reply(text)

    def _dispatch(
        self, rpc: int, p: list[str], t_rx: float
    ) -> tuple[str, float, dict[str, float] | None]:
        s = self.state
        fmt = self.fmt
        simple: dict[int, str] = {
            0: "0",
            108: f"0,{s.precision}",
            110: "0,1,50,0",
            5003: "0,3012345",
            5004: '0,"TS16 P 1"',
            5034: "0,8,20,0",
            5035: "0,8,4",  # device class TPS, capabilities motorised + ATR
            17009: f"0,{s.prism_type}",
            17022: f"0,{s.target_type}",
            17018: f"0,{s.meas_prg}",
            2021: f"0,{s.edm_mode}",
            2023: f"0,{fmt(s.prism_correction_m)}",
            18006: f"0,{int(s.user_atr)}",
            18008: f"0,{int(s.user_lock)}",
            9019: f"0,{int(s.user_atr)}",
            9021: f"0,{int(s.user_lock)}",
            9102: f"0,{int(s.lock_on_fly)}",
            6021: f"0,{s.lock_status}",
            2026: "0,0",
            5009: "0,12.4",
            5011: "0,24.5",
        }
        if rpc in simple:
            return simple[rpc], 0.0, None
        if rpc == 107:
            digits = int(p[0])
            if not 0 <= digits <= 15:
                return "2", 0.0, None  # GRC_IVPARAM
            s.precision = digits
        elif rpc == 5008:
            now = time.gmtime(t_rx)
            return (
                (
                    f"0,{now.tm_year},'{now.tm_mon:02x}','{now.tm_mday:02x}',"
                    f"'{now.tm_hour:02x}','{now.tm_min:02x}','{now.tm_sec:02x}'"
                ),
                0.0,
                None,
            )
        elif rpc == 5117:
            now = time.gmtime(t_rx)
            centis = int((t_rx % 1.0) * 100)
            return (
                (
                    f"0,{now.tm_year},{now.tm_mon},{now.tm_mday},{now.tm_hour},{now.tm_min},"
                    f"{now.tm_sec},{centis}"
                ),
                0.0,
                None,
            )
        elif rpc == 17008:
            s.prism_type = int(p[0])
            s.prism_correction_m = PRISM_CONSTANTS_M.get(s.prism_type, 0.0)
        elif rpc == 2024:
            s.prism_correction_m = float(p[0])
        elif rpc == 17021:
            s.target_type = int(p[0])
        elif rpc == 17019:
            s.meas_prg = int(p[0])
        elif rpc == 2020:
            s.edm_mode = int(p[0])
        elif rpc in (18005, 9018):
            s.user_atr = p[0] == "1"
            if not s.user_atr:
                s.user_lock = False
                self.drop_lock()
        elif rpc in (18007, 9020):
            s.user_lock = p[0] == "1"
            if not s.user_lock:
                s.lock_status = 0
        elif rpc == 9103:
            s.lock_on_fly = p[0] == "1"
        elif rpc == 9043:
            hz, v, width, height = (float(x) for x in p[:4])
            s.search_area = (hz, v, width, height, p[4] == "1")
        elif rpc == 9042:
            hz, v, width, height, on = s.search_area
            return f"0,{fmt(hz)},{fmt(v)},{fmt(width)},{fmt(height)},{int(on)}", 0.0, None
        elif rpc == 9047:
            s.ps_range_m = (int(p[0]), int(p[1]))
        elif rpc == 9048:
            s.ps_range_enabled = p[0] == "1"
        elif rpc == 9052:
            hz, v, width, height, _ = s.search_area
            return self._search(t_rx, hz, v, width / 2, height / 2)
        elif rpc == 9029:
            return self._search(
                t_rx, s.telescope_hz_rad, s.telescope_v_rad, float(p[0]) / 2, float(p[1]) / 2
            )
        elif rpc == 9037:
            return self._fine_adjust(t_rx, max(float(p[0]), float(p[1]), self.config.atr_field_rad))
        elif rpc == 9013:
            return self._lock_in(t_rx)
        elif rpc == 9027:
            s.telescope_hz_rad, s.telescope_v_rad = float(p[0]) % (2 * math.pi), float(p[1])
            self.drop_lock()
            return "0", 0.5, None
        elif rpc == 2008:
            program = int(p[0])
            if program in (0, 3):  # STOP, CLEAR
                s.measuring = False
                s.last_distance_m = 0.0
                s.last_edm_epoch_s = -math.inf
            else:
                s.measuring = True
        elif rpc in (2167, 2108, 2107):
            return self._measure(rpc, t_rx)
        else:
            return str(rc.GRC_COM_PROC_UNAVAIL), 0.0, None
        return "0", 0.0, None

    # -- automation ----------------------------------------------------------------------------
    def _search(
        self, t_rx: float, hz_c: float, v_c: float, half_hz: float, half_v: float
    ) -> tuple[str, float, None]:
        s = self.state
        if not s.user_atr:
            return str(8714), 0.0, None  # AUT_NOT_ENABLED
        t_done = t_rx + self.config.search_s
        hz, v, _ = self.true_direction(t_done)
        d_hz = (hz - hz_c + math.pi) % (2 * math.pi) - math.pi
        if self.target_visible(t_done) and abs(d_hz) <= half_hz and abs(v - v_c) <= half_v:
            s.telescope_hz_rad, s.telescope_v_rad = hz, v
            return "0", self.config.search_s, None
        return str(rc.GRC_AUT_NO_TARGET), self.config.search_s, None

    def _fine_adjust(self, t_rx: float, field_rad: float) -> tuple[str, float, None]:
        s = self.state
        if not s.user_atr:
            return str(8714), 0.0, None
        t_done = t_rx + self.config.fine_adjust_s
        hz, v, _ = self.true_direction(t_done)
        d_hz = (hz - s.telescope_hz_rad + math.pi) % (2 * math.pi) - math.pi
        in_field = abs(d_hz) <= field_rad and abs(v - s.telescope_v_rad) <= field_rad
        if self.target_visible(t_done) and in_field:
            s.telescope_hz_rad, s.telescope_v_rad = hz, v
            s.fine_adjusted = True
            return "0", self.config.fine_adjust_s, None
        return str(rc.GRC_AUT_NO_TARGET), self.config.fine_adjust_s, None

    def _lock_in(self, t_rx: float) -> tuple[str, float, None]:
        s = self.state
        if not s.user_lock:
            return str(8714), 0.0, None
        if not s.fine_adjusted:
            return str(524), 0.0, None  # ATA_STRANGE_LIGHT: no previous fine adjust
        if not self.target_visible(t_rx):
            return str(rc.GRC_ATA_NO_TARGETS), self.config.lock_in_s, None
        s.lock_status = 1
        return "0", self.config.lock_in_s, None

    # -- measurements --------------------------------------------------------------------------
    def _measure(self, rpc: int, t_e: float) -> tuple[str, float, dict[str, float]]:
        s = self.state
        cfg = self.config
        hz_true, v_true, d_true = self.true_direction(t_e)
        if s.lock_status == 1 and not self.target_visible(t_e):
            self.drop_lock()
        if s.lock_status == 1:
            s.telescope_hz_rad, s.telescope_v_rad = hz_true, v_true
        rng = self.rng
        dist_new = False
        distance_m = 0.0
        locked = s.lock_status == 1
        if self.faults.take("busy"):
            code, hz, v = rc.GRC_TMC_BUSY, 0.0, 0.0
        else:
            if locked:
                sin_v = max(math.sin(v_true), 1e-3)
                sig_atr = cfg.sigma_atr_m / max(d_true, 0.1)
                hz = (
                    hz_true
                    + rng.normal(0.0, cfg.sigma_angle_rad)
                    + rng.normal(0.0, sig_atr / sin_v)
                )
                v = v_true + rng.normal(0.0, cfg.sigma_angle_rad) + rng.normal(0.0, sig_atr)
            else:
                hz = s.telescope_hz_rad + rng.normal(0.0, cfg.sigma_angle_rad)
                v = s.telescope_v_rad + rng.normal(0.0, cfg.sigma_angle_rad)
            hz %= 2 * math.pi
            if not s.measuring:
                code = rc.GRC_TMC_ANGLE_OK
            elif not locked:
                code = rc.GRC_TMC_DIST_ERROR
            elif self.faults.take("angle_only"):
                code = rc.GRC_TMC_ANGLE_OK
            else:
                if t_e - s.last_edm_epoch_s >= 1.0 / cfg.edm_rate_hz:
                    # a new EDM value at this epoch (synchro tracking: angles and distance agree)
                    noise_m = rng.normal(0.0, cfg.sigma_distance_m)
                    raw_m = d_true - PHYSICAL_PRISM_CONSTANT_M + noise_m
                    s.last_distance_m = raw_m + s.prism_correction_m
                    s.last_dist_time_ms = float(
                        round(self.instrument_time_ms(t_e))
                    )  # SYSTIME: whole ms
                    s.last_edm_epoch_s = t_e
                    dist_new = True
                distance_m = s.last_distance_m
                code = (
                    rc.GRC_TMC_ACCURACY_GUARANTEE
                    if rng.random() < cfg.accuracy_warning_fraction
                    else rc.GRC_OK
                )
        fmt = self.fmt
        dist_time_ms = s.last_dist_time_ms if distance_m else 0.0
        if rpc == 2167:
            body = (
                f"{code},{fmt(hz)},{fmt(v)},{fmt(cfg.sigma_angle_rad)},{fmt(1.2e-5)},"
                f"{fmt(-0.8e-5)},{fmt(3e-6)},{fmt(distance_m)},{fmt(dist_time_ms)}"
            )
        elif rpc == 2108:
            body = f"{code},{fmt(hz)},{fmt(v)},{fmt(distance_m)}"
        else:
            body = f"{code},{fmt(hz)},{fmt(v)}"
        truth = {
            "epoch_unix_s": t_e,
            "traj_t_s": t_e - self.t0_unix_s,
            "hz_true_rad": hz_true,
            "zenith_true_rad": v_true,
            "distance_true_m": d_true,
            "hz_rad": float(fmt(hz)),
            "return_code": float(code),
            "distance_new": float(dist_new),
            "dist_time_ms": dist_time_ms,
        }
        return body, 0.0, truth


class _PtyLink:
    """The emulator's end of a pseudo-terminal, behind a stable symlink."""

    def __init__(self, link_path: Path) -> None:
        self.link_path = link_path
        self.master_fd = -1
        self._slave_fd = -1
        self.open()

    def open(self) -> None:
        self.master_fd, self._slave_fd = os.openpty()
        # raw: no echo, no CR/LF translation (a client port would set this too)
        tty.setraw(self._slave_fd)
        os.set_blocking(self.master_fd, False)
        tmp = self.link_path.with_name(self.link_path.name + ".tmp")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(os.ttyname(self._slave_fd), tmp)
        os.replace(tmp, self.link_path)

    def close(self) -> None:
        for fd in (self.master_fd, self._slave_fd):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master_fd = self._slave_fd = -1

    @property
    def is_open(self) -> bool:
        return self.master_fd >= 0

    def fileno(self) -> int:
        return self.master_fd

    def read(self) -> bytes:
        try:
            return os.read(self.master_fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            return b""  # no client has the slave open right now (EIO): keep waiting

    def write(self, data: bytes) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self.master_fd, data)


class _TcpLink:
    """One TCP client at a time on a listening socket (the WLAN connection of the TS16)."""

    def __init__(self, port: int) -> None:
        self.server = socket.create_server(("127.0.0.1", port))
        self.port = self.server.getsockname()[1]
        self.client: socket.socket | None = None
        self.accepting = True

    def open(self) -> None:
        self.accepting = True

    def close(self) -> None:
        self.accepting = False
        if self.client is not None:
            with contextlib.suppress(OSError):
                self.client.close()
            self.client = None

    @property
    def is_open(self) -> bool:
        return self.accepting

    def fileno(self) -> int:
        return self.client.fileno() if self.client is not None else self.server.fileno()

    def read(self) -> bytes:
        if self.client is None:
            conn, _ = self.server.accept()
            self.client = conn
            return b""
        try:
            data = self.client.recv(4096)
        except OSError:
            data = b""
        if not data:
            self.client.close()
            self.client = None
        return data

    def write(self, data: bytes) -> None:
        if self.client is not None:
            with contextlib.suppress(OSError):
                self.client.sendall(data)


class EmulatorServer:
    """I/O of the emulator: port, control interface, byte pacing, faults, truth log."""

    def __init__(
        self,
        model: TS16Model,
        link: _PtyLink | _TcpLink,
        control_path: Path | None,
        scheduled: list[FaultSpec],
        truth_log: TextIO | None,
    ) -> None:
        self.model = model
        self.link = link
        self.scheduled = sorted(scheduled, key=lambda f: f.at_s or 0.0)
        self.truth_log = truth_log
        self.truth_fields: list[str] | None = None
        self.buffer = b""
        self.reopen_at_s: float | None = None
        self.running = True
        self.control: socket.socket | None = None
        self.control_clients: dict[int, tuple[socket.socket, bytearray]] = {}
        try:
            self.stdin_open = not sys.stdin.closed and sys.stdin.fileno() >= 0
        except (AttributeError, ValueError, OSError):
            self.stdin_open = False  # started without a stdin at all
        self.replies = 0
        if control_path is not None:
            with contextlib.suppress(FileNotFoundError):
                control_path.unlink()
            self.control = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            self.control.bind(str(control_path))
            self.control.listen(4)

    # -- control -------------------------------------------------------------------------------
    def command(self, line: str) -> str:
        """Execute one control line; returns the answer line."""
        line = line.strip()
        if not line:
            return "ok"
        if line == "status":
            faults = self.model.faults
            return json.dumps(
                {
                    "lock_status": self.model.state.lock_status,
                    "measuring": self.model.state.measuring,
                    "replies": self.replies,
                    "injected": faults.injected,
                    "rpc_counts": self.model.state.counts,
                }
            )
        if line == "quit":
            self.running = False
            return "ok quit"
        try:
            spec = parse_fault(line)
        except ValueError as exc:
            return f"error {exc}"
        self.inject(spec)
        return f"ok {spec.name} {spec.amount:g}"

    def inject(self, spec: FaultSpec) -> None:
        now_s = time.time()
        self.model.faults.inject(spec, now_s)
        if spec.name in ("lock_lost", "no_target"):
            self.model.drop_lock()
        elif spec.name == "drop_port":
            self.link.close()
            self.buffer = b""
            self.reopen_at_s = now_s + spec.amount

    # -- main loop -----------------------------------------------------------------------------
    def run(self) -> None:
        while self.running:
            now_s = time.time()
            traj_t_s = now_s - self.model.t0_unix_s
            while self.scheduled and (self.scheduled[0].at_s or 0.0) <= traj_t_s:
                self.inject(self.scheduled.pop(0))
            if self.reopen_at_s is not None and now_s >= self.reopen_at_s:
                self.link.open()
                self.reopen_at_s = None
            readers: list[int] = []
            if self.link.is_open:
                readers.append(self.link.fileno())
            if self.control is not None:
                readers.append(self.control.fileno())
                readers.extend(self.control_clients)
            if self.stdin_open:
                readers.append(sys.stdin.fileno())
            ready, _, _ = select.select(readers, [], [], 0.02)
            for fd in ready:
                if self.link.is_open and fd == self.link.fileno():
                    self._on_port_data(self.link.read())
                elif self.control is not None and fd == self.control.fileno():
                    conn, _ = self.control.accept()
                    self.control_clients[conn.fileno()] = (conn, bytearray())
                elif fd in self.control_clients:
                    self._on_control_data(fd)
                elif fd == sys.stdin.fileno():
                    line = sys.stdin.readline()
                    if not line:
                        self.stdin_open = False
                    else:
                        print(self.command(line), flush=True)

    def _on_control_data(self, fd: int) -> None:
        conn, buf = self.control_clients[fd]
        data = b""
        with contextlib.suppress(OSError):
            data = conn.recv(4096)
        if not data:
            conn.close()
            del self.control_clients[fd]
            return
        buf.extend(data)
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            answer = self.command(line.decode("ascii", "replace"))
            with contextlib.suppress(OSError):
                conn.sendall(answer.encode() + b"\n")

    def _byte_time_s(self, n_bytes: int) -> float:
        baud = self.model.config.baud
        return n_bytes * self.model.config.bits_per_byte / baud if baud > 0 else 0.0

    def _on_port_data(self, data: bytes) -> None:
        t_read = time.time()
        self.buffer += data
        while b"\n" in self.buffer:
            raw, _, self.buffer = self.buffer.partition(b"\n")
            # the request's last byte arrives len * 10 / baud after the client wrote it
            t_rx = t_read + self._byte_time_s(len(raw) + 1)
            _sleep_until(t_rx)
            try:
                line = raw.decode("ascii")
            except UnicodeDecodeError:
                line = "\x00"  # not GeoCOM: answered as an undecodable request
            reply = self.model.handle(line, t_rx)
            if reply is None:
                continue
            if self.model.faults.active("silence", t_rx):
                continue
            self._send(reply, t_rx)
            if not self.link.is_open:
                return

    def _send(self, reply: Reply, t_rx: float) -> None:
        faults = self.model.faults
        payload = reply.text.encode("ascii") + b"\r\n"
        if reply.truth is None:
            pass  # line faults hit measurement replies, where a driver must cope with them
        elif faults.take("malformed"):
            payload = _corrupt(payload, self.model.rng)
        elif faults.take("truncated"):
            payload = payload[: max(1, len(payload) // 2)]
        t_start = t_rx + reply.work_s + self.model.config.latency_s
        t_end = t_start + self._byte_time_s(len(payload))
        sent = 0
        chunk = 16
        while sent < len(payload):
            piece = payload[sent : sent + chunk]
            _sleep_until(t_start + self._byte_time_s(sent + len(piece)))
            self.link.write(piece)
            sent += len(piece)
        t_written = time.time()
        self.replies += 1
        if reply.truth is not None and self.truth_log is not None:
            reply.truth["reply_end_unix_s"] = t_end
            # later than planned when this process was descheduled: not the driver's fault
            reply.truth["reply_written_unix_s"] = t_written
            reply.truth["reply_bytes"] = float(len(payload))
            self._log_truth(reply.truth)

    def _log_truth(self, row: dict[str, float]) -> None:
        assert self.truth_log is not None
        if self.truth_fields is None:
            self.truth_fields = list(row)
            self.truth_log.write(",".join(self.truth_fields) + "\n")
        self.truth_log.write(",".join(repr(row.get(k, math.nan)) for k in self.truth_fields) + "\n")
        self.truth_log.flush()


def _corrupt(payload: bytes, rng: np.random.Generator) -> bytes:
    """Damage a reply the way line noise would: garbage in the middle, terminator kept."""
    body = bytearray(payload[:-2])
    if not body:
        return payload
    start = int(rng.integers(0, len(body)))
    for i in range(start, min(len(body), start + 4)):
        body[i] = int(rng.choice(list(b"#?x\xff;")))
    return bytes(body) + b"\r\n"


def _sleep_until(t_unix_s: float) -> None:
    """Sleep until host time ``t_unix_s``; the last 0.3 ms spin, for sub-ms byte timing."""
    while True:
        remaining_s = t_unix_s - time.time()
        if remaining_s <= 0.0:
            return
        if remaining_s > 0.0005:
            time.sleep(remaining_s - 0.0003)


def build_parser() -> argparse.ArgumentParser:
    """Command line of ``ts16-emulator``."""
    cfg = EmulatorConfig()
    parser = argparse.ArgumentParser(prog="ts16-emulator", description=__doc__.split("\n")[0])
    parser.add_argument("--motion", type=Path, help="rts_motion.csv (t_s,x_m,y_m,z_m; l-frame)")
    parser.add_argument("--t0", type=float, help="host time (UNIX s) of trajectory time 0")
    parser.add_argument("--baud", type=int, default=cfg.baud, help="emulated line rate (0: none)")
    parser.add_argument(
        "--latency-s",
        type=float,
        default=cfg.latency_s,
        help="measurement epoch to first reply byte, s",
    )
    parser.add_argument("--sigma-angle-mgon", type=float, default=0.3)
    parser.add_argument("--sigma-atr-mm", type=float, default=cfg.sigma_atr_m * 1e3)
    parser.add_argument("--sigma-distance-mm", type=float, default=cfg.sigma_distance_m * 1e3)
    parser.add_argument("--edm-rate-hz", type=float, default=cfg.edm_rate_hz)
    parser.add_argument("--clock-drift-ppm", type=float, default=cfg.clock_drift_ppm)
    parser.add_argument(
        "--accuracy-warning-fraction",
        type=float,
        default=cfg.accuracy_warning_fraction,
        help="share of full measurements answered with 1284",
    )
    parser.add_argument("--search-s", type=float, default=cfg.search_s)
    parser.add_argument("--fine-adjust-s", type=float, default=cfg.fine_adjust_s)
    parser.add_argument("--seed", type=int, default=cfg.seed)
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="NAME[:AMOUNT][@T_S]",
        help="schedule a fault (repeatable)",
    )
    parser.add_argument("--link", type=Path, help="path of the stable symlink to the pty")
    parser.add_argument("--control", type=Path, help="path of the Unix control socket")
    parser.add_argument(
        "--tcp-port", type=int, help="serve over TCP on 127.0.0.1:PORT instead of a pty (0: any)"
    )
    parser.add_argument("--truth-log", type=Path, help="CSV of every measurement epoch")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ts16-emulator``."""
    args = build_parser().parse_args(argv)
    try:
        scheduled = [parse_fault(text) for text in args.fault]
        trajectory = load_motion_csv(args.motion) if args.motion else builtin_circle()
    except (ValueError, OSError) as exc:
        print(f"ts16-emulator: {exc}", file=sys.stderr)
        return 2
    config = EmulatorConfig(
        baud=args.baud,
        latency_s=args.latency_s,
        sigma_angle_rad=args.sigma_angle_mgon * 1e-3 * GON_RAD,
        sigma_atr_m=args.sigma_atr_mm * 1e-3,
        sigma_distance_m=args.sigma_distance_mm * 1e-3,
        edm_rate_hz=args.edm_rate_hz,
        clock_drift_ppm=args.clock_drift_ppm,
        accuracy_warning_fraction=args.accuracy_warning_fraction,
        search_s=args.search_s,
        fine_adjust_s=args.fine_adjust_s,
        seed=args.seed,
    )
    t0_unix_s = args.t0 if args.t0 is not None else time.time()
    model = TS16Model(config, trajectory, t0_unix_s, FaultState())
    workdir = Path(tempfile.mkdtemp(prefix="ts16-emulator-"))
    link: _PtyLink | _TcpLink
    if args.tcp_port is not None:
        link = _TcpLink(args.tcp_port)
        port_name = f"tcp://127.0.0.1:{link.port}"
    else:
        link = _PtyLink(args.link or workdir / "ttyTS16")
        port_name = str(link.link_path)
    control_path = args.control or workdir / "control.sock"
    truth = open(args.truth_log, "w") if args.truth_log else None
    server = EmulatorServer(model, link, control_path, scheduled, truth)
    print(port_name, flush=True)
    print(f"t0 {t0_unix_s:.6f}", flush=True)
    print(f"control {control_path}", flush=True)
    signal.signal(signal.SIGTERM, lambda *_: setattr(server, "running", False))
    try:
        server.run()
    except KeyboardInterrupt:
        pass
    finally:
        link.close()
        for path in (control_path, link.link_path if isinstance(link, _PtyLink) else None):
            if path is not None:
                with contextlib.suppress(OSError):
                    path.unlink()
        with contextlib.suppress(OSError):
            workdir.rmdir()  # only when empty: links the caller placed elsewhere stay
        if truth is not None:
            truth.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
