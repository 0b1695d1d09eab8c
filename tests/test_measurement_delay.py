"""Late measurements (a fieldbus that delivers the last cycles' samples, ``delay_samples``):
the model-error observer and the collision rule pair the motion measured since the last sample
with the torque sent by that sample's time stamp (``Measurement.t``), so neither the delay nor
a sample delivered twice reads as a collision, and a real one is still stopped (real MuJoCo and
the real C step)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from blocked_descent import BLOCK, SCENARIO

import forgepath as fp

ROOT = Path(__file__).parent.parent


@pytest.fixture(scope="module")
def deburring():
    # without jerk limits: the torque steps at every TOPP-RA grid point, which is what a
    # torque paired with the wrong interval makes a residual of
    return fp.plan(ROOT / "scenarios" / "deburr_casting.yaml", jerk_limited=False)


@pytest.mark.parametrize("delay", [1, 2, 4])
def test_late_measurements_are_not_read_as_a_collision(deburring, delay):
    # Paired with the last step's torque, 2 ms of delay stopped this run at t = 0.034 s (joint
    # 5's residual 29 N m against 26 N m) and 1 ms at t = 0.25 s.
    result = fp.simulate(None, controller="hybrid", plan=deburring, duration=3.0, delay_samples=delay)
    assert result.metrics.get("protective_stop") is None
    assert result.metrics["rms_position_error_mm"] < 1.0  # 0.5 mm at 4 ms of delay (PID: 7 mm with none)
    # the collision residual stays well inside its threshold (5 % of Table 1 torque)
    info = result.log.controller_info
    assert np.all(info["event"] == 0)


def test_a_real_collision_is_still_stopped_with_late_measurements(tmp_path):
    path = tmp_path / "blocked.yaml"
    path.write_text(SCENARIO.format(name="blocked", extra=BLOCK))
    plan = fp.plan(path, jerk_limited=False, allow_collisions=True)
    for delay in (0, 2):
        result = fp.simulate(None, controller="hybrid", plan=plan, delay_samples=delay)
        log, stop = result.log, result.metrics["protective_stop"]
        touched = log["t"][np.flatnonzero(log["unplanned_contact_force_n"] > 0)[0]]
        # the delay line filling at the start (the first sample delivered again) was read as
        # a collision at t = 0.002 s; now the stop comes with the block, within the delay + 2 ms
        assert 1.1 < touched <= stop["t"] <= touched + (delay + 2) * 1e-3, (delay, touched, stop)
