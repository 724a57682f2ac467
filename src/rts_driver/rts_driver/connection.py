"""geocompy connections that remember when each reply arrived, and whether the port broke.

The framing stays geocompy's; these subclasses only add what the driver needs around it:
the host receive time of a reply's last byte, its length (for the transmission time), a
record of port-level failures (so a lost port is told apart from a bad reply), input
flushing after a timeout, and protection against two geocompy 1.0.0 quirks (a closed TCP peer
makes ``SocketConnection._receive_chunked`` spin forever; non-ASCII bytes raise in decode).
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

import serial
from geocompy.communication import SerialConnection, SocketConnection

Clock = Callable[[], float]


@dataclass
class ReceiveRecord:
    """The last exchange: host times (s, CLOCK_REALTIME) and sizes (bytes, with terminator).

    ``send_time_s`` is taken after the request was handed to the OS, ``receive_time_s`` after
    the reply's last byte was read; both can only be late, never early.
    """

    receive_time_s: float = float("nan")
    n_bytes: int = 0
    send_time_s: float = float("nan")
    request_bytes: int = 0


class _Stamping:
    """What both connections add to geocompy's: stamps, lost-port record, lenient decoding.

    Mixed in before the geocompy class, so ``super()`` reaches its send and receive.
    """

    eombytes: bytes
    eoabytes: bytes

    def _init_stamping(self, clock: Clock) -> None:
        self.clock = clock
        self.last = ReceiveRecord()
        self.port_error: BaseException | None = None

    def send_binary(self, data: bytes) -> None:
        self.last = ReceiveRecord()
        try:
            super().send_binary(data)  # type: ignore[misc]
        except TimeoutError:
            raise
        except OSError as exc:  # SerialException and ConnectionError are OSErrors
            self.port_error = exc
            raise ConnectionError(f"write failed: {exc}") from exc
        self.last.send_time_s = self.clock()
        self.last.request_bytes = len(data) + (
            0 if data.endswith(self.eombytes) else len(self.eombytes)
        )

    def receive_binary(self) -> bytes:
        try:
            answer: bytes = super().receive_binary()  # type: ignore[misc]
        except TimeoutError:
            raise  # an OSError too, but a silent instrument, not a lost port
        except OSError as exc:
            self.port_error = exc
            raise ConnectionError(f"read failed: {exc}") from exc
        self.last.receive_time_s = self.clock()
        self.last.n_bytes = len(answer) + len(self.eoabytes)
        return answer

    def exchange(self, cmd: str) -> str:
        # bytes outside ASCII become U+FFFD, so geocompy reports COM_CANT_DECODE
        data = cmd.encode("ascii", "ignore")
        return self.exchange_binary(data).decode("ascii", "replace")  # type: ignore[attr-defined]


class StampedSerialConnection(_Stamping, SerialConnection):
    """A geocompy serial connection (USB, RS232, Bluetooth SPP) with receive stamps.

    Parameters
    ----------
    port : serial.Serial
        An open pyserial port.
    clock : Clock
        Host clock to stamp with (``time.time``: the NTP-disciplined realtime clock).
    """

    def __init__(self, port: serial.Serial, clock: Clock = time.time) -> None:
        SerialConnection.__init__(self, port)
        self._init_stamping(clock)

    def flush_input(self) -> None:
        """Drop whatever is in the receive buffer (late or partial replies)."""
        with contextlib.suppress(serial.SerialException, OSError):
            self._port.reset_input_buffer()
        self._timeout_counter = 0

    def set_timeout(self, timeout_s: float) -> None:
        """Read timeout of the port, s."""
        self._port.timeout = timeout_s

    def close(self) -> None:
        with contextlib.suppress(serial.SerialException, OSError):
            super().close()


class StampedSocketConnection(_Stamping, SocketConnection):
    """A geocompy TCP connection (the TS16's WLAN) with receive stamps.

    Parameters
    ----------
    sock : socket.socket
        A connected TCP socket with a timeout.
    clock : Clock
        Host clock to stamp with.
    """

    def __init__(self, sock: socket.socket, clock: Clock = time.time) -> None:
        SocketConnection.__init__(self, sock)
        self._init_stamping(clock)

    def _receive_chunked(self) -> bytes:
        while self.eoabytes not in self._receiver_buffer:
            data = self.socket.recv(self._chunk)
            if not data:
                # geocompy would loop on a closed peer; a closed peer is a lost port
                raise ConnectionResetError("peer closed the connection")
            self._receiver_buffer += data
        return super()._receive_chunked()

    def flush_input(self) -> None:
        """Drop buffered and pending bytes without blocking."""
        self._receiver_buffer = b""
        self._timeout_counter = 0
        with contextlib.suppress(OSError):
            while select.select([self.socket], [], [], 0.0)[0]:
                if not self.socket.recv(4096):
                    break

    def set_timeout(self, timeout_s: float) -> None:
        """Receive timeout of the socket, s."""
        self.socket.settimeout(timeout_s)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            super().close()
        with contextlib.suppress(OSError):
            self.socket.close()


StampedConnection = StampedSerialConnection | StampedSocketConnection


def open_connection(
    kind: str,
    *,
    port: str = "",
    baudrate: int = 115200,
    tcp_host: str = "",
    tcp_port: int = 1212,
    timeout_s: float = 1.0,
    clock: Clock = time.time,
) -> StampedConnection:
    """Open the link to the instrument.

    Parameters
    ----------
    kind : str
        ``"serial"`` (USB, RS232, Bluetooth SPP: any serial device path) or ``"tcp"``.
    port, baudrate : str, int
        Serial device and line rate (8N1).
    tcp_host, tcp_port : str, int
        Address of the instrument's GeoCOM TCP server.
    timeout_s : float
        Read timeout, s.
    clock : Clock
        Host clock for receive stamps.

    Raises
    ------
    ValueError
        On an unknown ``kind``.
    OSError
        If the port cannot be opened (pyserial's SerialException is an OSError).
    """
    if kind == "serial":
        ser = serial.Serial(port=port, baudrate=baudrate, timeout=timeout_s, write_timeout=1.0)
        return StampedSerialConnection(ser, clock)
    if kind == "tcp":
        sock = socket.create_connection((tcp_host, tcp_port), timeout=timeout_s)
        sock.settimeout(timeout_s)
        return StampedSocketConnection(sock, clock)
    raise ValueError(f"connection must be 'serial' or 'tcp', got {kind!r}")
