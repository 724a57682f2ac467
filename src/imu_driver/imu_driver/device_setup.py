"""Device setup over a serial port: config handshake, identity, outputs, baud rate, measurement.

Every exchange writes one Xbus message and reads frames until its Ack (or an Error) arrives.
Frames that come in between (MTData2 still streaming, a WakeUp after a reset) are handled or
passed on, never mistaken for the answer.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Protocol

from imu_driver.mtdata2 import TYPE_MASK, Xdi
from imu_driver.xbus_framing import Frame, FrameParser, Mid, build_frame

RATE_MAX = 0xFFFF
VALID_RATES_HZ = (1, 2, 4, 5, 8, 10, 16, 20, 25, 40, 50, 80, 100, 200, 400)
# outputs that are sent with every message whatever their rate field says
EVERY_MESSAGE_TYPES = {Xdi.PACKET_COUNTER, Xdi.SAMPLE_TIME_FINE, Xdi.SAMPLE_TIME_COARSE,
                       Xdi.UTC_TIME, Xdi.STATUS_BYTE, Xdi.STATUS_WORD}

BAUD_CODES = {4_000_000: 0x0D, 3_686_400: 0x0E, 2_000_000: 0x0C, 921_600: 0x80, 460_800: 0x00,
              230_400: 0x01, 115_200: 0x02, 57_600: 0x04}
BAUD_FROM_CODE = {**{v: k for k, v in BAUD_CODES.items()}, 0x0A: 921_600}
PORT_CONFIG_ENABLE = 0x0001_0000  # as in the TriggerIndication guide's 921k6 example

ERROR_TEXT = {3: "period out of range", 4: "invalid message", 30: "timer overflow",
              32: "bad baud rate", 33: "bad parameter", 40: "device error",
              41: "more data than the bus can handle (baud too low)", 42: "buffer overflow"}


class SerialLike(Protocol):
    """What the setup needs of a port (pyserial's ``Serial`` fits)."""

    def write(self, data: bytes, /) -> int | None: ...

    def read(self, size: int = 1, /) -> bytes: ...

    @property
    def in_waiting(self) -> int: ...


class DeviceError(RuntimeError):
    """The device answered with an Error message, or did not answer."""

    def __init__(self, message: str, code: int | None = None) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class DeviceInfo:
    """Identity of the connected MTi."""

    device_id: int
    product_code: str
    firmware: str


def parse_device_id(data: bytes) -> int:
    """DeviceID payload: 4 bytes, or 8 bytes on the MTi-600 series (4 zero bytes + ID)."""
    if len(data) not in (4, 8):
        raise DeviceError(f"DeviceID of {len(data)} bytes")
    return int.from_bytes(data, "big")


def parse_firmware(data: bytes) -> str:
    """FirmwareRev payload: major, minor, revision (+ u32 build, u32 SCM on newer firmware)."""
    if len(data) < 3:
        raise DeviceError(f"FirmwareRev of {len(data)} bytes")
    text = f"{data[0]}.{data[1]}.{data[2]}"
    if len(data) >= 11:
        build, scm = struct.unpack(">II", data[3:11])
        text += f" build {build} rev {scm}"
    return text


def encode_output_configuration(pairs: Iterable[tuple[int, int | None]]) -> bytes:
    """``(xdi, rate_hz)`` pairs to a SetOutputConfiguration payload (``None`` = max)."""
    return b"".join(struct.pack(">HH", xdi, RATE_MAX if r is None else r) for xdi, r in pairs)


def parse_output_configuration(data: bytes) -> list[tuple[int, int | None]]:
    """OutputConfiguration payload to ``(xdi, rate_hz)`` pairs; 0 and 0xFFFF read as ``None``."""
    if len(data) % 4:
        raise DeviceError(f"OutputConfiguration of {len(data)} bytes")
    pairs = []
    for xdi, rate in struct.iter_unpack(">HH", data):
        pairs.append((xdi, None if rate in (0, RATE_MAX) else rate))
    return pairs


def imu_outputs(rate_hz: int, delta: bool = True, rate: bool = True, temperature: bool = True,
                number_format: int = 0, orientation: bool = False
                ) -> list[tuple[int, int | None]]:
    """The driver's output set: counter, time, delta and/or rate outputs, status, temperature,
    and the device's orientation quaternion (sensor frame in ENU) when asked for."""
    pairs: list[tuple[int, int | None]] = [(Xdi.PACKET_COUNTER, None),
                                           (Xdi.SAMPLE_TIME_FINE, None)]
    if delta:
        pairs += [(Xdi.DELTA_Q | number_format, rate_hz), (Xdi.DELTA_V | number_format, rate_hz)]
    if rate:
        pairs += [(Xdi.RATE_OF_TURN | number_format, rate_hz),
                  (Xdi.ACCELERATION | number_format, rate_hz)]
    if orientation:
        pairs.append((Xdi.QUATERNION | number_format, rate_hz))
    pairs.append((Xdi.STATUS_WORD, None))
    if temperature:
        pairs.append((Xdi.TEMPERATURE | number_format, rate_hz))
    return pairs


IMU_TYPES = {Xdi.DELTA_Q, Xdi.DELTA_V, Xdi.RATE_OF_TURN, Xdi.ACCELERATION}


def check_acked_outputs(requested: Sequence[tuple[int, int | None]],
                        acked: Sequence[tuple[int, int | None]]) -> list[str]:
    """Compare the Ack with the request.

    Returns
    -------
    list of str
        Rates the device changed on auxiliary outputs (temperature ...), for diagnostics.

    Raises
    ------
    DeviceError
        If a requested output is missing, or an IMU output (DeltaQ/DeltaV, rate of turn,
        acceleration) does not run at the requested rate.
    """
    got = dict(acked)
    warnings = []
    for xdi, rate in requested:
        if xdi not in got:
            raise DeviceError(f"output 0x{xdi:04X} missing from the Ack")
        kind = xdi & TYPE_MASK
        if kind in EVERY_MESSAGE_TYPES or got[xdi] == rate:
            continue
        text = f"output 0x{xdi:04X}: asked {rate} Hz, device set {got[xdi]} Hz"
        if kind in IMU_TYPES:
            raise DeviceError(text)
        warnings.append(text)
    return warnings


def port_config_payload(baudrate: int) -> bytes:
    """SetPortConfig (0x8C) payload that puts both host ports at ``baudrate``."""
    if baudrate not in BAUD_CODES:
        raise ValueError(f"unsupported baud rate {baudrate}")
    word = PORT_CONFIG_ENABLE | BAUD_CODES[baudrate]
    return struct.pack(">III", word, word, 0)


class MtiDevice:
    """Config-state conversation with an MTi over a serial port.

    Parameters
    ----------
    port
        An open port (pyserial ``Serial`` with a short read timeout).
    on_frame
        Receives frames that are not the awaited answer (MTData2 while entering Config).
    parser
        The frame parser to use (the driver shares its own, so the counters add up).
    """

    def __init__(self, port: SerialLike, on_frame: Callable[[Frame], None] | None = None,
                 parser: FrameParser | None = None) -> None:
        self.port = port
        self.parser = FrameParser() if parser is None else parser
        self.on_frame = on_frame
        self._pending: list[Frame] = []
        self.wakeups_acked = 0
        self.output_warnings: list[str] = []

    def send(self, mid: int, data: bytes = b"") -> None:
        """Write one message."""
        self.port.write(build_frame(mid, data))

    def _next_frame(self, deadline: float) -> Frame | None:
        while not self._pending:
            if time.monotonic() > deadline:
                return None
            chunk = self.port.read(max(1, self.port.in_waiting))
            if chunk:
                self._pending.extend(self.parser.feed(chunk))
        return self._pending.pop(0)

    def take_pending(self) -> list[Frame]:
        """Frames read after the last answer (the first MTData2 after GoToMeasurement)."""
        frames, self._pending = self._pending, []
        return frames

    def wait_for(self, mids: set[int], timeout_s: float) -> Frame | None:
        """Read until a frame with one of ``mids`` or an Error arrives, or the time is up.

        Raises
        ------
        DeviceError
            On an Error message from the device.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            frame = self._next_frame(deadline)
            if frame is None:
                return None
            if frame.mid == Mid.WAKEUP:
                # acking a WakeUp within 500 ms keeps the device in Config after a reset
                self.send(Mid.WAKEUP_ACK)
                self.wakeups_acked += 1
            if frame.mid in mids:
                return frame
            if frame.mid == Mid.ERROR:
                code = frame.data[0] if frame.data else None
                text = ERROR_TEXT.get(code or -1, "unknown error")
                raise DeviceError(f"device error {code}: {text}", code)
            if frame.mid != Mid.WAKEUP and self.on_frame is not None:
                self.on_frame(frame)

    def request(self, mid: int, data: bytes = b"", answer: int | None = None,
                timeout_s: float = 1.0, retries: int = 3) -> Frame:
        """Send a message and return its answer (MID + 1 unless ``answer`` is given).

        Raises
        ------
        DeviceError
            On an Error answer, or when every retry timed out.
        """
        want = mid + 1 if answer is None else answer
        for _ in range(retries):
            self.send(mid, data)
            frame = self.wait_for({want}, timeout_s)
            if frame is not None:
                return frame
        raise DeviceError(f"no answer 0x{want:02X} to message 0x{mid:02X}")

    def go_to_config(self, timeout_s: float = 0.5, retries: int = 8) -> None:
        """Enter Config state; the Ack may come after many MTData2 frames, so retry patiently."""
        self.request(Mid.GOTO_CONFIG, timeout_s=timeout_s, retries=retries)

    def read_info(self) -> DeviceInfo:
        """Device id, product code and firmware revision (Config state)."""
        device_id = parse_device_id(self.request(Mid.REQ_DID).data)
        product = self.request(Mid.REQ_PRODUCT_CODE).data.split(b"\0")[0]
        firmware = parse_firmware(self.request(Mid.REQ_FW_REV).data)
        return DeviceInfo(device_id, product.decode("ascii", "replace").strip(), firmware)

    def configure_outputs(self, pairs: Sequence[tuple[int, int | None]]
                          ) -> list[tuple[int, int | None]]:
        """Set the output configuration and check the rates the device acked.

        Changed rates of auxiliary outputs are kept in ``output_warnings``.

        Raises
        ------
        DeviceError
            If the device refused the set or changed the rate of an IMU output.
        """
        ack = self.request(Mid.SET_OUTPUT_CONFIGURATION, encode_output_configuration(pairs),
                           answer=Mid.OUTPUT_CONFIGURATION)
        acked = parse_output_configuration(ack.data)
        self.output_warnings = check_acked_outputs(pairs, acked)
        return acked

    def read_output_configuration(self) -> list[tuple[int, int | None]]:
        """The output configuration stored in the device."""
        ack = self.request(Mid.SET_OUTPUT_CONFIGURATION, answer=Mid.OUTPUT_CONFIGURATION)
        return parse_output_configuration(ack.data)

    def read_baudrate(self) -> int:
        """Host-port baud rate from ReqPortConfig (0x8C), or legacy ReqBaudrate (0x18)."""
        try:
            data = self.request(Mid.SET_PORT_CONFIG, retries=1).data
            return BAUD_FROM_CODE[struct.unpack(">I", data[:4])[0] & 0xFF]
        except DeviceError:
            data = self.request(Mid.REQ_BAUDRATE).data
            return BAUD_FROM_CODE[data[0]]

    def set_baudrate(self, baudrate: int) -> None:
        """Store a new host-port baud rate; it applies after `reset` (reopen the port then)."""
        self.request(Mid.SET_PORT_CONFIG, port_config_payload(baudrate))

    def reset(self) -> None:
        """Reset the device (it then sends WakeUp at its stored baud rate)."""
        self.request(Mid.RESET, retries=1)

    def go_to_measurement(self) -> None:
        """Leave Config state; MTData2 starts."""
        self.request(Mid.GOTO_MEASUREMENT)
