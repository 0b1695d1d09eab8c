"""Closed-loop figures of the hybrid controller against the joint PID and computed torque.

    python bench/bench_control.py [--json OUT] [--quick] [--timing-runs 5] [--timing-only]

On the deburring scenario (scenarios/deburr_casting.yaml) with the spindle replaced by a
20 kg payload that the controllers do not know, and the controllers' model links 20 % heavier
than the simulated robot's (``model_mass_scale=1.2``):

1. hybrid vs PID vs CTC on the same plan and seed: RMS/max tool position error along the path,
   RMS normal-force error (% of the 150 N setpoint), force overshoot at impact, torque
   saturation, controller step p50/p99, QP solve p50/p99, real-time factor.
   Targets: hybrid RMS position error <= 0.5 mm, RMS force error <= 5 % of the setpoint, no
   torque beyond Table 1; PID >= 10x worse in RMS position error.
2. hybrid with payload 0, 10 and 20 kg: the errors must differ by less than 2x.
3. hybrid with the assumed environment stiffness k_e off by -50 % and +50 %: stable, force
   error reported.
4. timing: the hybrid run of 1. repeated `--timing-runs` times; its controller step p99
   (target <= 200 us) and real-time factor (target >= 5x) in each run, their median and
   best, and how many runs meet each target. The runs are identical but for the time the
   shared machine gives them, so the spread between them is that machine's, not the
   controller's. ``--timing-only``: this part alone, with a joint PID run after each hybrid
   run (a controller in Python: the loop calls it back each step), and the share of the hybrid
   run's steps the C step took from C. Targets of issue 11: >= 30x real time.
"""

from __future__ import annotations

import argparse
import json
import re
import time
from pathlib import Path

import numpy as np

import forgepath as fp
from forgepath.scenario import parse_scenario

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "deburr_casting.yaml"
SETPOINT_N = 150.0
MODEL_ERROR = {"model_mass_scale": 1.2}
KEYS = ("rms_position_error_mm", "max_position_error_mm", "rms_orientation_error_deg", "rms_force_error_N",
        "force_overshoot_pct", "torque_saturation_s", "joint_limit_violations", "step_us_p50", "step_us_p99",
        "qp_solve_us_p50", "qp_solve_us_p99", "realtime_factor")  # fmt: skip


def scenario_with_payload(mass_kg: float):
    """The deburring scenario with the carried spindle's mass replaced by `mass_kg`."""
    text = SCENARIO.read_text()
    if mass_kg == 0.0:  # nothing carried: the start state holds no payload
        text, count = re.subn(r"\n\s*payload: spindle", "", text)
    else:
        text, count = re.subn(r"mass: 6 kg", f"mass: {mass_kg:g} kg", text)
    assert count == 1, "the deburring scenario's spindle lines changed"
    return parse_scenario(text, source=SCENARIO)


def run(plan, controller: str, **options) -> dict:
    tic = time.perf_counter()
    result = fp.simulate(None, controller=controller, plan=plan, seed=0, **options)
    metrics = {k: float(result.metrics.get(k, np.nan)) for k in KEYS}
    metrics["force_error_pct_of_setpoint"] = 100 * metrics["rms_force_error_N"] / SETPOINT_N
    metrics["wall_s"] = time.perf_counter() - tic
    metrics["steps_in_c_pct"] = 100.0 * result.log.steps_in_c / max(1, len(result.log))
    return metrics


def physics_floor(plan, steps: int = 3000) -> dict:
    """What a 1 ms period costs without any Python: MuJoCo's stages of the loop's step
    (mj_forward for the sensors, the acceleration stage again with the new command, Euler),
    timed on the states of a hybrid run, plus that run's C step on its own clock (p50)."""
    import mujoco

    from forgepath.control.cell.cell import build_cell

    result = fp.simulate(None, controller="hybrid", plan=plan, seed=0, duration=steps * 1e-3, **MODEL_ERROR)
    task = plan.task
    cell = build_cell(task.robot, task.surfaces, result.cell_options, task=task)
    cell.set_physics_step(result.settings.physics_dt)
    m, d = cell.model, cell.data
    log = result.log
    times = np.empty(steps)
    for k in range(steps):
        d.qpos[cell.qpos_adr], d.qvel[cell.dof_adr] = log["q"][k], log["qd"][k]
        cell.command_torque(log["tau_cmd"][k])
        tic = time.perf_counter_ns()
        mujoco.mj_forward(m, d)
        mujoco.mj_forwardSkip(m, d, int(mujoco.mjtStage.mjSTAGE_VEL), 0)
        mujoco.mj_Euler(m, d)
        times[k] = (time.perf_counter_ns() - tic) * 1e-3
    physics, c_step = float(np.median(times)), float(np.median(log["c_step_us"]))
    floor = physics + c_step
    return {"physics_us_p50": physics, "c_step_us_p50": c_step, "floor_us": floor, "max_realtime_factor": 1e3 / floor}


