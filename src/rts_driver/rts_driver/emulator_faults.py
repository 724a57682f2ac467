"""Faults the TS16 emulator can inject, and their text form.

A fault is written ``NAME[:AMOUNT][@T_S]``: on the command line (``--fault busy:5@3``, at
trajectory time 3 s) or as a line on the control interface (``busy 5`` or ``busy:5``, now).

| name        | amount            | effect                                                       |
|-------------|-------------------|--------------------------------------------------------------|
| no_target   | duration s (3)    | prism invisible: lock drops, searches fail with 8710          |
| lock_lost   | -                 | lock drops once (prism still findable by a search)            |
| angle_only  | replies (10)      | measurement replies are 1285 (angles, no distance), lock kept |
| busy        | replies (5)       | measurement replies are 1293 TMC_BUSY                         |
| malformed   | replies (1)       | measurement replies come back corrupted, terminator kept    |
| truncated   | replies (1)       | measurement replies stop half way, no terminator              |
| silence     | duration s (1.5)  | requests are read and never answered                          |
| drop_port   | duration s (1)    | the pseudo-terminal goes away and comes back (same link path) |
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

DURATION_FAULTS: dict[str, float] = {"no_target": 3.0, "silence": 1.5, "drop_port": 1.0}
COUNT_FAULTS: dict[str, int] = {"angle_only": 10, "busy": 5, "malformed": 1, "truncated": 1}
EVENT_FAULTS: frozenset[str] = frozenset({"lock_lost"})
FAULT_NAMES: frozenset[str] = frozenset(DURATION_FAULTS) | frozenset(COUNT_FAULTS) | EVENT_FAULTS

_SPEC = re.compile(r"^\s*([a-z_]+)(?:[:\s]+([0-9.eE+-]+))?(?:\s*@\s*([0-9.eE+-]+))?\s*$")


@dataclass(frozen=True)
class FaultSpec:
    """One fault: what, how much (s or replies), and when (trajectory time, s; None = now)."""

    name: str
    amount: float
    at_s: float | None = None


def parse_fault(text: str) -> FaultSpec:
    """Parse ``NAME[:AMOUNT][@T_S]``.

    Raises
    ------
    ValueError
        On an unknown fault name or a negative / non-numeric amount.
    """
    match = _SPEC.match(text)
    if not match:
        raise ValueError(f"fault must be NAME[:AMOUNT][@T_S], got {text!r}")
    name, amount_text, at_text = match.groups()
    if name not in FAULT_NAMES:
        raise ValueError(f"unknown fault {name!r}; known: {', '.join(sorted(FAULT_NAMES))}")
    try:
        if amount_text is not None:
            amount = float(amount_text)
        else:
            amount = float(DURATION_FAULTS.get(name, COUNT_FAULTS.get(name, 0)))
        at_s = float(at_text) if at_text is not None else None
    except ValueError as exc:
        raise ValueError(f"fault {text!r}: amount and time must be numbers") from exc
    if not amount >= 0.0:
        raise ValueError(f"fault {text!r}: amount must be >= 0")
    return FaultSpec(name=name, amount=amount, at_s=at_s)


@dataclass
class FaultState:
    """Active faults of the emulator: replies left for count faults, end times for durations."""

    replies_left: dict[str, int] = field(default_factory=dict)
    until_s: dict[str, float] = field(default_factory=dict)
    injected: dict[str, int] = field(default_factory=dict)

    def inject(self, spec: FaultSpec, now_s: float) -> None:
        """Activate ``spec`` at host time ``now_s`` (event faults are acted on by the caller)."""
        self.injected[spec.name] = self.injected.get(spec.name, 0) + 1
        if spec.name in COUNT_FAULTS:
            self.replies_left[spec.name] = self.replies_left.get(spec.name, 0) + int(spec.amount)
        elif spec.name in DURATION_FAULTS:
            self.until_s[spec.name] = max(self.until_s.get(spec.name, 0.0), now_s + spec.amount)

    def active(self, name: str, now_s: float) -> bool:
        """True while the duration fault ``name`` lasts."""
        return now_s < self.until_s.get(name, float("-inf"))

    def take(self, name: str) -> bool:
        """Use one reply of the count fault ``name``; True if one was left."""
        left = self.replies_left.get(name, 0)
        if left <= 0:
            return False
        self.replies_left[name] = left - 1
        return True
