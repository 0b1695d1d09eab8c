"""A protective stop halts the cell's program: the picks, places and pours due after it are not
made (control/simulation/loop.py), and the controller is not told of them. Before, the tongs
closed on a billet 0.2 m away from them (it appeared in the stopped tongs) and opened 0.45 m
above the die (it vanished mid-air)."""

from __future__ import annotations

import numpy as np
import pytest

import forgepath as fp
from forgepath.control import faults as F
from forgepath.simulate import safety_problems


@pytest.fixture(scope="module")
def billet():
    return fp.plan("scenarios/billet_transfer.yaml")


def _payload_changes(plan) -> np.ndarray:
    """The plan's pick and place times (s), from its payload schedule at 1 ms."""
    t = np.arange(0.0, plan.task.trajectory.duration, 1e-3)
    mass = plan.task.trajectory.payload(t)[:, 0]
    return t[1:][np.diff(mass) != 0.0]


def _held_still(log, start: float, end: float = np.inf) -> float:
    """m, the farthest the tool moved over [start, end) s from where it was at `start`."""
    window = (log["t"] >= start) & (log["t"] < end)
    return float(np.max(np.linalg.norm(log["tool_pos"][window] - log["tool_pos"][window][0], axis=1)))


def test_without_a_stop_the_cell_picks_and_places_on_the_plans_schedule(billet):
    pick, place = _payload_changes(billet)
    res = fp.simulate(None, plan=billet, controller="pid")
    log = res.log
    carried = log["payload_mass"] > 0.0
    assert log["t"][carried][0] == pytest.approx(pick, abs=2e-3)
    assert log["t"][carried][-1] == pytest.approx(place, abs=2e-3)
    assert log.program_halted_at is None and "program_halted_at_s" not in res.metrics


def test_a_pick_due_in_a_stop_is_not_made(billet):
    pick, _ = _payload_changes(billet)
    res = fp.simulate(None, plan=billet, faults=[F.StopRequest(at=0.5)])  # 0.2 m short of the billet
    log = res.log
    assert not np.any(log["payload_mass"] > 0.0)  # the tongs never closed on anything
    assert log.program_halted_at == pytest.approx(pick, abs=2e-3)
    assert res.metrics["program_halted_at_s"] == pytest.approx(pick, abs=2e-3)
    # the controller was not told of the pick either: it holds the empty tongs it has
    assert abs(res.controller.payload_estimate[0]) < 1.0, res.controller.payload_estimate
    assert _held_still(log, 1.0) < 1e-3
    problems = safety_problems(res)
    assert any("the cell's program halted" in p and f"{log.program_halted_at:.3f} s" in p for p in problems), problems


def test_a_place_due_in_a_stop_is_not_made_and_a_drop_still_happens(billet):
    _, place = _payload_changes(billet)
    drop = 3.5  # after the place the halted program skips
    res = fp.simulate(None, plan=billet, faults=[F.StopRequest(at=2.0), F.PayloadDrop(at=drop)])
    log, t = res.log, res.log["t"]
    assert log.program_halted_at == pytest.approx(place, abs=2e-3)
    assert np.all(log["payload_mass"][(t >= 2.0) & (t < drop)] == pytest.approx(20.0))  # still in the tongs
    assert not np.any(log["payload_mass"][t >= drop + 1e-3] > 0.0)  # the tongs' own failure still acts
    assert _held_still(log, 2.6, drop) < 1e-3  # the billet held where the stop left it


@pytest.mark.parametrize("controller", ["pid", "ctc"])
def test_the_baselines_hold_stop_halts_the_program_too(billet, controller):
    pick, _ = _payload_changes(billet)
    res = fp.simulate(None, plan=billet, controller=controller, faults=[F.StopRequest(at=0.5)])
    assert not np.any(res.log["payload_mass"] > 0.0)
    assert res.log.program_halted_at == pytest.approx(pick, abs=2e-3)
    assert _held_still(res.log, 1.5) < 2e-3


def test_a_pour_stops_where_the_arm_stops():
    ladle = fp.plan("scenarios/ladle_pouring.yaml", jerk_limited=False)
    pour = next(s for s in ladle.task.segments if s.name == "pour")
    at = 0.5 * (pour.t_start + pour.t_end)
    res = fp.simulate(None, plan=ladle, faults=[F.StopRequest(at=at)], duration=pour.t_end + 0.5)
    log, t = res.log, res.log["t"]
    planned = ladle.task.trajectory.payload(t)[:, 0]
    assert planned[t >= pour.t_end][0] < planned[t <= at][-1] - 5.0  # the plan pours on, kilograms of it
    mass = log["payload_mass"]
    assert log.program_halted_at == pytest.approx(at, abs=2e-3)  # the pour's next step, the one after the stop
    assert np.ptp(mass[t >= at + 2e-3]) == 0.0  # what was left in the ladle stays in it
    assert mass[-1] == pytest.approx(planned[t <= at][-1], abs=0.1)
    assert _held_still(log, at + 0.5) < 1e-3