def table(results: dict[str, dict], title: str) -> None:
    print(f"\n{title}")
    names = list(results)
    print(f"{'metric':32s}" + "".join(f"{n:>14s}" for n in names))
    for key in next(iter(results.values())):
        print(f"{key:32s}" + "".join(f"{results[n][key]:14.3f}" for n in names))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--json", help="write the results here")
    parser.add_argument("--quick", action="store_true", help="plan without jerk limits (faster planning)")
    parser.add_argument("--timing-runs", type=int, default=5, help="repeats of the hybrid run for timing")
    parser.add_argument("--timing-only", action="store_true", help="only the timing runs (hybrid and PID)")
    args = parser.parse_args()
    jerk = not args.quick
    out: dict[str, dict] = {}

    plan20 = fp.plan(scenario_with_payload(20.0), jerk_limited=jerk)
    if args.timing_only:
        for _ in range(args.timing_runs):
            for name in ("hybrid", "pid"):
                r = run(plan20, name, **({} if name == "pid" else MODEL_ERROR))
                out.setdefault(name, []).append(r)
                print(
                    f"{name:7s} {r['realtime_factor']:6.2f}x real time, step p50 {r['step_us_p50']:6.1f} us, "
                    f"p99 {r['step_us_p99']:7.1f} us, RMS position error {r['rms_position_error_mm']:.4f} mm, "
                    f"{r['steps_in_c_pct']:.1f} % of the steps in C"
                )
        floor = physics_floor(plan20)
        out["floor"] = floor
        print(f"floor, without Python: MuJoCo's stages of a step p50 {floor['physics_us_p50']:.1f} us + the C step "
              f"p50 {floor['c_step_us_p50']:.1f} us = {floor['floor_us']:.1f} us a 1 ms period: at most "
              f"{floor['max_realtime_factor']:.1f}x real time")  # fmt: skip
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=2))
        return
    # The joint PID has no model, so no model error to give it.
    baseline = {name: run(plan20, name, **({} if name == "pid" else MODEL_ERROR)) for name in ("hybrid", "pid", "ctc")}
    table(baseline, "20 kg payload unknown to the controllers, model link masses +20 %")
    ratio = baseline["pid"]["rms_position_error_mm"] / baseline["hybrid"]["rms_position_error_mm"]
    print(f"PID / hybrid RMS position error: {ratio:.1f}x (target >= 10x)")
    out["controllers"] = baseline
    out["pid_over_hybrid_rms_position"] = ratio

    payloads = {}
    for mass in (0.0, 10.0, 20.0):
        plan = plan20 if mass == 20.0 else fp.plan(scenario_with_payload(mass), jerk_limited=jerk)
        payloads[f"{mass:g} kg"] = run(plan, "hybrid", **MODEL_ERROR)
    table(payloads, "hybrid, payload 0 / 10 / 20 kg (unknown), model link masses +20 %")
    for key in ("rms_position_error_mm", "rms_force_error_N"):
        values = [p[key] for p in payloads.values()]
        print(f"{key}: max/min across payloads = {max(values) / max(min(values), 1e-12):.2f}x (target < 2x)")
    out["payloads"] = payloads

    stiffness = {f"k_e x{s:g}": run(plan20, "hybrid", stiffness_scale=s, **MODEL_ERROR) for s in (0.5, 1.0, 1.5)}
    table(stiffness, "hybrid, assumed k_e off by -50 % / 0 / +50 %")
    out["stiffness"] = stiffness

    runs = [run(plan20, "hybrid", **MODEL_ERROR) for _ in range(args.timing_runs)]
    p99 = np.array([r["step_us_p99"] for r in runs])
    realtime = np.array([r["realtime_factor"] for r in runs])
    p50 = np.array([r["step_us_p50"] for r in runs])
    print(f"\ntiming, hybrid run of 1. repeated {len(runs)} times")
    print("step p50 us:     " + " ".join(f"{v:7.1f}" for v in p50))
    print("step p99 us:     " + " ".join(f"{v:7.1f}" for v in p99)
          + f"   median {np.median(p99):.1f}, best {p99.min():.1f} (target <= 200: met in "
          + f"{int((p99 <= 200.0).sum())} / {len(runs)} runs)")  # fmt: skip
    print("real-time factor:" + " ".join(f"{v:7.2f}" for v in realtime)
          + f"   median {np.median(realtime):.2f}, best {realtime.max():.2f} (target >= 5: met in "
          + f"{int((realtime >= 5.0).sum())} / {len(runs)} runs)")  # fmt: skip
    out["timing"] = {"step_us_p50": p50.tolist(), "step_us_p99": p99.tolist(), "realtime_factor": realtime.tolist()}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
