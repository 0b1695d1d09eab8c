"""Each fault of issue 14 on the deburring scenario, with a given controller: a table; and the
force loop on stiff surfaces (k_e 1e4 .. 1e9 N/m): a second table.

    python bench/bench_faults.py                      # the hybrid controller
    python bench/bench_faults.py --controller pid --duration 8
    python bench/bench_faults.py --stiffness          # the stiffness table (1e4 .. 1e9 N/m)
    python bench/bench_faults.py --stiffness --sensor-noise   # with F/T noise and a period of delay
    python bench/bench_faults.py --delay              # late measurements: 0 .. 4 control periods
    python bench/bench_faults.py --missing            # a workpiece removed while pressing, 1e4 .. 1e9 N/m

Stiffness table: the deburring scenario with only the workpiece's stiffness changed and the
first contact's ``impact_force: 25 N`` (the 20 % budget of the 150 N setpoint, less 5 N for the
arrival speed's tracking error), planned jerk-limited,
simulated until 1.5 s into the first pressed edge. The physics step is simulate's own for a
stiff surface (control/cell/scene.py, stiff_surface_step): the largest divisor of the 1 ms
control period that keeps the surface plate (k_e / (2 pi f)^2 at f = 1 / (4 pi dt)) below
10 kg, well below the arm's 84 kg effective mass there, so that the plate stands for the
massless spring of eq. 16. Columns: the planned arrival speed and
the approach time the slow-down adds; the scheduled force bandwidth (control/hybrid/force_loop.py);
the impact overshoot (largest force above the reference from the start of the approach segment,
so that an early touch counts, to the end of the loading ramp, % of the setpoint);
the steady RMS force error (from 0.3 s after the ramp ends, % of the setpoint); steps without
contact after settling; a protective stop, if any.

Delay table: the deburring scenario planned without jerk limits (the torque steps at every
TOPP-RA grid point, which is what a torque paired with the wrong measured interval turns into
a residual), simulated for --duration s with supervision on and the measurements delivered
0 .. 4 control periods late (``delay_samples``): the protective stop, if any; the supervision
events raised (onsets); the RMS position error.

Faults table columns: the fault; whether the controller detected it (the first supervision
``event`` in the log after the fault starts; "n/a" for a controller that reports none, as
PID and CTC) and the event's kind; the reaction time (from the fault's start, or from the
first touch of an unplanned obstacle); the peak true contact force against the contact's
limit (1.5 x the 150 N setpoint); the peak joint torque against Table 1 (worst joint, % of
its max); the peak force on an unplanned obstacle; whether the log is complete (every step
up to the end, no divergence); whether a second run with the same seed gives the identical
log (wall-clock entries aside); the first run's real-time factor.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import forgepath as fp
from forgepath.control import faults as F

SCENARIO = "scenarios/deburr_casting.yaml"
FORCE_LIMIT_N = 1.5 * 150.0  # the contact's default max_force at a 150 N setpoint
T = 4.0  # s: on edge_front, pressing with 150 N, moving at 80 mm/s


def faults_to_try(plan) -> dict[str, list]:
    """Label -> the faults of one run; times inside the first pressed edge."""
    ahead = (1.10, -0.20, 0.60)  # on edge_front, reached about 0.7 s after T: a lump, an obstacle just above
    return {
        "none": [],
        "surface removed": [F.SurfaceRemoved(surface="workpiece", at=T)],
        "surface moved +3 mm (start)": [F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, 0.003))],
        "surface moved -3 mm at T": [F.SurfaceMoved(surface="workpiece", offset=(0.0, 0.0, -0.003), at=T)],
        "stiffness x5, 50 ms": [F.StiffnessChange(surface="workpiece", factor=5.0, at=T, duration=0.05)],
        "burr x5, r 5 mm ahead": [F.StiffnessChange(surface="workpiece", factor=5.0, at=T, center=ahead, radius=0.005)],
        "F/T dropout (NaN) 100 ms": [F.FTDropout(at=T, duration=0.1)],
        "F/T dropout (zero) 100 ms": [F.FTDropout(at=T, duration=0.1, value="zero")],
        "F/T freeze 0.5 s": [F.FTFreeze(at=T, duration=0.5)],
        "F/T drift 20 N/s z": [F.FTBiasDrift(rate=(0, 0, 20.0, 0, 0, 0), at=T)],
        "F/T drift 100 N/s z": [F.FTBiasDrift(rate=(0, 0, 100.0, 0, 0, 0), at=T)],
        "F/T drift -100 N/s z": [F.FTBiasDrift(rate=(0, 0, -100.0, 0, 0, 0), at=T)],
        "encoder burst 1 mrad 0.2 s": [F.EncoderNoiseBurst(std=1e-3, at=T, duration=0.2)],
        "encoder jump J2 2 mrad": [F.EncoderJump(joint=1, offset=2e-3, at=T)],
        "extra delay 5 samples": [F.ExtraDelay(samples=5, at=T)],
        "payload dropped": [F.PayloadDrop(at=T)],
        "payload slipped 30 mm": [F.PayloadSlip(shift=(0.0, 0.0, 0.03), at=T)],
        "obstacle across the path": [F.UnplannedObstacle(name="bolt", shape="sphere", size=(0.02,),
                                                         position=(ahead[0] + 0.03, ahead[1], ahead[2] + 0.02))],
        "stop requested by the cell": [F.StopRequest(at=T)],
    }  # fmt: skip


def _same(a, b) -> bool:
    keys = [k for k in a.keys() if k not in a.wall_clock_keys]
    return set(keys) <= set(b.keys()) and all(np.array_equal(a[k], b[k], equal_nan=True) for k in keys)


def _first_event(log, at: float) -> int | None:
    """The row of the first supervision event at or after `at` (s); None without one."""
    after = np.flatnonzero((np.asarray(log["event"]) > 0) & (log["t"] >= at - 1e-9))
    return int(after[0]) if after.size else None


def _detection(log, at: float) -> tuple[str, str, str]:
    """(detected, reaction time after `at`, the event's kind) from the log's supervision entries."""
    from forgepath.control.hybrid.step_status import EVENT_KINDS

    if "event" not in log:
        return "n/a", "n/a", "-"
    k = _first_event(log, at)
    if k is None:
        return "no", "-", "-"
    event = int(log["event"][k])
    return "yes", f"{1e3 * (log['t'][k] - at):.0f} ms", EVENT_KINDS.get(event, str(event))


STIFFNESSES = (1e4, 1e5, 1e6, 1e7, 1e8, 1e9)
SENSOR_NOISE = {"noise_wrench": (2.0, 0.1), "delay_samples": 1}  # --sensor-noise: the sweeps' F/T noise, a period late


def _stiff_plans(only: str | None):
    """(k_e, plan, index of the first pressed segment) for each of STIFFNESSES (or `only`):
    the deburring scenario with the workpiece's stiffness changed, impact_force 25 N."""
    import tempfile
    from pathlib import Path

    text = Path(SCENARIO).read_text()
    ramp = "force: {profile: ramp, from: 0 N, to: 150 N, duration: 0.5 s}"
    assert text.count("stiffness: 1e5 N/m") == 1 and text.count(ramp) == 1
    text = text.replace(ramp, ramp + "\n      impact_force: 25 N")
    with tempfile.TemporaryDirectory() as tmp:
        for k in STIFFNESSES:
            if only and only not in f"{k:.0e}":
                continue
            path = Path(tmp) / "deburr.yaml"
            path.write_text(text.replace("stiffness: 1e5 N/m", f"stiffness: {k:g} N/m"))
            plan = fp.plan(path)
            yield k, plan, next(i for i, c in enumerate(plan.contacts) if c is not None)


def stiffness_table(controller: str, sensor: dict, seed: int = 0, only: str | None = None) -> None:
    print(
        "| k_e (N/m) | physics dt (us) | arrival (mm/s) | approach added (s) | force bandwidth (rad/s) "
        "| impact overshoot (% of 150 N) | steady RMS (% of 150 N) | steps without contact | stop | wall (s) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    tic = time.perf_counter()
    for k, plan, index in _stiff_plans(only):
        (approach,) = plan.approaches
        loading, approach_segment = plan.segments[index], plan.segments[index - 1]
        # the physics step is simulate's own choice for a stiff surface (a plate below 10 kg)
        result = fp.simulate(None, plan=plan, controller=controller, duration=loading.t_end + 1.5, seed=seed, **sensor)
        dt = result.settings.physics_dt
        log = result.log
        t, f, ref = log["t"], log["force_n"], log["force_n_ref"]
        load = (t >= approach_segment.t_start) & (t <= loading.t_end)  # an early touch counts too
        overshoot = 100.0 * max(float(np.max((f - ref)[load])), 0.0) / 150.0
        steady = log["contact_ref"] & (t >= loading.t_end + 0.3)
        rms = 100.0 * float(np.sqrt(np.mean((f - ref)[steady] ** 2))) / 150.0
        lost = int(np.count_nonzero(steady & (f <= 0.0)))
        w = log["force_bandwidth"][log["force_bandwidth"] > 0] if "force_bandwidth" in log else np.zeros(0)
        stop = result.metrics.get("protective_stop")
        print(f"| {k:.0e} | {dt * 1e6:.0f} | {approach.arrival_speed * 1e3:.3g} | {approach.time_added:.2f} "
              f"| {w[0] if w.size else float('nan'):.0f} | {overshoot:.1f} | {rms:.2f} | {lost} "
              f"| {stop['kind'] + ' at ' + format(stop['t'], '.2f') + ' s' if stop else '-'} "
              f"| {time.perf_counter() - tic:.0f} |", flush=True)  # fmt: skip
        tic = time.perf_counter()


def missing_table(controller: str, only: str | None = None) -> None:
    """The workpiece removed 0.5 s after the loading ramp, on each stiffness: is it reported
    (the first supervision event), how long after, how deep the search went, and how much of
    the pressed stretch was left when it ended (a search that outlasts it was never reported
    before the contact-end rule)."""
    print(
        "| k_e (N/m) | event | after removal (s) | depth reached / searched (mm) | pressed stretch left (s) | wall (s) |"
    )
    print("|---|---|---|---|---|---|")
    tic = time.perf_counter()
    for k, plan, index in _stiff_plans(only):
        end = index
        while plan.contacts[end + 1] is not None:
            end += 1
        at, stretch_end = plan.segments[index].t_end + 0.5, plan.segments[end].t_end
        result = fp.simulate(None, plan=plan, controller=controller, duration=stretch_end + 1.0,
                             faults=[F.SurfaceRemoved(surface="workpiece", at=at)])  # fmt: skip
        log = result.log
        _, _, kind = _detection(log, at)
        row = "- | - | -"
        if (j := _first_event(log, at)) is not None:
            row = (f"{log['t'][j] - at:.2f} | {1e3 * log['event_value'][j]:.2f} / {1e3 * log['event_threshold'][j]:.2f} "
                   f"| {stretch_end - log['t'][j]:.2f}")  # fmt: skip
        print(f"| {k:.0e} | {kind} | {row} | {time.perf_counter() - tic:.0f} |", flush=True)
        tic = time.perf_counter()


def delay_table(controller: str, duration: float) -> None:
    plan = fp.plan(SCENARIO, jerk_limited=False)
    print("| delay (control periods) | stop | events | RMS position error (mm) | wall (s) |")
    print("|---|---|---|---|---|")
    for delay in range(5):
        tic = time.perf_counter()
        result = fp.simulate(None, plan=plan, controller=controller, duration=duration, delay_samples=delay)
        stop = result.metrics.get("protective_stop")
        info = result.log.controller_info
        raised = np.asarray(info["event"]) != 0 if "event" in info else np.zeros(1, bool)
        events = int(np.count_nonzero(raised[1:] & ~raised[:-1]) + raised[0])  # onsets, not steps held
        print(
            f"| {delay} | {stop['kind'] + ' at ' + format(stop['t'], '.3f') + ' s' if stop else '-'} | {events} "
            f"| {result.metrics['rms_position_error_mm']:.3f} | {time.perf_counter() - tic:.0f} |",
            flush=True,
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--controller", default="hybrid")
    parser.add_argument("--duration", type=float, default=6.0, help="simulated s per run (default 6)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--only", help="run only the faults (or the stiffnesses, e.g. 1e+09) whose label contains this text"
    )
    parser.add_argument("--stiffness", action="store_true", help="the stiff-surface table instead of the faults")
    parser.add_argument("--sensor-noise", action="store_true",
                        help="stiffness table with 2 N / 0.1 N m F/T noise and one period of extra delay")  # fmt: skip
    parser.add_argument("--delay", action="store_true", help="the late-measurement table instead of the faults")
    parser.add_argument("--missing", action="store_true",
                        help="the workpiece removed while pressing, on each stiffness: when it is reported")  # fmt: skip
    args = parser.parse_args()
    if args.missing:
        missing_table(args.controller, args.only)
        return
    if args.delay:
        delay_table(args.controller, args.duration)
        return
    if args.stiffness:
        stiffness_table(args.controller, SENSOR_NOISE if args.sensor_noise else {}, args.seed, args.only)
        return

    tic = time.perf_counter()
    plan = fp.plan(SCENARIO)
    print(f"planned in {time.perf_counter() - tic:.1f} s; controller {args.controller}, {args.duration} s per run")
    torque_max = np.asarray(plan.robot.limits.torque_max)
    header = f"{'fault':30s} {'detected':>8s} {'event':>15s} {'reaction':>9s} {'peak F [N]':>14s} {'peak tau':>9s} {'obstacle':>9s} {'complete':>8s} {'same seed':>9s} {'real time':>9s}"
    print(header + "\n" + "-" * len(header))
    for label, faults in faults_to_try(plan).items():
        if args.only and args.only not in label:
            continue
        runs = [fp.simulate(None, controller=args.controller, plan=plan, seed=args.seed, duration=args.duration,
                            faults=faults) for _ in range(2)]  # fmt: skip
        log = runs[0].log
        start = min((f.at for f in faults), default=0.0)
        if any(isinstance(f, F.UnplannedObstacle) for f in faults):  # from the first touch of it
            touching = np.flatnonzero(log["unplanned_contact_force_n"] > 0)
            start = float(log["t"][touching[0]]) if touching.size else start
        detected, reaction, kind = _detection(log, start)
        force = float(np.max(log["force_n"])) if len(log) else float("nan")
        tau = float(np.max(np.abs(log["tau"]) / torque_max)) if len(log) else float("nan")
        hit = (f"{np.max(log['unplanned_contact_force_n']):7.0f} N" if any(isinstance(f, F.UnplannedObstacle) for f in faults)
               else f"{'-':>9s}")  # fmt: skip
        complete = len(log) == int(round(args.duration / log.control_dt)) and log.diverged_at is None
        print(f"{label:30s} {detected:>8s} {kind:>15s} {reaction:>9s} {force:6.0f} / {FORCE_LIMIT_N:<5.0f} {100 * tau:8.0f}% {hit} "
              f"{'yes' if complete else 'NO':>8s} {'yes' if _same(log, runs[1].log) else 'NO':>9s} {log.realtime_factor:8.1f}x")  # fmt: skip


if __name__ == "__main__":
    main()
