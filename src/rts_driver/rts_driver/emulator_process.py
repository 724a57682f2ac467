"""Run ``ts16-emulator`` as a child process: for tests, the benchmark and the demo.

>>> with EmulatorProcess(["--baud", "115200"]) as emu:
...     emu.port           # pseudo-terminal path to give the driver
...     emu.command("busy 5")
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path
from types import TracebackType


class EmulatorProcess:
    """The emulator in a subprocess; reads its port, t0 and control socket from stdout.

    Parameters
    ----------
    args : list[str]
        Command-line arguments of ``ts16-emulator``.
    startup_timeout_s : float
        How long to wait for the emulator's first lines.
    """

    def __init__(self, args: list[str] | None = None, startup_timeout_s: float = 20.0) -> None:
        self.args = list(args or [])
        self.startup_timeout_s = startup_timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.port = ""
        self.t0_unix_s = float("nan")
        self.control_path: Path | None = None

    def start(self) -> EmulatorProcess:
        """Start the process and wait for its three header lines."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "rts_driver.emulator", *self.args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        assert self.proc.stdout is not None
        lines = []
        for _ in range(3):
            line = self.proc.stdout.readline()
            if not line:
                err = self.proc.stderr.read() if self.proc.stderr else ""
                self.stop()
                raise RuntimeError(f"ts16-emulator did not start: {err.strip()}")
            lines.append(line.strip())
        self.port = lines[0]
        self.t0_unix_s = float(lines[1].split()[1])
        self.control_path = Path(lines[2].split(maxsplit=1)[1])
        return self

    def command(self, line: str, timeout_s: float = 5.0) -> str:
        """Send one control command over the control socket; return the answer line."""
        assert self.control_path is not None
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.settimeout(timeout_s)
            sock.connect(str(self.control_path))
            sock.sendall(line.encode() + b"\n")
            data = b""
            while not data.endswith(b"\n"):
                chunk = sock.recv(4096)
                if not chunk:
                    break
                data += chunk
        return data.decode().strip()

    def stop(self) -> None:
        """Terminate the emulator (SIGTERM to its own pid, then SIGKILL if needed)."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5.0)
        for stream in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()

    def __enter__(self) -> EmulatorProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
