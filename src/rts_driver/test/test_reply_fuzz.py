"""Parser-facing input never crashes the driver: hypothesis over random and mutated replies.

The replies travel a real pseudo-terminal into real pyserial and geocompy; a responder thread
plays the instrument, answering the session's set-up properly and each measurement poll with
what hypothesis drew.
"""

from __future__ import annotations

import logging
import math
import os
import re
import threading
import time
import tty
from collections.abc import Callable, Iterator

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rts_driver import return_codes as rc
from rts_driver.clock_model import ClockModel
from rts_driver.connection import open_connection
from rts_driver.emulator import EmulatorConfig, TS16Model
from rts_driver.emulator_faults import FaultState, parse_fault
from rts_driver.geocom_session import GeoComSession, SessionSettings
from rts_driver.motion import builtin_circle
from rts_driver.tracking import DriverConfig, TrackingDriver

_REQ = re.compile(rb"%R1Q,(\d+),(\d+)")
Mutation = Callable[[bytes], bytes]


class Responder(threading.Thread):
    """The instrument end of a pty: proper answers, except for polls, which get ``mutate``."""

    def __init__(self, master_fd: int) -> None:
        super().__init__(daemon=True)
        self.fd = master_fd
        self.mutate: Mutation = lambda reply: reply
        self.running = True

    def run(self) -> None:
        buffer = b""
        while self.running:
            try:
                data = os.read(self.fd, 4096)
            except OSError:
                return
            buffer += data
            while b"\n" in buffer:
                line, _, buffer = buffer.partition(b"\n")
                match = _REQ.search(line)
                if not match:
                    continue
                rpc, trid = int(match.group(1)), match.group(2).decode()
                if rpc in (2167, 2108):
                    good = (
                        f"%R1P,0,{trid}:0,1.2345678901,1.5012345678,0.0000047124,0.000012,"
                        f"-0.000008,0.000003,21.9025026271,5002127.0"
                    ).encode()
                    reply = self.mutate(good)
                elif rpc == 108:
                    reply = f"%R1P,0,{trid}:0,10".encode()
                elif rpc == 6021:
                    reply = f"%R1P,0,{trid}:0,1".encode()
                else:
                    reply = f"%R1P,0,{trid}:0".encode()
                os.write(self.fd, reply + b"\r\n")


@pytest.fixture(scope="module")
def fuzz_session() -> Iterator[tuple[GeoComSession, Responder, TrackingDriver]]:
    master, slave = os.openpty()
    tty.setraw(slave)
    responder = Responder(master)
    responder.start()
    conn = open_connection("serial", port=os.ttyname(slave), timeout_s=0.3)
    session = GeoComSession(
        conn, SessionSettings(reply_timeout_s=0.3), logging.getLogger("test.fuzz")
    )
    published = []
    driver = TrackingDriver(DriverConfig(port=os.ttyname(slave)), published.append)
    yield session, responder, driver
    responder.running = False
    session.close()
    os.close(slave)
    os.close(master)


def _apply(ops: list[tuple[str, float, bytes]]) -> Mutation:
    def mutate(reply: bytes) -> bytes:
        data = bytearray(reply)
        for op, where, payload in ops:
            i = int(where * len(data)) if data else 0
            if op == "delete":
                del data[i : i + max(1, len(payload))]
            elif op == "insert":
                data[i:i] = payload
            elif op == "replace" and data:
                data[min(i, len(data) - 1)] = payload[0] if payload else 0x3F
            elif op == "truncate":
                del data[i:]
            elif op == "duplicate":
                data[i:i] = data[i : i + 8]
        return bytes(data)

    return mutate


_GEOCOM_CHARS = b"%R1P,:0123456789.-+eEnaif\"' \r\n\x00\xff;"
mutations = st.lists(
    st.tuples(
        st.sampled_from(["delete", "insert", "replace", "truncate", "duplicate"]),
        st.floats(0.0, 1.0),
        st.binary(max_size=6) | st.sampled_from([b",", b"nan", b"inf", b"1e308", b"-0", b":"]),
    ),
    min_size=1,
    max_size=4,
)
random_text = st.binary(max_size=120) | st.text(
    alphabet=[chr(c) for c in _GEOCOM_CHARS], max_size=120
).map(lambda s: s.encode("latin-1"))


