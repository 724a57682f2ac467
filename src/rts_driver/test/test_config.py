"""config/rts_driver.yaml and the driver's configuration agree; bad parameters are refused."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
import yaml

from rts_driver.tracking import DriverConfig

CONFIG = Path(__file__).resolve().parents[1] / "config" / "rts_driver.yaml"


def test_yaml_lists_every_parameter_with_its_default() -> None:
    params = yaml.safe_load(CONFIG.read_text())["rts_driver"]["ros__parameters"]
    fields = {f.name for f in dataclasses.fields(DriverConfig)}
    assert set(params) == fields
    config = DriverConfig.from_dict(params)
    defaults = DriverConfig()
    for name in fields:
        value, default = getattr(config, name), getattr(defaults, name)
        if isinstance(default, float) and math.isnan(default):
            assert math.isnan(value), name
        elif isinstance(default, float):
            assert value == pytest.approx(default, rel=1e-6), name
        else:
            assert value == default, name


@pytest.mark.parametrize(
    "bad",
    [
        {"connection": "usb"},
        {"stamp_source": "gps"},
        {"baudrate": 0},
        {"latency_s": -0.1},
        {"no_such_parameter": 1},
    ],
)
def test_bad_parameters_are_refused_with_a_reason(bad: dict[str, object]) -> None:
    with pytest.raises(ValueError, match=r"\w"):
        DriverConfig.from_dict(bad)
