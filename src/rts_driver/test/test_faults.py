"""Every emulated fault is survived, shows in the driver's status and diagnostics, and passes.

One emulator and one driver; the faults come one after another through the control socket.
After each, the driver must be tracking again and publishing new observations.
"""

from __future__ import annotations

from collections.abc import Callable

from rts_driver.diagnostics import key_values, level_and_message
from rts_driver.driver_harness import DriverRun, driver_config, wait_for
from rts_driver.emulator_process import EmulatorProcess
from rts_driver.ntp_status import read_ntp_status
from rts_driver.tracking import DriverStatus


def _recovered(run: DriverRun, published_before: int) -> bool:
    status = run.driver.status()
    return status.state == "tracking" and run.published() >= published_before + 20


def test_faults_are_survived_reported_and_recovered(
    emulator_factory: Callable[..., EmulatorProcess],
) -> None:
    emu = emulator_factory("--accuracy-warning-fraction", "0.2")
    config = driver_config(
        emu.port, reply_timeout_s=0.3, timeouts_before_reconnect=8, reconnect_max_backoff_s=0.5
    )
    with DriverRun(config) as run:
        assert wait_for(lambda: run.published() >= 30, 30.0), run.driver.status()

        def inject(command: str, condition: Callable[[DriverStatus], bool]) -> DriverStatus:
            before = run.published()
            assert emu.command(command).startswith("ok"), command
            assert wait_for(lambda: condition(run.driver.status()), 20.0), (
                command,
                run.driver.status(),
            )
            assert wait_for(lambda: _recovered(run, before), 20.0), (command, run.driver.status())
            return run.driver.status()

        status = inject("busy 5", lambda s: s.counts_by_code.get(1293, 0) >= 5)
        assert status.errors >= 5

        status = inject("angle_only 12", lambda s: s.counts_by_code.get(1285, 0) >= 12)
        angle_only = [o for o in run.snapshot() if o.return_code == 1285]
        assert len(angle_only) >= 10
        assert all(not o.distance_valid and o.lock_state == 1 for o in angle_only)

        inject("malformed 3", lambda s: s.decode_errors >= 3)
        inject("truncated 1", lambda s: s.timeouts >= 1)
        status = inject("silence 1.2", lambda s: s.timeouts >= 3)
        assert status.reconnects == 0  # a short silence is ridden out on the open port

        status = inject("lock_lost", lambda s: s.lock_losses >= 1 and s.reacquisitions >= 1)
        assert status.suppressed_unlocked >= 0

        seen_before = len(run.states)
        status = inject("no_target 2.0", lambda s: s.lock_losses >= 2 and s.reacquisitions >= 2)
        assert "searching" in run.states[seen_before:]

        status = inject("drop_port 1.0", lambda s: s.port_losses >= 1 and s.reconnects >= 1)
        assert "reconnecting" in run.states

        # a long dry spell while "locked": EDM restarts, then a fresh search
        losses = status.lock_losses
        status = inject(
            "angle_only 60", lambda s: s.edm_restarts >= 2 and s.lock_losses >= losses + 1
        )

        # diagnostics carry the counts and the clock state
        final = run.driver.status()
        values = dict(key_values(final, read_ntp_status()))
        assert values["state"] == "tracking"
        assert int(values["rc_1293_TMC_BUSY"]) >= 5
        assert int(values["lock_losses"]) >= 2
        assert int(values["reconnects"]) >= 1
        assert int(values["decode_errors"]) >= 3
        assert "ntp_synchronised" in values and "clock_drift_ppm" in values
        level, _ = level_and_message(final, read_ntp_status())
        assert level in (0, 1)
        # accuracy warnings (1284) are full measurements
        assert final.counts_by_code.get(1284, 0) > 0
        assert any(o.return_code == 1284 and o.distance_valid for o in run.snapshot())
    # nothing published twice, nothing lost from the sequence
    sequences = [o.sequence for o in run.snapshot()]
    assert sequences == list(range(1, len(sequences) + 1))
