"""MTData2 payloads: a table of outputs, a decoder and an encoder.

A payload is a list of packets ``XDI(u16) | size(u8) | data``. The XDI's bits 15-11 and 7-4
(mask 0xF8F0) name the output; bits 1-0 give the number format of float outputs (Float32,
Fp1220 = i32 / 2^20, Fp1632 = u32 fraction then i16 integer, Float64); bits 3-2 give the
coordinate system of orientation and velocity outputs. Unknown outputs are skipped by their
size. Decoded values are Python floats, ints, tuples of them, or named tuples.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

TYPE_MASK = 0xF8F0
FORMAT_MASK = 0x0003
COORDINATE_MASK = 0x000C

FLOAT32, FP1220, FP1632, FLOAT64 = 0, 1, 2, 3
FORMAT_NAMES = {FLOAT32: "Float32", FP1220: "FP1220", FP1632: "FP1632", FLOAT64: "Float64"}
FORMAT_SIZES_B = {FLOAT32: 4, FP1220: 4, FP1632: 6, FLOAT64: 8}
COORDINATE_NAMES = {0x0: "EastNorthUp", 0x4: "NorthEastDown", 0x8: "NorthWestUp"}


class Xdi:
    """Output identifiers (type bits only; OR a number format into float outputs)."""

    TEMPERATURE = 0x0810
    UTC_TIME = 0x1010
    PACKET_COUNTER = 0x1020
    SAMPLE_TIME_FINE = 0x1060
    SAMPLE_TIME_COARSE = 0x1070
    QUATERNION = 0x2010
    ROTATION_MATRIX = 0x2020
    EULER_ANGLES = 0x2030
    BARO_PRESSURE = 0x3010
    DELTA_V = 0x4010
    ACCELERATION = 0x4020
    FREE_ACCELERATION = 0x4030
    ACCELERATION_HR = 0x4040
    TRIGGER_IN_1 = 0x4810
    TRIGGER_IN_2 = 0x4820
    ALTITUDE_ELLIPSOID = 0x5020
    POSITION_ECEF = 0x5030
    LAT_LON = 0x5040
    GNSS_PVT_DATA = 0x7010
    RATE_OF_TURN = 0x8020
    DELTA_Q = 0x8030
    RATE_OF_TURN_HR = 0x8040
    MAGNETIC_FIELD = 0xC020
    VELOCITY_XYZ = 0xD010
    STATUS_BYTE = 0xE010
    STATUS_WORD = 0xE020


# float outputs: type -> (snake_case name, number of values, carries a coordinate system)
FLOAT_OUTPUTS: dict[int, tuple[str, int, bool]] = {
    Xdi.TEMPERATURE: ("temperature", 1, False),
    Xdi.QUATERNION: ("quaternion", 4, True),
    Xdi.ROTATION_MATRIX: ("rotation_matrix", 9, True),
    Xdi.EULER_ANGLES: ("euler_angles", 3, True),
    Xdi.DELTA_V: ("delta_v", 3, False),
    Xdi.ACCELERATION: ("acceleration", 3, False),
    Xdi.FREE_ACCELERATION: ("free_acceleration", 3, False),
    Xdi.ACCELERATION_HR: ("acceleration_hr", 3, False),
    Xdi.ALTITUDE_ELLIPSOID: ("altitude_ellipsoid", 1, False),
    Xdi.POSITION_ECEF: ("position_ecef", 3, False),
    Xdi.LAT_LON: ("lat_lon", 2, False),
    Xdi.RATE_OF_TURN: ("rate_of_turn", 3, False),
    Xdi.DELTA_Q: ("delta_q", 4, False),
    Xdi.RATE_OF_TURN_HR: ("rate_of_turn_hr", 3, False),
    Xdi.MAGNETIC_FIELD: ("magnetic_field", 3, False),
    Xdi.VELOCITY_XYZ: ("velocity_xyz", 3, True),
}


class UtcTime(NamedTuple):
    """UtcTime packet: flags bit 0 time of week valid, bit 1 week number valid, bit 2 UTC valid."""

    nanosecond: int
    year: int
    month: int
    day: int
    hour: int
    minute: int
    second: int
    flags: int

    def iso(self) -> str:
        """RFC 3339 text with the fraction's trailing zeros removed."""
        frac = f"{self.nanosecond:09d}".rstrip("0")
        return (f"{self.year:04d}-{self.month:02d}-{self.day:02d}T{self.hour:02d}:"
                f"{self.minute:02d}:{self.second:02d}" + (f".{frac}" if frac else "") + "Z")


class TriggerIn(NamedTuple):
    """TriggerIn packet: line, polarity, time stamp of the edge in microseconds, frame number."""

    line: int
    polarity: int
    timestamp_us: int
    frame_number: int


