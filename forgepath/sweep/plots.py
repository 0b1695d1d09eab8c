"""Plots of a sweep as matplotlib ``Figure`` objects (no pyplot state, no backend choice):
each metric against each dimension, and a pass/fail map over two dimensions.

    figures = sweep_figures(records, sweep)       # name -> Figure
    figures["metric_rms_force_error_N"].savefig("force.png")
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .dimensions import Dimension, format_value
from .spec import Sweep
from .summary import metric_names

STATUS_COLORS = {"pass": "#2e7d32", "fail": "#c62828", "error": "#9e9e9e"}
MARKERS = "os^Dv<>P*X"


def _numeric(dimension: Dimension) -> bool:
    return dimension.sampled or all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in dimension.values)


def _positions(records: list[dict], dimension: Dimension) -> tuple[np.ndarray, list[str] | None]:
    """x of each record along `dimension` (category index for non-numeric values), tick labels."""
    values = [(r.get("params") or {}).get(dimension.key) for r in records]
    if _numeric(dimension):
        return np.array([np.nan if v is None else float(v) for v in values]), None
    order = [tuple(v) if isinstance(v, list) else v for v in dimension.values]
    index = {v: i for i, v in enumerate(order)}
    return np.array([index.get(tuple(v) if isinstance(v, list) else v, np.nan) for v in values], dtype=float), [
        format_value(v, None) for v in order
    ]


def _log_axis(dimension: Dimension) -> bool:
    if dimension.sampled:
        return dimension.log
    values = [v for v in dimension.values if isinstance(v, (int, float))]
    return len(values) > 2 and min(values) > 0 and max(values) / min(values) >= 100


def metric_figure(records: list[dict], sweep: Sweep, metric: str) -> Figure:
    """One panel per dimension: `metric` of every run (pass green, fail red; one marker per
    controller), the median per grid value, and the criterion's bound as a dashed line."""
    dims = list(sweep.dimensions) or [None]
    cols = min(3, len(dims))
    rows = math.ceil(len(dims) / cols)
    fig = Figure(figsize=(4.6 * cols, 3.4 * rows), constrained_layout=True)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    ran = [r for r in records if not r.get("error")]
    y = np.array([_value((r.get("metrics") or {}).get(metric)) for r in ran])
    criterion = sweep.criteria.get(metric)
    controllers = list(sweep.controllers)
    for ax, dimension in zip(axes, dims):
        if dimension is None:
            x, labels = np.zeros(len(ran)), None
        else:
            x, labels = _positions(ran, dimension)
        for status in ("pass", "fail"):
            for c, controller in enumerate(controllers):
                mask = np.array([r["status"] == status and r.get("controller") == controller for r in ran], dtype=bool)
                if mask.any():
                    ax.scatter(x[mask], y[mask], s=16, alpha=0.7, color=STATUS_COLORS[status],
                               marker=MARKERS[c % len(MARKERS)], label=f"{controller} {status}")  # fmt: skip
        if dimension is not None and not dimension.sampled:
            xs = sorted({v for v in x if np.isfinite(v)})
            med = [
                np.nanmedian(y[(x == v) & np.isfinite(y)]) if np.any((x == v) & np.isfinite(y)) else np.nan for v in xs
            ]
            ax.plot(xs, med, color="k", lw=1, label="median")
        if criterion is not None:
            for bound in (criterion.max, criterion.min):
                if bound is not None:
                    ax.axhline(bound, color="k", ls="--", lw=0.9)
        if dimension is not None:
            ax.set_xlabel(dimension.label)
            if labels is not None:
                ax.set_xticks(range(len(labels)), labels, rotation=30, fontsize=8)
            elif _log_axis(dimension):
                ax.set_xscale("log")
        ax.set_ylabel(metric)
        ax.grid(alpha=0.3)
    for ax in axes[len(dims) :]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        axes[0].legend(fontsize=7, loc="best")
    errors = len(records) - len(ran)
    fig.suptitle(f"{sweep.name}: {metric}" + (f" ({errors} runs with errors not shown)" if errors else ""))
    return fig


def _value(v) -> float:
    return float(v) if isinstance(v, (int, float)) else np.nan


def pass_map_figure(
    records: list[dict], sweep: Sweep, x_key: str | None = None, y_key: str | None = None
) -> Figure | None:
    """Pass rate over two dimensions (default: the first two): a grid of cells with their pass
    rate when both are grid dimensions, else every run as a point coloured pass / fail / error.
    None with fewer than two dimensions."""
    dims = {d.key: d for d in sweep.dimensions}
    if x_key is None or y_key is None:
        if len(dims) < 2:
            return None
        x_key, y_key = list(dims)[:2]
    dx, dy = dims[x_key], dims[y_key]
    fig = Figure(figsize=(6.4, 5.0), constrained_layout=True)
    ax = fig.subplots()
    if not dx.sampled and not dy.sampled:
        xs = [tuple(v) if isinstance(v, list) else v for v in dx.values]
        ys = [tuple(v) if isinstance(v, list) else v for v in dy.values]
        passed = np.zeros((len(ys), len(xs)))
        total = np.zeros((len(ys), len(xs)))
        for r in records:
            p = r.get("params") or {}
            vx, vy = p.get(x_key), p.get(y_key)
            vx, vy = (tuple(vx) if isinstance(vx, list) else vx), (tuple(vy) if isinstance(vy, list) else vy)
            if vx in xs and vy in ys:
                i, j = ys.index(vy), xs.index(vx)
                total[i, j] += 1
                passed[i, j] += r["status"] == "pass"
        rate = np.where(total > 0, passed / np.maximum(total, 1), np.nan)
        image = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
        for i in range(len(ys)):
            for j in range(len(xs)):
                if total[i, j]:
                    ax.text(j, i, f"{int(passed[i, j])}/{int(total[i, j])}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(xs)), [format_value(v, None) for v in xs], rotation=30, fontsize=8)
        ax.set_yticks(range(len(ys)), [format_value(v, None) for v in ys], fontsize=8)
        fig.colorbar(image, ax=ax, label="pass rate")
    else:
        x, _ = _positions(records, dx)
        y, _ = _positions(records, dy)
        for status, color in STATUS_COLORS.items():
            mask = np.array([r["status"] == status for r in records], dtype=bool)
            if mask.any():
                ax.scatter(x[mask], y[mask], s=18, color=color, alpha=0.75, label=status)
        ax.legend(fontsize=8)
        if _log_axis(dx):
            ax.set_xscale("log")
        if _log_axis(dy):
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    ax.set_xlabel(dx.label)
    ax.set_ylabel(dy.label)
    ax.set_title(f"{sweep.name}: pass / fail")
    return fig


def sweep_figures(records: list[dict], sweep: Sweep) -> dict[str, Figure]:
    """Every plot of the sweep by file stem: ``metric_<name>`` for each metric with a
    criterion (without criteria: the summary's default metrics), and ``pass_map`` (the first
    two dimensions) if there are two."""
    names = list(sweep.criteria) or metric_names(records, sweep)
    figures = {f"metric_{name}": metric_figure(records, sweep, name) for name in names}
    pass_map = pass_map_figure(records, sweep)
    if pass_map is not None:
        figures["pass_map"] = pass_map
    return figures


def write_figures(figures: dict[str, Figure], folder: Path, dpi: int = 110) -> list[Path]:
    """Each figure as ``folder/<name>.png``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        path = folder / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', name)}.png"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths


__all__ = ["metric_figure", "pass_map_figure", "sweep_figures", "write_figures"]