def _check_one(session: GeoComSession, driver: TrackingDriver, lock_state: int) -> None:
    raw = session.measure()
    assert isinstance(raw.return_code, int)
    if raw.return_code in rc.COMMUNICATION_CODES:
        time.sleep(0.003)
        session.recover_link()
    obs = driver.handle_reply(raw, lock_state)
    if obs is not None:
        assert 0.0 <= obs.hz_rad < 2 * math.pi
        assert 0.0 < obs.zenith_rad <= math.pi
        assert math.isfinite(obs.stamp_s)
        if obs.distance_valid:
            assert 0.0 < obs.slope_distance_m < 10_000.0
        else:
            assert math.isnan(obs.slope_distance_m)
        assert obs.sigma_hz_rad > 0.0 and obs.sigma_zenith_rad > 0.0


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(ops=mutations)
def test_mutated_replies_never_crash(
    fuzz_session: tuple[GeoComSession, Responder, TrackingDriver],
    ops: list[tuple[str, float, bytes]],
) -> None:
    session, responder, driver = fuzz_session
    responder.mutate = _apply(ops)
    _check_one(session, driver, 1)


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=random_text)
def test_random_replies_never_crash(
    fuzz_session: tuple[GeoComSession, Responder, TrackingDriver], text: bytes
) -> None:
    session, responder, driver = fuzz_session
    responder.mutate = lambda _reply: text
    _check_one(session, driver, 1)


def test_good_reply_still_parses_after_the_fuzzing(
    fuzz_session: tuple[GeoComSession, Responder, TrackingDriver],
) -> None:
    session, responder, _driver = fuzz_session
    responder.mutate = lambda reply: reply
    session.recover_link()
    for _ in range(3):  # the first may still be out of step after the last fuzz example
        raw = session.measure()
        if raw.return_code == 0:
            break
        time.sleep(0.01)
        session.recover_link()
    assert raw.return_code == 0
    assert raw.hz_rad == pytest.approx(1.2345678901)
    assert raw.slope_distance_m == pytest.approx(21.9025026271)


@settings(max_examples=300, deadline=None)
@given(line=st.text(max_size=80) | st.from_regex(r"%R1Q,\d{1,6}(,\d{1,6}){0,2}:[-0-9.,e]{0,40}"))
def test_emulator_request_parser_never_raises(line: str) -> None:
    model = TS16Model(EmulatorConfig(), builtin_circle(duration_s=10.0), time.time(), FaultState())
    reply = model.handle(line, time.time())
    if reply is not None:
        assert reply.text.startswith("%R1P,")


@given(text=st.text(max_size=30))
def test_fault_parser_accepts_or_says_why(text: str) -> None:
    try:
        spec = parse_fault(text)
    except ValueError as exc:
        assert str(exc)
    else:
        assert spec.amount >= 0.0


@given(
    pairs=st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True),
            st.floats(allow_nan=True, allow_infinity=True),
        ),
        max_size=60,
    )
)
def test_clock_model_takes_any_pairs(pairs: list[tuple[float, float]]) -> None:
    model = ClockModel(min_pairs=5)
    for instrument_s, host_s in pairs:
        model.add(instrument_s, host_s)
    assert model.fit.n_pairs <= len(pairs)


def test_huge_number_field_does_not_escape_geocompy(
    fuzz_session: tuple[GeoComSession, Responder, TrackingDriver],
) -> None:
    # geocompy 1.0.0 converts the TrId with int() outside its try: > 4300 digits raise
    session, responder, driver = fuzz_session
    responder.mutate = lambda _reply: b"%R1P,0," + b"9" * 5000 + b":0,1.0,1.5,0,0,0,0,20.0,1.0"
    raw = session.measure()
    assert raw.return_code == rc.GRC_COM_FAILED
    assert driver.handle_reply(raw, 1) is None
    session.recover_link()
