"""``index.html`` for the report folder of ``forgepath run``: one static page, no scripts.

The folder, as ``forgepath run`` writes it::

    <folder>/comparison.json          metrics of each controller
    <folder>/plan/                    trajectory, summary.json, PNG plots of the plan
    <folder>/<controller>/            metrics.json, logs, PNG plots (and video.mp4) of a run
    <folder>/robustness/              with ``forgepath run --sweep``: the default robustness
                                      sweep's folder (summary.json, results.csv, plots/)

The page shows the metrics of the controllers side by side (with units), each simulation plot
of the controllers side by side, the videos, the robustness sweep's pass rates (overall and per
dimension value) and plots, the plan's summary and plots, and links to the data files. Everything is referenced by relative paths, so the folder can be moved or served
as it is; the CSS is inline, nothing is fetched from the network, and every text is escaped.
"""

from __future__ import annotations

import html
import json
import math
import os
import struct
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import quote

PLAN_FOLDER = "plan"
ROBUSTNESS_FOLDER = "robustness"  # the default sweep of forgepath run --sweep (forgepath.sweep.robustness)
INDEX = "index.html"
VIDEO = "video.mp4"

# (metric key, label, unit, decimals); other metrics found are shown after these, by key.
METRICS: tuple[tuple[str, str, str, int], ...] = (
    ("rms_position_error_mm", "RMS position error", "mm", 3),
    ("max_position_error_mm", "max position error", "mm", 3),
    ("rms_orientation_error_deg", "RMS orientation error", "deg", 3),
    ("max_orientation_error_deg", "max orientation error", "deg", 3),
    ("rms_force_error_N", "RMS normal force error", "N", 2),
    ("max_force_N", "max normal force in contact", "N", 1),
    ("force_overshoot_pct", "force overshoot at impact", "%", 1),
    ("torque_saturation_s", "torque saturation", "s", 3),
    ("nan_hold_s", "non-finite commands held", "s", 3),
    ("joint_limit_violations", "joint limit violations", "", 0),
    ("failed_solves", "failed QP solves, held by the fallback", "", 0),
    ("qp_solve_us_p50", "QP solve p50", "µs", 1),
    ("qp_solve_us_p99", "QP solve p99", "µs", 1),
    ("step_us_p50", "controller step p50", "µs", 1),
    ("step_us_p99", "controller step p99", "µs", 1),
    ("realtime_factor", "real-time factor (simulated / wall time)", "", 1),
    ("simulated_s", "simulated time", "s", 2),
    ("diverged", "simulation diverged", "", 0),
)
# Metrics where the smaller value is the better one: the best controller's value is in bold.
LOWER_IS_BETTER = frozenset({
    "rms_position_error_mm", "max_position_error_mm", "rms_orientation_error_deg", "max_orientation_error_deg",
    "rms_force_error_N", "force_overshoot_pct", "torque_saturation_s", "nan_hold_s", "joint_limit_violations",
    "failed_solves",
})  # fmt: skip
_UNIT_SUFFIXES = (("_mm", "mm"), ("_deg", "deg"), ("_pct", "%"), ("_us", "µs"), ("_ms", "ms"), ("_N", "N"), ("_s", "s"))

# Plots in the order shown, with captions; other PNGs of a folder follow, by file name.
PLAN_PLOTS = (
    ("tool_path.png", "tool centre point path (world frame)"),
    ("tool_speed.png", "tool speed against the segments' caps"),
    ("joint_position.png", "joint positions against the joint ranges"),
    ("joint_velocity.png", "joint velocities against Table 1 max speed"),
    ("joint_torque.png", "joint torques against Table 1 max torque"),
)
SIMULATION_PLOTS = (
    ("normal_force.png", "normal contact force, desired against actual"),
    ("cartesian_path.png", "working path, desired against actual (paper Fig. 13)"),
    ("joint1_tracking.png", "joint 1 tracking (paper Figs. 6-9)"),
    ("joint2_tracking.png", "joint 2 tracking (paper Figs. 6-9)"),
    ("torques_joints_1_3.png", "torques of joints 1-3 (paper Figs. 10-12)"),
)
DATA_FILES = ("metrics.json", "log.csv", "log.npz", "trajectory.csv", "trajectory.npz", "summary.json")
SWEEP_PLOTS = (("pass_map.png", "pass rate over the first two dimensions (runs passed / runs per cell)"),)
SWEEP_FILES = (("results.csv", "one row per run: its values, metrics, status and reason"),
               ("summary.json", "pass rates per dimension value, metric percentiles, worst runs"))  # fmt: skip

