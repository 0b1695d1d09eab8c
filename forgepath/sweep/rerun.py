"""The command line that runs one run of a sweep again, alone: ``forgepath simulate`` with the
run's controller, noise seed, duration and planning option, and a ``--set`` for every value the
sweep gave it (its ``set:`` and its point's dimension values, offsets and factors applied to
the scenario's own value). The run is deterministic, so the command gives the row's metrics,
and the folder it writes has the plots and logs a sweep does not keep (``--video`` adds one).
"""

from __future__ import annotations

import shlex
from typing import Any

from .dimensions import _value_at, scenario_value
from .spec import Sweep


def _text(value: Any) -> str:
    """A value as ``--set`` reads it back: ``0.03 m``, ``[2.0, 0.1]``, ``true``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def run_values(sweep: Sweep, record: dict) -> dict[str, str]:
    """Key path -> value (as ``--set`` writes it) of every value the sweep gave run `record`."""
    values = {f.key: _text(scenario_value(f.unit, f.value)) for f in sweep.fixed}
    params = record.get("params") or {}
    for dimension in sweep.dimensions:
        if dimension.key not in params:
            continue
        nominal = None
        if dimension.relative is not None:
            nominal = _value_at(sweep.scenario_data, dimension.target.path)
        values[dimension.key] = _text(scenario_value(dimension, params[dimension.key], nominal, dimension.relative))
    return values


def rerun_command(sweep: Sweep, record: dict, output: str | None = None) -> str:
    """The ``forgepath simulate`` command (shell-quoted) that runs `record` (a journal row of
    `sweep`) again into `output` (default ``out/<sweep>_<run id>``, beside the sweep's folder)."""
    words = ["forgepath", "simulate", str(sweep.scenario_path), "--controller", str(record.get("controller")),
             "--seed", str(record.get("noise_seed", 0))]  # fmt: skip
    if sweep.duration is not None:
        words += ["--duration", repr(float(sweep.duration))]
    if not sweep.jerk_limited:
        words.append("--no-jerk-limit")
    for key, value in run_values(sweep, record).items():
        words += ["--set", f"{key}={value}"]
    words += ["-o", output or f"out/{sweep.name}_{record['run_id']}"]
    return shlex.join(words)


__all__ = ["rerun_command", "run_values"]
