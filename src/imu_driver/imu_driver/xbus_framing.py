"""Xbus framing: build frames, check checksums, and cut a byte stream into frames.

A frame is ``FA | BID | MID | LEN | [EXT_hi EXT_lo] | DATA | CS`` (big-endian). ``LEN = 0xFF``
announces a 16-bit extended length (255..2048). The checksum makes the sum of every byte after
the preamble, itself included, 0 mod 256.

The parser never trusts a claimed length: a candidate that fails its checks (length out of
range, bad checksum, inconsistent MTData2 packets) costs exactly one byte, and the scan goes
on from the next byte. So a valid frame that follows garbage is always found.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

PREAMBLE = 0xFA
BID_MASTER = 0xFF
MAX_NORMAL_LENGTH = 254
EXTENDED_LENGTH_MARK = 0xFF
MAX_EXTENDED_LENGTH = 2048
_SYNC = bytes((PREAMBLE, BID_MASTER))


class Mid:
    """Message identifiers used by the driver and the emulator (MT Low Level doc 5.3)."""

    REQ_DID = 0x00
    DEVICE_ID = 0x01
    REQ_FW_REV = 0x12
    FIRMWARE_REV = 0x13
    REQ_BAUDRATE = 0x18
    REQ_BAUDRATE_ACK = 0x19
    REQ_PRODUCT_CODE = 0x1C
    PRODUCT_CODE = 0x1D
    GOTO_MEASUREMENT = 0x10
    GOTO_MEASUREMENT_ACK = 0x11
    GOTO_CONFIG = 0x30
    GOTO_CONFIG_ACK = 0x31
    MTDATA2 = 0x36
    WAKEUP = 0x3E
    WAKEUP_ACK = 0x3F
    RESET = 0x40
    RESET_ACK = 0x41
    ERROR = 0x42
    WARNING = 0x43
    SET_OUTPUT_CONFIGURATION = 0xC0
    OUTPUT_CONFIGURATION = 0xC1
    SET_PORT_CONFIG = 0x8C
    PORT_CONFIG = 0x8D


class Frame(NamedTuple):
    """One checked Xbus frame."""

    bid: int
    mid: int
    data: bytes


def checksum(body: bytes | bytearray) -> int:
    """Checksum byte for ``body`` = the bytes from BID to the last data byte."""
    return -sum(body) & 0xFF


def build_frame(mid: int, data: bytes = b"", bid: int = BID_MASTER,
                extended: bool | None = None) -> bytes:
    """Encode one frame.

    Parameters
    ----------
    mid, data, bid
        Message id, payload and bus id.
    extended
        Force the extended-length form (``True``) or the normal one (``False``); by default the
        extended form is used only when the payload exceeds 254 bytes.

    Returns
    -------
    bytes
        The frame, preamble to checksum.
    """
    n = len(data)
    if extended is None:
        extended = n > MAX_NORMAL_LENGTH
    if n > MAX_EXTENDED_LENGTH or (not extended and n > MAX_NORMAL_LENGTH):
        raise ValueError(f"payload of {n} bytes does not fit this frame form")
    if extended:
        header = bytes((bid, mid, EXTENDED_LENGTH_MARK, n >> 8, n & 0xFF))
    else:
        header = bytes((bid, mid, n))
    body = header + bytes(data)
    return bytes((PREAMBLE,)) + body + bytes((checksum(body),))


def mtdata2_consistent(data: bytes | bytearray | memoryview) -> bool:
    """True if the MTData2 packet sizes tile the payload exactly (XDI u16, size u8, data)."""
    pos, n = 0, len(data)
    while pos < n:
        if pos + 3 > n:
            return False
        pos += 3 + data[pos + 2]
    return pos == n


VALID, INCOMPLETE, BAD_LENGTH, BAD_CHECKSUM, BAD_PACKETS = 1, 0, -1, -2, -3


def frame_at(buf: bytes | bytearray, pos: int) -> tuple[int, int, int]:
    """Check the candidate frame whose preamble is ``buf[pos]``.

    Returns
    -------
    tuple of int
        ``(start, end, status)``: the frame's data is ``buf[start:end - 1]`` (the checksum is
        ``buf[end - 1]``). ``status`` is ``VALID``, ``INCOMPLETE`` (the candidate needs bytes
        beyond the buffer), or ``BAD_LENGTH``, ``BAD_CHECKSUM``, ``BAD_PACKETS`` (MTData2
        packet sizes do not tile the payload).
    """
    n = len(buf)
    if pos + 4 > n:
        return (0, 0, INCOMPLETE)
    length = buf[pos + 3]
    start = pos + 4
    if length == EXTENDED_LENGTH_MARK:
        if pos + 6 > n:
            return (0, 0, INCOMPLETE)
        length = (buf[pos + 4] << 8) | buf[pos + 5]
        start = pos + 6
        if length > MAX_EXTENDED_LENGTH:
            return (start, start, BAD_LENGTH)
    end = start + length + 1
    if end > n:
        return (start, end, INCOMPLETE)
    if sum(buf[pos + 1:end]) & 0xFF:
        return (start, end, BAD_CHECKSUM)
    if buf[pos + 2] == Mid.MTDATA2 and not mtdata2_consistent(memoryview(buf)[start:end - 1]):
        return (start, end, BAD_PACKETS)
    return (start, end, VALID)


@dataclass
class FramingStats:
    """Counters of what the parser met, for diagnostics."""

    frames: int = 0
    checksum_errors: int = 0
    length_errors: int = 0
    packet_errors: int = 0
    extended_frames: int = 0
    skipped_bytes: int = 0
    bytes_in: int = 0


class FrameParser:
    """Incremental Xbus parser: feed it chunks, get checked frames back.

    Notes
    -----
    Only frames with BID 0xFF are looked for (the device echoes the host's 0xFF, and MTData2
    always carries it). The parser never raises on input bytes.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = FramingStats()

    def feed(self, chunk: bytes | bytearray) -> list[Frame]:
        """Append ``chunk`` and return every frame now complete, in stream order."""
        buf = self._buf
        buf += chunk
        stats = self.stats
        stats.bytes_in += len(chunk)
        frames: list[Frame] = []
        pos = 0
        n = len(buf)
        while True:
            sync = buf.find(_SYNC, pos)
            if sync < 0:
                # keep a trailing preamble: its BID may come in the next chunk
                keep = n - 1 if n and buf[-1] == PREAMBLE else n
                stats.skipped_bytes += max(keep - pos, 0)
                pos = max(keep, pos)
                break
            stats.skipped_bytes += sync - pos
            pos = sync
            start, end, status = frame_at(buf, pos)
            if status == INCOMPLETE:
                break
            if status != VALID:
                if status == BAD_CHECKSUM:
                    stats.checksum_errors += 1
                elif status == BAD_LENGTH:
                    stats.length_errors += 1
                else:
                    stats.packet_errors += 1
                stats.skipped_bytes += 1
                pos += 1
                continue
            frames.append(Frame(buf[pos + 1], buf[pos + 2], bytes(buf[start:end - 1])))
            stats.frames += 1
            if start - pos == 6:
                stats.extended_frames += 1
            pos = end
        del buf[:pos]
        return frames

    @property
    def pending_bytes(self) -> int:
        """Bytes held back, waiting for the rest of a candidate frame."""
        return len(self._buf)

    def reset(self) -> None:
        """Forget buffered bytes (after reopening a port); the counters stay."""
        self._buf.clear()