CSS = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0; color: #1d2330;
       background: #f4f5f7; }
main { max-width: 1500px; margin: 0 auto; padding: 24px 28px 48px; }
h1 { font-size: 26px; margin: 0 0 4px; } h2 { font-size: 20px; margin: 32px 0 10px; border-bottom: 1px solid #ccd;
     padding-bottom: 4px; } h3 { font-size: 16px; margin: 18px 0 6px; }
p.lead { color: #4a5263; margin: 0 0 16px; }
table { border-collapse: collapse; background: #fff; box-shadow: 0 1px 2px #0002; }
th, td { padding: 5px 12px; border-bottom: 1px solid #e3e5ea; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; } th.num { text-align: right; }
td.unit { color: #667; } tr:last-child td { border-bottom: none; } td.best { font-weight: 700; }
.grid { display: grid; gap: 14px; align-items: start; }
figure { margin: 0; background: #fff; padding: 8px; box-shadow: 0 1px 2px #0002; }
figure img, figure video { display: block; width: 100%; height: auto; }
figcaption { font-size: 13px; color: #4a5263; margin-top: 4px; }
.missing { color: #a33; font-style: italic; padding: 20px 8px; }
ul.files { margin: 4px 0; padding-left: 20px; } code { font-size: 13px; }
.bad { color: #a33; font-weight: 700; } .good { color: #286a2f; font-weight: 700; }
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _href(folder: Path, path: Path) -> str:
    """Relative URL of `path` from `folder` (each segment percent-encoded, '/' separated)."""
    return "/".join(quote(part) for part in path.relative_to(folder).parts)


def _png_size(path: Path) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR chunk, None if it is not a PNG."""
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    return struct.unpack(">II", head[16:24])


def _label(key: str) -> tuple[str, str, int]:
    for known, label, unit, digits in METRICS:
        if key == known:
            return label, unit, digits
    for suffix, unit in _UNIT_SUFFIXES:
        if key.endswith(suffix):
            return key[: -len(suffix)].replace("_", " "), unit, 3
    return key.replace("_", " "), "", 3


def _format(key: str, value: Any, digits: int) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool) or key == "diverged":
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            return "n/a"
        return f"{value:.{digits}f}"
    return str(value)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _controller_metrics(folder: Path, results: Mapping[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Metrics by controller: from `results`, else comparison.json, else <controller>/metrics.json."""
    if results is not None:
        return {name: dict(result.metrics) for name, result in results.items()}
    comparison = _read_json(folder / "comparison.json")
    if isinstance(comparison, dict):
        return {str(name): dict(m) for name, m in comparison.items() if isinstance(m, dict)}
    found = {}
    for sub in sorted(p for p in folder.iterdir() if p.is_dir() and p.name not in (PLAN_FOLDER, ROBUSTNESS_FOLDER)):
        metrics = _read_json(sub / "metrics.json")
        if isinstance(metrics, dict):
            found[sub.name] = metrics
    return found


def _metrics_table(metrics: dict[str, dict[str, Any]]) -> str:
    names = list(metrics)
    keys = [key for key, *_ in METRICS if any(key in m for m in metrics.values())]
    keys += sorted({key for m in metrics.values() for key in m} - set(keys))
    head = "".join(f'<th class="num">{_e(name)}</th>' for name in names)
    rows = [f"<tr><th>metric</th><th>unit</th>{head}</tr>"]
    for key in keys:
        label, unit, digits = _label(key)
        values = [metrics[name].get(key) for name in names]
        numbers = [v for v in values if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)]
        best = min(numbers) if key in LOWER_IS_BETTER and len(numbers) > 1 and len(set(numbers)) > 1 else None
        cells = "".join(
            f'<td class="num{" best" if best is not None and v == best else ""}">{_e(_format(key, v, digits))}</td>'
            for v in values
        )
        rows.append(f'<tr><td title="{_e(key)}">{_e(label)}</td><td class="unit">{_e(unit)}</td>{cells}</tr>')
    return "<table>\n" + "\n".join(rows) + "\n</table>"


def _pngs(directory: Path, known: tuple[tuple[str, str], ...]) -> list[tuple[str, str]]:
    """(file name, caption) of the PNGs in `directory`: the known ones in order, then the rest."""
    present = {p.name for p in directory.glob("*.png")} if directory.is_dir() else set()
    ordered = [(name, caption) for name, caption in known if name in present]
    ordered += [(name, name[:-4].replace("_", " ")) for name in sorted(present - {n for n, _ in known})]
    return ordered


def _figure(folder: Path, path: Path, caption: str) -> str:
    if not path.exists():
        return f'<figure><div class="missing">{_e(path.name)} was not written</div><figcaption>{_e(caption)}</figcaption></figure>'
    size = _png_size(path)
    dims = f' width="{size[0]}" height="{size[1]}"' if size else ""
    src = _e(_href(folder, path))
    return (f'<figure><a href="{src}"><img src="{src}" alt="{_e(caption)}"{dims} loading="lazy"></a>'
            f"<figcaption>{_e(caption)}</figcaption></figure>")  # fmt: skip


def _grid(cells: list[str], columns: int) -> str:
    style = f"grid-template-columns: repeat({max(columns, 1)}, minmax(0, 1fr))"
    return f'<div class="grid" style="{style}">\n' + "\n".join(cells) + "\n</div>"


def _videos(folder: Path, names: list[str]) -> str:
    cells = []
    for name in names:
        video = folder / name / VIDEO
        if video.exists():
            cells.append(f'<figure><video controls preload="metadata" src="{_e(_href(folder, video))}"></video>'
                         f"<figcaption>{_e(name)}: replay of the simulated run (<a href=\"{_e(_href(folder, video))}\">"
                         f"{_e(VIDEO)}</a>)</figcaption></figure>")  # fmt: skip
    if not cells:
        return ""
    return "<h2>Videos</h2>\n" + _grid(cells, max(len(cells), 2))  # a single video at half the width


def _plan_section(folder: Path, plan: Any) -> str:
    plan_dir = folder / PLAN_FOLDER
    summary = plan.summary() if plan is not None else _read_json(plan_dir / "summary.json")
    parts = ["<h2>Plan</h2>"]
    if isinstance(summary, dict):
        within = summary.get("within_limits")
        verdict = ('<span class="good">within the limits</span>' if within
                   else '<span class="bad">beyond the limits</span>' if within is not None else "")  # fmt: skip
        duration = summary.get("duration_s")
        parts.append(f"<p>{_e(summary.get('scenario', ''))} on {_e(summary.get('robot', ''))}: "
                     f"{_e(_format('duration_s', duration, 2))} s, {verdict}.</p>")  # fmt: skip
        segments = summary.get("segments") or []
        if segments:
            rows = ["<tr><th>segment</th><th>kind</th><th class=\"num\">start [s]</th><th class=\"num\">end [s]</th>"
                    "<th>limits reached</th></tr>"]  # fmt: skip
            for seg in segments:
                reached = seg.get("limits_reached") or {}
                limits = "; ".join(f"{family}: {', '.join(map(str, names))}" for family, names in reached.items())
                rows.append(f"<tr><td>{_e(seg.get('name', ''))}</td><td>{_e(seg.get('type', seg.get('kind', '')))}</td>"
                            f"<td class=\"num\">{_e(_format('t', seg.get('t_start_s'), 3))}</td>"
                            f"<td class=\"num\">{_e(_format('t', seg.get('t_end_s'), 3))}</td>"
                            f"<td>{_e(limits or '-')}</td></tr>")  # fmt: skip
            parts.append("<table>\n" + "\n".join(rows) + "\n</table>")
        parts.extend(_stops_paragraphs(summary))
    plots = _pngs(plan_dir, PLAN_PLOTS)
    if plots:
        parts.append(_grid([_figure(folder, plan_dir / name, caption) for name, caption in plots], 2))
    elif not isinstance(summary, dict):
        parts.append('<p class="missing">no plan folder</p>')
    return "\n".join(parts)


def _stops_paragraphs(summary: dict) -> list[str]:
    """Where a protective stop from the plan takes the arm, and the segments slowed for it."""
    parts = []
    stops = summary.get("protective_stops")
    if isinstance(stops, dict):
        closest, margin = stops.get("min_clearance_m"), stops.get("joint_range_margin_deg")
        room = ("no braking comes near the cell" if closest is None else
                f"the closest {closest * 1e3:.1f} mm ({' / '.join(stops.get('closest_pair') or ())} "
                f"at {_format('t', stops.get('t_s'), 2)} s)")  # fmt: skip
        within = f", at least {margin:.0f} deg inside every joint range" if margin is not None else ""
        problems = stops.get("problems") or []
        verdict = (f'<span class="bad">{_e("; ".join(problems))}</span>' if problems
                   else '<span class="good">clear</span>')  # fmt: skip
        parts.append(f"<p>Protective stops from {_e(stops.get('stops_checked'))} states of the free motion: "
                     f"{_e(room)}{_e(within)}; {verdict}.</p>")  # fmt: skip
    for slowed in summary.get("slowed_for_stops") or ():
        parts.append(f"<p>Segment {_e(slowed.get('segment'))} slowed to {_e(_format('v', slowed.get('linear_m_s'), 3))} "
                     f"m/s and {_e(_format('w', slowed.get('angular_deg_s'), 0))} deg/s for its protective stops "
                     f"(at its speed: {_e(slowed.get('problem'))}).</p>")  # fmt: skip
    return parts


def _percent(rate: Any) -> str:
    return f"{100 * rate:.1f} %" if isinstance(rate, (int, float)) and math.isfinite(rate) else "n/a"


def _criteria(criteria: Any) -> str:
    parts = []
    for name, bound in (criteria or {}).items():
        label, unit, _ = _label(name)
        for kind, symbol in (("max", "≤"), ("min", "≥")):
            if isinstance(bound, dict) and bound.get(kind) is not None:
                parts.append(f"{label} {symbol} {bound[kind]:g} {unit}".rstrip())
    return ", ".join(parts)


def _values_set(folder: Path) -> str:
    """What ``--set`` changed from the scenario file (``set.json``), so that the page does not
    pass for the file's nominal run."""
    values = _read_json(folder / "set.json")
    if not isinstance(values, dict) or not values:
        return ""
    items = ", ".join(f"<code>{_e(key)}={_e(value)}</code>" for key, value in values.items())
    return f'<p class="lead">Run with values changed from the scenario file (<code>--set</code>): {items}.</p>'


def _robustness_section(folder: Path) -> str:
    """The robustness sweep's pass rate, overall and per dimension value, why runs did not
    pass, its plots and its table (``robustness/``; nothing without that folder)."""
    sweep_dir = folder / ROBUSTNESS_FOLDER
    if not sweep_dir.is_dir():
        return ""
    summary = _read_json(sweep_dir / "summary.json")
    parts = ["<h2>Robustness</h2>"]
    if not isinstance(summary, dict):
        parts.append('<p class="missing">the robustness sweep wrote no summary.json</p>')
        return "\n".join(parts)
    by_dimension = summary.get("by_dimension") or {}
    varied = ", ".join(str(d.get("label", key)) for key, d in by_dimension.items())
    rate = summary.get("pass_rate")
    verdict = "good" if rate == 1 else "bad"
    parts.append(f"<p>The robustness sweep <code>{_e(summary.get('sweep', ''))}</code>: {_e(summary.get('runs'))} "
                 f"simulated runs of the plan{f' varying {_e(varied)}' if varied else ''}. Pass rate "
                 f'<span class="{verdict}">{_e(_percent(rate))}</span>: {_e(summary.get("passed"))} passed, '
                 f"{_e(summary.get('failed'))} failed, {_e(summary.get('errors'))} errors.</p>")  # fmt: skip
    criteria = _criteria(summary.get("criteria"))
    if criteria:
        parts.append(f"<p>A run passes when it has no safety problem and {_e(criteria)}.</p>")
    rows = ['<tr><th>dimension</th><th>value</th><th class="num">runs</th><th class="num">passed</th>'
            '<th class="num">pass rate</th></tr>']  # fmt: skip
    for key, dimension in by_dimension.items():
        for value in dimension.get("values") or []:
            rows.append(f'<tr><td title="{_e(key)}">{_e(dimension.get("label", key))}</td>'
                        f'<td>{_e(value.get("label", ""))}</td><td class="num">{_e(value.get("runs"))}</td>'
                        f'<td class="num">{_e(value.get("passed"))}</td>'
                        f'<td class="num">{_e(_percent(value.get("pass_rate")))}</td></tr>')  # fmt: skip
    if len(rows) > 1:
        parts.append("<table>\n" + "\n".join(rows) + "\n</table>")
    why = [(r.get("reason"), r.get("runs")) for r in summary.get("failure_reasons") or []]
    why += [(f"error {r.get('error')}", r.get("runs")) for r in summary.get("error_texts") or []]
    items = [f"<li>{_e(reason)}: {_e(runs)} runs</li>" for reason, runs in why]
    if items:
        parts.append('<p>Why runs did not pass:</p>\n<ul class="files">\n' + "\n".join(items) + "\n</ul>")
    reruns = [(name, m) for name, m in (summary.get("metrics") or {}).items()
              if isinstance(m, dict) and m.get("criterion") and (m.get("worst_run") or {}).get("rerun")]  # fmt: skip
    if reruns:
        items = [f"<li>{_e(name)} {_e(m.get('worst'))}: <code>{_e(m['worst_run']['rerun'])}</code></li>"
                 for name, m in reruns]  # fmt: skip
        parts.append("<p>The worst run of each judged metric, to run again alone (its plots and logs; "
                     '<code>--video</code> for a video):</p>\n<ul class="files">\n' + "\n".join(items) + "\n</ul>")  # fmt: skip
    plots_dir = sweep_dir / "plots"
    known = dict(SWEEP_PLOTS)
    plots = [(name, known.get(name) or _sweep_caption(name)) for name, _ in _pngs(plots_dir, SWEEP_PLOTS)]
    # the pass map at half the width, the metrics (a panel per dimension) at the full width
    figures = {name: _figure(folder, plots_dir / name, caption) for name, caption in plots}
    for columns, cells in ((2, [f for n, f in figures.items() if n in known]),
                           (1, [f for n, f in figures.items() if n not in known])):  # fmt: skip
        if cells:
            parts.append(_grid(cells, columns))
    links = [f'<li><a href="{_e(_href(folder, sweep_dir / name))}"><code>{_e(_href(folder, sweep_dir / name))}</code>'
             f"</a>: {_e(what)}</li>" for name, what in SWEEP_FILES if (sweep_dir / name).exists()]  # fmt: skip
    if links:
        parts.append('<ul class="files">\n' + "\n".join(links) + "\n</ul>")
    return "\n".join(parts)


def _sweep_caption(name: str) -> str:
    stem = name[:-4]
    if stem.startswith("metric_"):
        label, unit, _ = _label(stem.removeprefix("metric_"))
        return f"{label}{f' [{unit}]' if unit else ''} of each run against each dimension"
    return stem.replace("_", " ")


def _simulation_plots(folder: Path, names: list[str]) -> str:
    known = [name for name, _ in SIMULATION_PLOTS]
    captions = dict(SIMULATION_PLOTS)
    found = set()
    for name in names:
        found |= {n for n, _ in _pngs(folder / name, SIMULATION_PLOTS)}
    order = [n for n in known if n in found] + sorted(found - set(known))
    parts = ["<h2>Simulation plots</h2>"] if order else []
    for plot in order:
        caption = captions.get(plot, plot[:-4].replace("_", " "))
        parts.append(f"<h3>{_e(caption)}</h3>")
        parts.append(_grid([_figure(folder, folder / name / plot, name) for name in names], len(names)))
    return "\n".join(parts)


def _files(folder: Path, names: list[str]) -> str:
    items = []
    for path in [folder / "comparison.json", *(folder / sub / f for sub in [PLAN_FOLDER, *names] for f in DATA_FILES)]:
        if path.exists():
            items.append(f'<li><a href="{_e(_href(folder, path))}"><code>{_e(_href(folder, path))}</code></a></li>')
    return '<h2>Data files</h2>\n<ul class="files">\n' + "\n".join(items) + "\n</ul>" if items else ""


def write_html_report(
    folder: str | Path,
    plan: Any = None,
    results: Mapping[str, Any] | None = None,
    *,
    title: str | None = None,
) -> Path:
    """Write ``index.html`` into the report folder `folder` (as ``forgepath run`` writes it).

    Args:
        folder: the report folder: ``plan/``, one folder per controller, ``comparison.json``,
            and ``robustness/`` if a robustness sweep was run into it. The page links what is
            there (PNG plots, ``<controller>/video.mp4``, data files) by relative paths; what
            is missing is left out or marked missing.
        plan: the ``forgepath.planner.Plan`` (its summary: duration, segments, limits); None
            reads ``plan/summary.json``.
        results: ``SimulationResult`` by controller name, for the metrics (in this order);
            None reads ``comparison.json``, or else each ``<controller>/metrics.json``.
        title: the page's heading; default "forgepath report: <scenario>".

    Returns:
        The path of ``index.html`` (written under a temporary name and renamed).

    Metrics are in the units their names say (mm, deg, N, %, s, µs); the table states them.
    """
    folder = Path(folder)
    metrics = _controller_metrics(folder, results)
    names = list(metrics) or sorted(p.name for p in folder.iterdir()
                                    if p.is_dir() and p.name not in (PLAN_FOLDER, ROBUSTNESS_FOLDER))  # fmt: skip
    summary = plan.summary() if plan is not None else _read_json(folder / PLAN_FOLDER / "summary.json")
    scenario = summary.get("scenario") if isinstance(summary, dict) else None
    description = getattr(getattr(plan, "scenario", None), "description", None) if plan is not None else None
    heading = title or f"forgepath report: {scenario or folder.name}"
    from . import __version__

    body = [
        f"<h1>{_e(heading)}</h1>",
        f'<p class="lead">{_e(description)}</p>' if description else "",
        f'<p class="lead">Controllers: {_e(", ".join(names) or "none")}. Written by forgepath {_e(__version__)}.</p>',
        _values_set(folder),
        "<h2>Metrics</h2>",
        _metrics_table(metrics) if metrics else '<p class="missing">no metrics found</p>',
        _videos(folder, names),
        _simulation_plots(folder, names),
        _robustness_section(folder),
        _plan_section(folder, plan),
        _files(folder, names),
    ]
    page = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{_e(heading)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n"
        + "\n".join(part for part in body if part)
        + "\n</main>\n</body>\n</html>\n"
    )
    index = folder / INDEX
    temporary = folder / f".{INDEX}.{os.getpid()}.partial"
    try:
        temporary.write_text(page, encoding="utf-8")
        os.replace(temporary, index)
    finally:
        temporary.unlink(missing_ok=True)
    return index


__all__ = ["write_html_report"]
