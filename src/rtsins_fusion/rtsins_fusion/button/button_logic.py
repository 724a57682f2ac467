"""Classification of the pole's button: debounce raw level changes, then short or long press.

ROS-free. The caller feeds raw level changes of the line (from a GPIO edge event or a test
backend) with their time on one monotonic timebase, and calls :meth:`PressClassifier.poll`
now and then so that a level that has stayed put long enough is committed.

Debounce is by stable level: a new level is accepted only after it has held for
``debounce_s`` without another change. The time of the transition is the *first* edge of the
burst that led to it, so contact bounce neither shortens nor lengthens a press.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum


class PressKind(Enum):
    """What a press asks for."""

    SHORT = 0
    """Measure a static point."""
    LONG = 1
    """Start or stop a path."""


@dataclass(frozen=True)
class Press:
    """One classified press of the button.

    Attributes
    ----------
    kind : PressKind
        Short or long press.
    duration_s : float
        How long the button was held down (debounced), s.
    pressed_s : float
        Time of the press, s, on the caller's timebase.
    released_s : float
        Time of the release, s, on the caller's timebase.
    """

    kind: PressKind
    duration_s: float
    pressed_s: float
    released_s: float


@dataclass(frozen=True)
class PressConfig:
    """Parameters of the classification.

    Attributes
    ----------
    debounce_s : float
        A level must hold this long before it is accepted, s.
    long_press_s : float
        Presses held at least this long are long presses, s.
    max_press_s : float
        Presses held longer are rejected (stuck button, pole leaning on the button), s.
    """

    debounce_s: float = 0.03
    long_press_s: float = 1.0
    max_press_s: float = 10.0

    def __post_init__(self) -> None:
        """Refuse parameters that cannot classify anything."""
        if not (math.isfinite(self.debounce_s) and self.debounce_s >= 0.0):
            raise ValueError(f"debounce_s must be finite and >= 0, got {self.debounce_s}")
        if not (math.isfinite(self.long_press_s) and self.long_press_s > self.debounce_s):
            raise ValueError(
                f"long_press_s must exceed debounce_s ({self.debounce_s} s), "
                f"got {self.long_press_s}"
            )
        if not self.max_press_s > self.long_press_s:
            raise ValueError(
                f"max_press_s must exceed long_press_s ({self.long_press_s} s), "
                f"got {self.max_press_s}"
            )


@dataclass
class PressCounters:
    """What the classifier dropped, by reason (reported in diagnostics)."""

    glitches: int = 0
    """Level changes that did not hold for the debounce time."""
    too_long: int = 0
    """Presses held longer than max_press_s."""
    out_of_order: int = 0
    """Level changes with a time before the previous one (ignored)."""


@dataclass
class PressClassifier:
    """Turn raw level changes of the button line into presses.

    Parameters
    ----------
    config : PressConfig
        Debounce and press-length limits.
    pressed : bool
        Level of the line at start (True = held down).
    """

    config: PressConfig = field(default_factory=PressConfig)
    pressed: bool = False
    counters: PressCounters = field(default_factory=PressCounters)

    def __post_init__(self) -> None:
        """Start from a stable level, with no burst under way."""
        self._raw = self.pressed
        self._last_change_s = -math.inf
        self._burst_start_s: float | None = None
        # a button held at start has no known press time: its release is not a press
        self._pressed_since_s: float | None = None

    def edge(self, t_s: float, pressed: bool) -> list[Press]:
        """Feed a raw level of the line at time ``t_s``.

        Parameters
        ----------
        t_s : float
            Time of the edge, s, monotonic timebase.
        pressed : bool
            Level after the edge (True = held down).

        Returns
        -------
        list of Press
            Presses completed by committing an earlier level (usually empty).
        """
        if t_s < self._last_change_s:
            self.counters.out_of_order += 1
            return []
        presses = self.poll(t_s)
        if pressed == self._raw:
            return presses  # repeated level (e.g. two edges merged by the kernel): no change
        self._raw = pressed
        self._last_change_s = t_s
        if self._burst_start_s is None:
            self._burst_start_s = t_s
        return presses

    def poll(self, now_s: float) -> list[Press]:
        """Commit a level that has held for the debounce time by ``now_s``.

        Parameters
        ----------
        now_s : float
            Current time, s, on the same timebase as the edges.

        Returns
        -------
        list of Press
            The press completed by this commit, if any.
        """
        if self._burst_start_s is None or now_s - self._last_change_s < self.config.debounce_s:
            return []
        transition_s = self._burst_start_s
        self._burst_start_s = None
        if self._raw == self.pressed:
            # the line bounced back to the accepted level: a glitch, not a press
            self.counters.glitches += 1
            return []
        self.pressed = self._raw
        if self.pressed:
            self._pressed_since_s = transition_s
            return []
        if self._pressed_since_s is None:
            return []
        pressed_s, self._pressed_since_s = self._pressed_since_s, None
        duration_s = transition_s - pressed_s
        if duration_s > self.config.max_press_s:
            self.counters.too_long += 1
            return []
        kind = PressKind.LONG if duration_s >= self.config.long_press_s else PressKind.SHORT
        return [Press(kind, duration_s, pressed_s, transition_s)]
