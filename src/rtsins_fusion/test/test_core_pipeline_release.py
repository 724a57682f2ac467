"""FusionPipeline's release rule: an RTS epoch is processed as soon as the IMU sample covering
its stamp has arrived (not after the reorder buffer), with the same outputs as before."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rtsins_fusion.bagio.input_bag import input_events
from rtsins_fusion.core.pipeline import FusionPipeline
from rtsins_fusion.core.simulation import Scenario, simulate_run
from rtsins_fusion.core.types import FusionOutput, ImuSample


class BufferOnlyPipeline(FusionPipeline):
    """The release rule before: every input waits for ``reorder_buffer_s``."""

    def _covering_cut(self) -> float:
        return -math.inf


@pytest.fixture(scope="module")
def sim():
    return simulate_run(dataclasses.replace(Scenario(), duration_s=9.0), run=1)


def stamp_order(sim) -> list:
    items = [(s.t_s, 0, s) for s in sim.imu] + [(o.t_s, 1, o) for o in sim.rts]
    items.sort(key=lambda x: (x[0], x[1]))
    return [it for _, _, it in items]


def log_order(sim) -> list:
    """The order of a recorded bag: IMU 2 ms, RTS 30 ms after their stamps."""
    return [ev.item for ev in input_events(sim.imu, sim.rts)]


def feed(pl: FusionPipeline, items: list) -> list[list[FusionOutput]]:
    """Outputs per add_* call (flush last)."""
    calls = [pl.add_imu(it) if isinstance(it, ImuSample) else pl.add_rts(it) for it in items]
    return [*calls, pl.flush()]


def flat(calls: list[list[FusionOutput]]) -> list[FusionOutput]:
    return [out for call in calls for out in call]


def assert_same_outputs(a: list[FusionOutput], b: list[FusionOutput]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.t_s, x.phase, x.ready) == (y.t_s, y.phase, y.ready)
        for name in ("position_m", "velocity_m_s", "quaternion_wxyz", "covariance", "tip_m"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
        assert (x.update is None) == (y.update is None)
        if x.update is not None:
            np.testing.assert_array_equal(x.update.innovation, y.update.innovation)


def due_calls(items: list) -> dict[float, int]:
    """For each RTS epoch (by stamp), the call that delivers the later of its observation and
    the IMU sample covering it (the first with a later stamp)."""
    arrival = {id(it): k for k, it in enumerate(items)}
    imu = sorted((it for it in items if isinstance(it, ImuSample)), key=lambda s: s.t_s)
    imu_t = np.array([s.t_s for s in imu])
    due = {}
    for ob in (it for it in items if not isinstance(it, ImuSample)):
        i = int(np.searchsorted(imu_t, ob.t_s, side="right"))
        if i < len(imu):
            due[ob.t_s] = max(arrival[id(ob)], arrival[id(imu[i])])
    return due


def emitted_at(calls: list[list[FusionOutput]], items: list) -> list[tuple[int, int, float]]:
    """(call that returned it, its due call, stamp) of every RTS epoch's output."""
    due = due_calls(items)
    return [(k, due[out.t_s], out.t_s) for k, call in enumerate(calls) for out in call
            if out.update is not None]


@pytest.mark.parametrize("order", [stamp_order, log_order])
def test_same_outputs_as_the_buffer_alone(sim, order) -> None:
    items = order(sim)
    config = sim.scenario.fusion_config()
    early, buffered = FusionPipeline(config), BufferOnlyPipeline(config)
    a, b = flat(feed(early, items)), flat(feed(buffered, items))
    assert_same_outputs(a, b)
    assert early.rejected == buffered.rejected
    assert sum(1 for out in a if out.update is not None) > 30


@pytest.mark.parametrize("order", [stamp_order, log_order])
def test_an_rts_epoch_comes_out_with_its_covering_imu_sample(sim, order) -> None:
    """Its output is returned by the call that delivered the later of the RTS observation and
    the IMU sample covering it (the first with a later stamp)."""
    items = order(sim)
    config = sim.scenario.fusion_config()
    calls = feed(FusionPipeline(config), items)
    epochs = emitted_at(calls, items)
    assert len(epochs) > 30
    # from the start, once the stamps were in order for the buffer's length
    assert all(j == due for j, due, t in epochs if t > items[0].t_s + config.reorder_buffer_s)
    # IMU samples without a waiting RTS epoch still wait for the buffer
    newest = np.maximum.accumulate([it.t_s for it in items])
    due = set(due_calls(items).values())
    warm_s = items[0].t_s + config.reorder_buffer_s
    checked = 0
    for k, call in enumerate(calls[:-1]):
        if k not in due and newest[k] > warm_s:
            assert all(newest[k] >= out.t_s + config.reorder_buffer_s - 1e-9 for out in call)
            checked += len(call)
    assert checked > 50


def test_out_of_order_input_falls_back_to_the_buffer(sim) -> None:
    """An IMU sample out of order within its topic: early releases stop until the stamps were
    in order for reorder_buffer_s again; nothing is dropped, the outputs stay the same."""
    items = log_order(sim)
    k = next(k for k, it in enumerate(items) if isinstance(it, ImuSample) and it.t_s > 6.0)
    items[k], items[k + 1] = items[k + 1], items[k]  # two samples swapped
    config = sim.scenario.fusion_config()
    early = FusionPipeline(config)
    calls = feed(early, items)
    assert_same_outputs(flat(calls), flat(feed(BufferOnlyPipeline(config), items)))
    assert early.rejected.get("imu_stale", 0) == 0
    disorder_s = items[k].t_s
    epochs = emitted_at(calls, items)
    held = [(j, due) for j, due, t in epochs if disorder_s < t < disorder_s + 0.04]
    resumed = [(j, due) for j, due, t in epochs if t > disorder_s + 2 * config.reorder_buffer_s]
    assert held and all(j > due for j, due in held)  # waited after its IMU sample arrived
    assert resumed and all(j == due for j, due in resumed)


def test_a_late_input_behind_an_early_release_is_stale_and_stops_them(sim) -> None:
    items = log_order(sim)
    k = next(k for k, it in enumerate(items) if not isinstance(it, ImuSample) and it.t_s > 6.0)
    ob = items[k]
    late = dataclasses.replace(ob, t_s=ob.t_s - 0.01)  # an epoch 10 ms older, after it
    items.insert(k + 1, late)
    pl = FusionPipeline(sim.scenario.fusion_config())
    feed(pl, items)
    assert pl.rejected["rts_stale"] == 1  # counted, never reaches the state
