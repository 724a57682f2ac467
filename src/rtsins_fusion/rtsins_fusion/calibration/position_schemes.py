"""Calibration position schemes: gravity directions of the poses (C-Section 3.1, 4.2).

A pose is given by the unit vector ``up_b`` of the upward vertical in the sensor frame, so a
perfect accelerometer at rest reads g * up_b (specific force). Names follow C-Section 4.2:
J000-J007 rotations about the horizontal y axis in 50 gon steps (0 gon: x vertical), J010-J017
the 25 gon offsets; J020/J030 about x, J040/J050 about z.
"""

from __future__ import annotations

import numpy as np

GON = np.pi / 200.0


def _ring(axis: str, start_gon: float) -> dict[str, np.ndarray]:
    """Eight poses rotating about one horizontal body axis in 50 gon steps."""
    code = {"y": 0, "x": 2, "z": 4}[axis] + (1 if start_gon else 0)
    out = {}
    for k in range(8):
        a = (start_gon + 50.0 * k) * GON
        c, s = np.cos(a), np.sin(a)
        if axis == "y":  # gravity in the x-z plane, x vertical at 0 gon
            up = np.array([c, 0.0, s])
        elif axis == "x":  # gravity in the y-z plane, y vertical at 0 gon
            up = np.array([0.0, c, s])
        else:  # gravity in the x-y plane, x vertical at 0 gon
            up = np.array([c, s, 0.0])
        out[f"J0{code}{k}"] = up
    return out


def scheme(name: str) -> dict[str, np.ndarray]:
    """Position scheme by name: ``"24"`` (L0, Cai et al. 2013) or ``"48"`` (L0 + L1).

    Also accepts ``"L1"`` (the 24 poses at 25 gon offsets alone).
    """
    l0: dict[str, np.ndarray] = {}
    l1: dict[str, np.ndarray] = {}
    for ax in ("y", "x", "z"):
        l0.update(_ring(ax, 0.0))
        l1.update(_ring(ax, 25.0))
    if name in ("24", "L0"):
        return l0
    if name == "L1":
        return l1
    if name == "48":
        return {**l0, **l1}
    raise ValueError(f"unknown position scheme {name!r}; choose '24', '48' or 'L1'")


SCHEME_NAMES = ("24", "48", "L1")