# GNSS PVT packet (u-blox NAV-PVT subset as the MTi forwards it), field name -> struct code
GNSS_PVT_FIELDS: tuple[tuple[str, str], ...] = (
    ("ITOW", "I"), ("Year", "H"), ("Month", "B"), ("Day", "B"), ("Hour", "B"), ("Min", "B"),
    ("Sec", "B"), ("Valid", "B"), ("TAcc", "I"), ("Nano", "i"), ("FixType", "B"),
    ("Flags", "B"), ("NumSV", "B"), ("Reserved1", "B"), ("Lon", "i"), ("Lat", "i"),
    ("Height", "i"), ("HMSL", "i"), ("HAcc", "I"), ("VAcc", "I"), ("VelN", "i"), ("VelE", "i"),
    ("VelD", "i"), ("GSpeed", "i"), ("HeadMot", "i"), ("SAcc", "I"), ("HeadAcc", "I"),
    ("HeadVeh", "i"), ("GDOP", "H"), ("PDOP", "H"), ("TDOP", "H"), ("VDOP", "H"), ("HDOP", "H"),
    ("NDOP", "H"), ("EDOP", "H"),
)
_GNSS_PVT = struct.Struct(">" + "".join(code for _, code in GNSS_PVT_FIELDS))

# fixed outputs: type -> (name, struct, value from the unpacked tuple, tuple from a value)
_FixedCodec = tuple[str, struct.Struct, Callable[[tuple[Any, ...]], Any],
                    Callable[[Any], tuple[Any, ...]]]


def _scalar(t: tuple[Any, ...]) -> Any:
    return t[0]


def _one(v: Any) -> tuple[Any, ...]:
    return (v,)


def _pvt_dict(t: tuple[Any, ...]) -> dict[str, int]:
    return dict(zip((name for name, _ in GNSS_PVT_FIELDS), t, strict=True))


def _pvt_tuple(v: dict[str, int]) -> tuple[Any, ...]:
    return tuple(v[name] for name, _ in GNSS_PVT_FIELDS)


FIXED_OUTPUTS: dict[int, _FixedCodec] = {
    Xdi.UTC_TIME: ("utc_time", struct.Struct(">IHBBBBBB"), lambda t: UtcTime(*t), tuple),
    Xdi.PACKET_COUNTER: ("packet_counter", struct.Struct(">H"), _scalar, _one),
    Xdi.SAMPLE_TIME_FINE: ("sample_time_fine", struct.Struct(">I"), _scalar, _one),
    Xdi.SAMPLE_TIME_COARSE: ("sample_time_coarse", struct.Struct(">I"), _scalar, _one),
    Xdi.BARO_PRESSURE: ("baro_pressure_pa", struct.Struct(">I"), _scalar, _one),
    Xdi.TRIGGER_IN_1: ("trigger_in_1", struct.Struct(">BBIH"), lambda t: TriggerIn(*t), tuple),
    Xdi.TRIGGER_IN_2: ("trigger_in_2", struct.Struct(">BBIH"), lambda t: TriggerIn(*t), tuple),
    Xdi.GNSS_PVT_DATA: ("gnss_pvt_data", _GNSS_PVT, _pvt_dict, _pvt_tuple),
    Xdi.STATUS_BYTE: ("status_byte", struct.Struct(">B"), _scalar, _one),
    Xdi.STATUS_WORD: ("status_word", struct.Struct(">I"), _scalar, _one),
}

OUTPUT_NAMES: dict[int, str] = {
    **{k: v[0] for k, v in FLOAT_OUTPUTS.items()},
    **{k: v[0] for k, v in FIXED_OUTPUTS.items()},
}

_FP1220_SCALE = 2.0**-20
_FP1632_SCALE = 2.0**-32


class Codec(NamedTuple):
    """How one full XDI (type, format, coordinates) is packed."""

    name: str
    size_b: int
    decode: Callable[[bytes | memoryview], Any]
    encode: Callable[[Any], bytes]


def _float_codec(name: str, count: int, fmt: int) -> Codec:
    """Codec of a float output with ``count`` values in number format ``fmt``."""
    if fmt == FP1220:
        s = struct.Struct(f">{count}i")

        def dec(b: bytes | memoryview) -> Any:
            return tuple(v * _FP1220_SCALE for v in s.unpack(b))

        def enc(v: Any) -> bytes:
            return s.pack(*(round(x * 2**20) for x in v))
    elif fmt == FP1632:
        s = struct.Struct(">" + "Ih" * count)

        def dec(b: bytes | memoryview) -> Any:
            u = s.unpack(b)
            return tuple(u[i + 1] + u[i] * _FP1632_SCALE for i in range(0, 2 * count, 2))

        def enc(v: Any) -> bytes:
            parts: list[int] = []
            for x in v:
                fixed = round(x * 2**32)
                parts += [fixed & 0xFFFFFFFF, fixed >> 32]
            return s.pack(*parts)
    else:
        s = struct.Struct(f">{count}{'f' if fmt == FLOAT32 else 'd'}")
        dec = s.unpack

        def enc(v: Any) -> bytes:
            return s.pack(*v)

    if count == 1:
        def dec1(b: bytes | memoryview) -> Any:
            return dec(b)[0]

        def enc1(v: Any) -> bytes:
            return enc((v,))
        return Codec(name, s.size, dec1, enc1)
    return Codec(name, s.size, dec, enc)


