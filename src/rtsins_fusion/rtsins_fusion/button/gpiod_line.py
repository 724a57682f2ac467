"""The button's GPIO line on a Raspberry Pi, read through libgpiod v2 (PyPI ``gpiod`` 2.x).

ROS-free. ``gpiod`` is imported only when a line is opened, so the rest of the suite (and the
test backend of the button node) works on machines without it.

The line is requested as an input with edge detection on both edges, the configured bias and
active-low setting, and the kernel's debounce (gpiolib emulates it in software where the chip
cannot). Events carry the kernel's CLOCK_MONOTONIC timestamp, the same clock as
``time.monotonic()``, so the press durations are the kernel's, not those of our polling.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import timedelta
from typing import Any

BIAS_NAMES = ("as_is", "disabled", "pull_up", "pull_down")


@dataclass(frozen=True)
class LineEdge:
    """One level change of the line.

    Attributes
    ----------
    t_s : float
        Kernel timestamp of the edge, s, CLOCK_MONOTONIC.
    pressed : bool
        Logical level after the edge (True = active = held down).
    """

    t_s: float
    pressed: bool


def parse_line(line: str | int) -> str | int:
    """Return a line offset (int) for digits, else the line's name (e.g. ``"GPIO17"``)."""
    text = str(line).strip()
    return int(text) if text.isdigit() else text


class GpiodButtonLine:
    """One GPIO input line with edge events, requested for exclusive use.

    Parameters
    ----------
    chip_path : str
        GPIO character device, e.g. ``/dev/gpiochip0`` (Raspberry Pi 5 and 4 on current
        kernels: the 40-pin header is on ``gpiochip0``; older Pi 5 kernels: ``gpiochip4``).
    line : str or int
        Offset on the chip (e.g. 17 for BCM GPIO17) or the line's name.
    active_low : bool
        True when pressing pulls the line to ground (button to GND with pull-up).
    bias : str
        One of ``as_is``, ``disabled``, ``pull_up``, ``pull_down``.
    debounce_s : float
        Kernel debounce period, s (0 disables it).
    consumer : str
        Name shown by ``gpioinfo`` for the requested line.

    Raises
    ------
    ImportError
        When the ``gpiod`` package (libgpiod v2 bindings) is not installed.
    OSError
        When the chip cannot be opened or the line is busy.
    ValueError
        For an unknown bias or line name.
    """

    def __init__(
        self,
        chip_path: str,
        line: str | int,
        *,
        active_low: bool = True,
        bias: str = "pull_up",
        debounce_s: float = 0.03,
        consumer: str = "smartpole-button",
    ) -> None:
        import gpiod  # lazy: optional dependency, only on the pole
        from gpiod.line import Bias, Direction, Edge

        if bias not in BIAS_NAMES:
            raise ValueError(f"bias must be one of {BIAS_NAMES}, got {bias!r}")
        self._gpiod: Any = gpiod
        settings = gpiod.LineSettings(
            direction=Direction.INPUT,
            edge_detection=Edge.BOTH,
            bias=getattr(Bias, bias.upper()),
            active_low=active_low,
            debounce_period=timedelta(seconds=debounce_s),
        )
        key = parse_line(line)
        self._request = gpiod.request_lines(
            chip_path, config={key: settings}, consumer=consumer, event_buffer_size=64
        )
        self._key = key
        self.description = f"{chip_path} line {line}"

    def pressed(self) -> bool:
        """Return the line's current logical level (True = held down)."""
        return self._request.get_value(self._key) == self._gpiod.line.Value.ACTIVE

    def read_edges(self, timeout_s: float = 0.0) -> list[LineEdge]:
        """Wait up to ``timeout_s`` for edge events and return those pending, oldest first."""
        if not self._request.wait_edge_events(timeout_s):
            return []
        rising = self._gpiod.EdgeEvent.Type.RISING_EDGE
        # with active_low the kernel reports logical edges: rising = becoming active = pressed
        return [
            LineEdge(event.timestamp_ns * 1e-9, event.event_type == rising)
            for event in self._request.read_edge_events()
        ]

    def close(self) -> None:
        """Release the line."""
        self._request.release()

