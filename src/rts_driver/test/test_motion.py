"""l-frame geometry of the emulator (x to Hz zero, y right, z down; Hz clockwise, V from up)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rts_driver.motion import Trajectory, load_motion_csv, to_cartesian, to_spherical


@pytest.mark.parametrize(
    ("point", "hz", "zenith"),
    [
        ((10.0, 0.0, 0.0), 0.0, math.pi / 2),
        ((0.0, 10.0, 0.0), math.pi / 2, math.pi / 2),  # right of Hz zero: clockwise
        ((0.0, -10.0, 0.0), 3 * math.pi / 2, math.pi / 2),
        ((10.0, 0.0, -10.0), 0.0, math.pi / 4),  # above the instrument (z down)
        ((10.0, 0.0, 10.0), 0.0, 3 * math.pi / 4),
    ],
)
def test_spherical_conventions(point: tuple[float, float, float], hz: float, zenith: float) -> None:
    h, v, d = to_spherical(np.array(point))
    assert h == pytest.approx(hz) and v == pytest.approx(zenith)
    assert d == pytest.approx(math.dist(point, (0, 0, 0)))
    assert to_cartesian(h, v, d) == pytest.approx(np.array(point), abs=1e-12)


def test_trajectory_interpolates_and_holds_at_the_ends(tmp_path: Path) -> None:
    path = tmp_path / "rts_motion.csv"
    path.write_text("t_s,x_m,y_m,z_m\n0,10,0,0\n2,12,2,-1\n")
    traj = load_motion_csv(path)
    assert traj.position_at(1.0) == pytest.approx([11.0, 1.0, -0.5])
    assert traj.position_at(-5.0) == pytest.approx([10.0, 0.0, 0.0])
    assert traj.position_at(9.0) == pytest.approx([12.0, 2.0, -1.0])


@pytest.mark.parametrize(
    "text",
    [
        "x,y\n1,2\n",
        "t_s,x_m,y_m,z_m\n0,1,2,3\n",
        "t_s,x_m,y_m,z_m\n0,1,2,3\n0,1,2,3\n",
        "t_s,x_m,y_m,z_m\n0,1,2,3\n1,a,2,3\n",
        "t_s,x_m,y_m,z_m\n0,1,2,3\n1,nan,2,3\n",
    ],
)
def test_bad_motion_files_are_refused(tmp_path: Path, text: str) -> None:
    path = tmp_path / "rts_motion.csv"
    path.write_text(text)
    with pytest.raises(ValueError):
        load_motion_csv(path)


def test_trajectory_checks_shapes() -> None:
    with pytest.raises(ValueError):
        Trajectory(t_s=np.array([0.0, 1.0]), position_m=np.zeros((3, 3)))