_CODECS: dict[int, Codec | None] = {}


def codec(xdi: int) -> Codec | None:
    """The codec of a full XDI, or ``None`` for an output this table does not know."""
    try:
        return _CODECS[xdi]
    except KeyError:
        pass
    kind = xdi & TYPE_MASK
    c: Codec | None = None
    if kind in FLOAT_OUTPUTS:
        name, count, _ = FLOAT_OUTPUTS[kind]
        c = _float_codec(name, count, xdi & FORMAT_MASK)
    elif kind in FIXED_OUTPUTS and xdi == kind:
        name, s, from_t, to_t = FIXED_OUTPUTS[kind]
        c = Codec(name, s.size, lambda b, s=s, f=from_t: f(s.unpack(b)),
                  lambda v, s=s, g=to_t: s.pack(*g(v)))
    _CODECS[xdi] = c
    return c


def output_label(xdi: int) -> str:
    """Human label of an XDI, e.g. ``EulerAngles(EastNorthUp,Float32)`` (for dumps and tests)."""
    kind = xdi & TYPE_MASK
    name = OUTPUT_NAMES.get(kind, f"0x{xdi:04X}")
    if kind in FLOAT_OUTPUTS:
        parts = []
        if FLOAT_OUTPUTS[kind][2]:
            parts.append(COORDINATE_NAMES.get(xdi & COORDINATE_MASK, "?"))
        parts.append(FORMAT_NAMES[xdi & FORMAT_MASK])
        return f"{name}({','.join(parts)})"
    return name


class Packet(NamedTuple):
    """One decoded packet (``name`` is ``None`` and ``value`` the raw bytes when unknown)."""

    xdi: int
    name: str | None
    value: Any


class MtData2Error(ValueError):
    """The payload's packet sizes do not tile it, or a known packet has the wrong size."""


def decode_packets(data: bytes | memoryview) -> list[Packet]:
    """Decode every packet of an MTData2 payload, in order.

    Raises
    ------
    MtData2Error
        If the packets overrun the payload or a known output has an unexpected size.
    """
    out: list[Packet] = []
    pos, n = 0, len(data)
    while pos < n:
        if pos + 3 > n:
            raise MtData2Error("truncated packet header")
        xdi = (data[pos] << 8) | data[pos + 1]
        size = data[pos + 2]
        start, pos = pos + 3, pos + 3 + size
        if pos > n:
            raise MtData2Error(f"packet 0x{xdi:04X} overruns the payload")
        c = codec(xdi)
        if c is None:
            out.append(Packet(xdi, None, bytes(data[start:pos])))
        elif c.size_b != size:
            raise MtData2Error(f"packet 0x{xdi:04X}: {size} bytes, expected {c.size_b}")
        else:
            out.append(Packet(xdi, c.name, c.decode(data[start:pos])))
    return out


def decode_mtdata2(data: bytes | memoryview) -> dict[str, Any]:
    """Decode an MTData2 payload to ``{output name: value}``; unknown packets are skipped.

    The driver's hot path: the same walk as `decode_packets`, written out because building a
    `Packet` per packet and a dict from them costs 40 % of the decoding throughput.

    Raises
    ------
    MtData2Error
        See `decode_packets`.
    """
    out: dict[str, Any] = {}
    pos, n = 0, len(data)
    codecs = _CODECS
    while pos < n:
        if pos + 3 > n:
            raise MtData2Error("truncated packet header")
        xdi = (data[pos] << 8) | data[pos + 1]
        size = data[pos + 2]
        start, pos = pos + 3, pos + 3 + size
        if pos > n:
            raise MtData2Error(f"packet 0x{xdi:04X} overruns the payload")
        c = codecs[xdi] if xdi in codecs else codec(xdi)
        if c is None:
            continue
        if c.size_b != size:
            raise MtData2Error(f"packet 0x{xdi:04X}: {size} bytes, expected {c.size_b}")
        out[c.name] = c.decode(data[start:pos])
    return out


def encode_mtdata2(packets: Iterable[tuple[int, Any]]) -> bytes:
    """Encode ``(xdi, value)`` pairs to an MTData2 payload; a ``bytes`` value is sent raw."""
    parts: list[bytes] = []
    for xdi, value in packets:
        if isinstance(value, bytes | bytearray):
            body = bytes(value)
        else:
            c = codec(xdi)
            if c is None:
                raise ValueError(f"no codec for XDI 0x{xdi:04X}; pass raw bytes")
            body = c.encode(value)
        if len(body) > 255:
            raise ValueError("a packet carries at most 255 bytes")
        parts.append(struct.pack(">HB", xdi, len(body)) + body)
    return b"".join(parts)
