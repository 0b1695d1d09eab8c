"""Pass or fail per run, and the sweep's summary: pass rates, worst values, percentiles.

A run **passes** when it ran without error, had no safety problem (diverged, non-finite
commands, joint limit violations) and every criterion holds (a metric that was not measured,
NaN, fails its criterion). Errors count as not passing: the pass rate is passes / runs.
``error_codes`` counts the errors by the exit code ``forgepath simulate`` would give each
(3: this point cannot be planned or is not a valid scenario, 5: this machine lacks something,
1: a bug or a lost worker), which the command's own exit code follows.

Judging is done from the stored metrics whenever the table is built, so changing only the
criteria of a finished sweep and rerunning it re-judges every row without running anything.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np

from .dimensions import Dimension, format_value
from .rerun import rerun_command
from .spec import Criterion, Sweep

# Metrics summarised even without a criterion on them.
DEFAULT_METRICS = ("rms_position_error_mm", "max_position_error_mm", "rms_force_error_N", "force_overshoot_pct",
                   "torque_saturation_s", "failed_solves")  # fmt: skip
SAMPLED_BINS = 5


def judge(record: dict, criteria: dict[str, Criterion]) -> tuple[str, str | None]:
    """(status, reason): ``pass``, ``fail`` (reason: the failed criteria and safety events) or
    ``error`` (reason: the error)."""
    if record.get("error"):
        return "error", record["error"]
    metrics = record.get("metrics") or {}
    failures = list(record.get("events") or [])
    for name, criterion in criteria.items():
        value = metrics.get(name)
        if name not in metrics:
            failures.append(f"{name} not reported")
            continue
        if value is not None and not isinstance(value, (int, float)):
            failures.append(f"{name} is not a number")
            continue
        why = criterion.check(float("nan") if value is None else value)
        if why is not None:
            failures.append(f"{name} {why}")
    return ("fail", "; ".join(failures)) if failures else ("pass", None)


def _rate(statuses: list[str]) -> float | None:
    return sum(s == "pass" for s in statuses) / len(statuses) if statuses else None


def _group(records: list[dict], key) -> dict[Any, list[str]]:
    groups: dict[Any, list[str]] = {}
    for r in records:
        groups.setdefault(key(r), []).append(r["status"])
    return groups


def _hashable(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def _per_dimension(records: list[dict], dimension: Dimension) -> list[dict]:
    def value_of(r):
        return (r.get("params") or {}).get(dimension.key)

    if not dimension.sampled:
        groups = _group(records, lambda r: _hashable(value_of(r)))
        order = [_hashable(v) for v in dimension.values]
        return [{"value": list(v) if isinstance(v, tuple) else v, "label": format_value(v, dimension.unit),
                 "runs": len(groups.get(v, [])), "passed": groups.get(v, []).count("pass"),
                 "pass_rate": _rate(groups.get(v, []))} for v in order]  # fmt: skip
    values = np.array([value_of(r) for r in records], dtype=float)
    if not len(values):
        return []
    edges = (np.geomspace if dimension.log else np.linspace)(dimension.low, dimension.high, SAMPLED_BINS + 1)
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, SAMPLED_BINS - 1)
    out = []
    for b in range(SAMPLED_BINS):
        statuses = [r["status"] for r, i in zip(records, index) if i == b]
        lo, hi = float(edges[b]), float(edges[b + 1])
        out.append({"range": [lo, hi], "label": f"{format_value(lo, dimension.unit)} .. {format_value(hi, dimension.unit)}",
                    "runs": len(statuses), "passed": statuses.count("pass"), "pass_rate": _rate(statuses)})  # fmt: skip
    return out


def metric_names(records: list[dict], sweep: Sweep) -> list[str]:
    """The metrics summarised: those with criteria, then DEFAULT_METRICS that were reported."""
    reported = {name for r in records for name in (r.get("metrics") or {})}
    names = list(sweep.criteria)
    names += [m for m in DEFAULT_METRICS if m in reported and m not in names]
    return names


def _metric_summary(records: list[dict], name: str, criterion: Criterion | None, sweep: Sweep) -> dict:
    ran = [r for r in records if not r.get("error")]
    pairs = [(r, (r.get("metrics") or {}).get(name)) for r in ran]
    finite = [(r, float(v)) for r, v in pairs if isinstance(v, (int, float)) and math.isfinite(float(v))]
    out: dict[str, Any] = {"runs": len(ran), "measured": len(finite),
                           "criterion": None if criterion is None else criterion.model_dump(exclude_none=True)}  # fmt: skip
    if not finite:
        out.update(p50=None, p95=None, p99=None, worst=None, worst_run=None)
        return out
    values = np.array([v for _, v in finite])
    high_is_bad = criterion is None or criterion.worst_is_high
    worst_record, worst = (max if high_is_bad else min)(finite, key=lambda rv: rv[1])
    out.update(
        p50=float(np.percentile(values, 50)),
        p95=float(np.percentile(values, 95)),
        p99=float(np.percentile(values, 99)),
        worst=worst,
        worst_run={
            "run_id": worst_record["run_id"],
            "controller": worst_record.get("controller"),
            "seed": worst_record.get("seed"),
            "params": worst_record.get("params"),
            "rerun": rerun_command(sweep, worst_record),
        },  # fmt: skip
    )
    if criterion is not None:
        out["within"] = int(sum(criterion.check(v) is None for v in values))
    return out


def summarize(records: list[dict], sweep: Sweep, planned_runs: int | None = None) -> dict:
    """The sweep's summary (JSON-ready): counts, pass rate overall, per controller and per
    dimension value (bins of sampled dimensions), and per metric its worst value (the largest,
    or the smallest for a min criterion) with the run it came from, and p50 / p95 / p99.

    `records` must be judged (each has its ``status``)."""
    statuses = [r["status"] for r in records]
    errors: dict[str, int] = {}
    for r in records:
        if r["status"] == "error":
            errors[r["error"]] = errors.get(r["error"], 0) + 1
    pass_rate = _rate(statuses)
    summary = {
        "sweep": sweep.name,
        "scenario": str(sweep.scenario_path),
        "runs": len(records),
        "planned_runs": len(records) if planned_runs is None else planned_runs,
        "passed": statuses.count("pass"),
        "failed": statuses.count("fail"),
        "errors": statuses.count("error"),
        "error_codes": dict(
            sorted(
                Counter(
                    int(r["error_code"]) for r in records if r["status"] == "error" and r.get("error_code") is not None
                ).items()
            )
        ),
        "pass_rate": pass_rate,
        "min_pass_rate": sweep.min_pass_rate,
        "meets_min_pass_rate": None
        if sweep.min_pass_rate is None or pass_rate is None
        else pass_rate >= sweep.min_pass_rate,
        "criteria": {k: c.model_dump(exclude_none=True) for k, c in sweep.criteria.items()},
        "by_controller": {
            c: {"runs": len(s), "passed": s.count("pass"), "pass_rate": _rate(s)}
            for c, s in _group(records, lambda r: r.get("controller")).items()
        },  # fmt: skip
        "by_dimension": {d.key: {"label": d.label, "values": _per_dimension(records, d)} for d in sweep.dimensions},
        "metrics": {m: _metric_summary(records, m, sweep.criteria.get(m), sweep) for m in metric_names(records, sweep)},
        "error_texts": [{"error": text, "runs": n} for text, n in sorted(errors.items(), key=lambda kv: -kv[1])[:10]],
        "failure_reasons": _failure_reasons(records),
    }
    return summary


def _failure_reasons(records: list[dict]) -> list[dict]:
    """How often each criterion or event failed (a run may fail several)."""
    counts: dict[str, int] = {}
    for r in records:
        if r["status"] != "fail" or not r.get("reason"):
            continue
        for part in r["reason"].split("; "):
            name = part.split(" ", 1)[0] if part.split(" ", 1)[0] in (r.get("metrics") or {}) else part
            counts[name] = counts.get(name, 0) + 1
    return [{"reason": k, "runs": n} for k, n in sorted(counts.items(), key=lambda kv: -kv[1])]


def _pct(rate: float | None) -> str:
    return "n/a" if rate is None else f"{100 * rate:.1f} %"


def _num(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    lines = ["  ".join(str(h).ljust(w) if i == 0 else str(h).rjust(w) for i, (h, w) in enumerate(zip(header, widths)))]
    lines.append("  ".join("-" * w for w in widths))
    for r in rows:
        lines.append(
            "  ".join(str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
        )
    return "\n".join(lines)


def format_summary(summary: dict) -> str:
    """The summary as the command line prints it: totals, the metrics table, pass rate per
    dimension value and per controller."""
    out = [f"{summary['sweep']}: {summary['runs']} runs: {summary['passed']} passed, {summary['failed']} failed, "
           f"{summary['errors']} errors; pass rate {_pct(summary['pass_rate'])}"]  # fmt: skip
    if summary.get("min_pass_rate") is not None:
        verdict = "met" if summary["meets_min_pass_rate"] else "NOT met"
        out[-1] += f" (minimum {_pct(summary['min_pass_rate'])}: {verdict})"
    rows = []
    for name, m in summary["metrics"].items():
        c = m["criterion"] or {}
        bound = " and ".join(f"{'<=' if k == 'max' else '>='} {v:g}" for k, v in c.items()) or "-"
        within = f"{m['within']}/{m['measured']}" if "within" in m else "-"
        rows.append([name, bound, within, _num(m["p50"]), _num(m["p95"]), _num(m["p99"]), _num(m["worst"])])
    if rows:
        out += ["", _table(rows, ["metric", "criterion", "within", "p50", "p95", "p99", "worst"])]
    rows = []
    for dim in summary["by_dimension"].values():
        for v in dim["values"]:
            rows.append([dim["label"], v["label"], str(v["runs"]), _pct(v["pass_rate"])])
    for controller, c in summary["by_controller"].items():
        rows.append(["controller", controller, str(c["runs"]), _pct(c["pass_rate"])])
    if rows:
        out += ["", _table(rows, ["dimension", "value", "runs", "pass rate"])]
    reruns = [(name, m) for name, m in summary["metrics"].items() if m["criterion"] and m.get("worst_run")]
    if reruns:
        out += ["", "the worst run of each judged metric, alone (plots, logs; --video for a video):"]
        out += [f"  {name} {_num(m['worst'])}: {m['worst_run']['rerun']}" for name, m in reruns]
    if summary["error_texts"]:
        out += ["", "errors:"] + [f"  {e['runs']} x {e['error']}" for e in summary["error_texts"]]
    internal = summary.get("error_codes", {}).get(1)
    if internal:
        out += [
            f"  {internal} of them internal errors (a bug, or a worker lost every time it ran the run): "
            "their tracebacks are in the journal"
        ]
    return "\n".join(out)


__all__ = ["DEFAULT_METRICS", "format_summary", "judge", "metric_names", "summarize"]
