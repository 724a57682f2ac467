"""smartpole-calibrate end to end on a simulated bag; bad input gives exit code 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rtsins_fusion.calibration import calibration_files as cf
from rtsins_fusion.calibration import simulation as sim
from rtsins_fusion.calibration.cli import main


def test_accel_and_design_from_simulated_bag(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "bag"
    assert main(["simulate", str(bag), "--seed", "4"]) == 0
    out = tmp_path / "accel.yaml"
    assert main(["accel", str(bag), "--model", "all", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "found 24 static windows" in text and "REJECTED" in text and "accepted" in text
    d = cf.read_accel_calibration(out)
    assert d["model"] == "I2" and d["global_test"]["accepted"]
    assert out.with_suffix(".png").exists()
    p = np.array(list(d["parameters"].values()))
    s = np.array(list(d["sigmas"].values()))
    assert np.all(np.abs((p - sim.PAPER_I2_24) / s) < 4.0)
    dz = tmp_path / "design.yaml"
    assert main(["design", "--calibration", str(out), "--add", "2", "--out", str(dz)]) == 0
    assert "add J0" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["accel", "/nonexistent/bag"], "does not exist"),
    (["design", "--targets", "alpha_xx"], "not parameters"),
])
def test_bad_input_exit_code(argv: list[str], msg: str, capsys) -> None:
    assert main(argv) == 2
    assert msg in capsys.readouterr().err


def test_too_few_poses_cli(tmp_path: Path, capsys) -> None:
    t, a, w = sim.simulate_recording(sim.PAPER_I2_24, [np.array([0, 0, 1.0]),
                                                        np.array([1.0, 0, 0])],
                                     np.random.default_rng(0))
    csv = tmp_path / "raw.csv"
    np.savetxt(csv, np.column_stack([t, w, a]), delimiter=",", comments="",
               header="t_s,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,accel_x_m_s2,accel_y_m_s2,"
                      "accel_z_m_s2")
    assert main(["accel", str(csv)]) == 2
    assert "needs at least 10 static poses; got 2" in capsys.readouterr().err
