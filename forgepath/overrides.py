"""One command's ``--set KEY=VALUE`` values: a scenario value, a simulation setting or a
controller option changed for this run only, in the key paths and units of a sweep file's
``set:`` (docs/sweeps.md, "Key paths")::

    forgepath run scenarios/press_soft.yaml --set controller.approach.max_depth=30mm
    forgepath simulate s.yaml -o out/s --set payloads.spindle.mass=25kg --set noise_wrench=2

    from forgepath.overrides import with_values
    changed = with_values("s.yaml", {"payloads.spindle.mass": "25 kg", "controller.approach.max_depth": "30 mm"})
    forgepath.simulate(None, plan=forgepath.plan(changed.scenario), **changed.simulate_keywords())

The scenario values are written into the file's document and the scenario is validated again,
so every check of the format applies; an error in a value named by ``--set`` names the option.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .scenario import Scenario, ScenarioError
from .scenario.loader import scenario_from_document
from .scenario.yaml_source import YamlDocument, read_text_file, read_yaml
from .sweep.dimensions import (
    MODEL_OPTIONS,
    DimensionError,
    apply,
    check_simulation_values,
    fixed_value,
    parse_value_text,
    resolve_target,
)


@dataclass(frozen=True)
class ChangedScenario:
    """A scenario file with values changed (:func:`with_values`).

    Attributes:
        scenario: the scenario with the scenario values applied (its file and lines kept).
        values: key path -> value as given (for the sweep of ``run --sweep``, and the record
            of what was changed); kinds: key path -> "scenario", "simulation" or "controller".
        simulation: ``SimulationSettings`` / ``CellOptions`` fields (keywords of
            ``forgepath.simulate``).
        controller: controller options, nested (``{"approach": {"max_depth": 0.03}}``) and
            the model errors (``model_mass_scale``, ...), for the controller's factory.
    """

    scenario: Scenario
    values: dict[str, Any] = field(default_factory=dict)
    kinds: dict[str, str] = field(default_factory=dict)
    simulation: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)

    def simulate_keywords(self, controller_options: bool = True) -> dict[str, Any]:
        """Keywords for ``forgepath.simulate``: the settings, and the controller options unless
        `controller_options` is False (then only the model errors, which every controller takes)."""
        options = self.controller if controller_options else {k: v for k, v in self.controller.items()
                                                               if k in MODEL_OPTIONS}  # fmt: skip
        return {**self.simulation, **copy.deepcopy(options)}


def parse_set_option(text: str, source: Path | None = None) -> tuple[str, Any]:
    """``KEY=VALUE`` (one ``--set``) as (key, value as a sweep file's ``set:`` writes it)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip() or not value.strip():
        raise ScenarioError(source, f"--set {text}", None,
                            "write --set KEY=VALUE, e.g. --set payloads.spindle.mass=25kg")  # fmt: skip
    try:
        return key.strip(), parse_value_text(value.strip())
    except DimensionError as exc:
        raise ScenarioError(source, f"--set {key.strip()}", None, str(exc)) from None


def with_values(path: str | Path, values: Mapping[str, Any] | Sequence[str]) -> ChangedScenario:
    """The scenario file `path` with `values` applied: a mapping key path -> value (``"25 kg"``,
    ``0.03``, ``[2.0, 0.1]``; a text is read as ``--set`` reads it), or ``--set`` texts
    ``KEY=VALUE``.

    Raises:
        ScenarioError: the file is invalid; a key path names nothing (``--set KEY`` in the
            message); or the scenario with the values is invalid (naming the option when the
            problem is in a value it set, else the file's line, the values named).
    """
    path = Path(path)
    if isinstance(values, Mapping):  # a text value reads as --set's does: "2.0" is a number, "25 kg" a mass
        values = {key: parse_value_text(v) if isinstance(v, str) else v for key, v in values.items()}
    else:
        values = dict(parse_set_option(text, path) for text in values)
    document = read_yaml(read_text_file(path, "scenario"), path)
    data = copy.deepcopy(document.data)
    simulation: dict = {}
    controller: dict = {}
    targets = {}
    for key, value in values.items():
        try:
            if not isinstance(data, dict):
                raise DimensionError("the file is not a scenario mapping")
            target = resolve_target(key, data)
            number, unit = fixed_value(value)
            into = controller if target.kind == "controller" else simulation
            apply(target, number, data, into, unit)
        except DimensionError as exc:
            raise ScenarioError(path, f"--set {key}", None, str(exc)) from None
        targets[key] = target
    _check_settings(simulation, targets, path)
    try:
        scenario = scenario_from_document(YamlDocument(data, document.lines), path)
    except ScenarioError as exc:
        raise _named(exc, path, targets) from None
    kinds = {key: t.kind if t.kind in ("scenario", "controller") else "simulation" for key, t in targets.items()}
    return ChangedScenario(scenario, dict(values), kinds, simulation, controller)


def _check_settings(simulation: dict, targets: dict, path: Path) -> None:
    """The simulation settings the values give, built once here so that a value they refuse
    (``delay_samples=-1``) fails before any planning, naming its --set: the one refused alone,
    or all of them for values refused only together (``control_dt`` not a multiple of the
    ``physics_dt`` given with it)."""
    keys = [k for k, t in targets.items() if t.kind == "simulation"]  # a registered kind checks its own
    if not keys:
        return  # (the check imports the cell, and MuJoCo with it)
    try:
        check_simulation_values(simulation)
        return
    except DimensionError as exc:
        together = exc
    for key in keys:
        alone: dict = {}
        apply(targets[key], simulation[targets[key].path[0]], {}, alone)
        try:
            check_simulation_values(alone)
        except DimensionError as exc:
            raise ScenarioError(path, f"--set {key}", None, str(exc)) from None
    raise ScenarioError(path, f"--set {', '.join(keys)}", None, str(together)) from None


def _named(exc: ScenarioError, path: Path, targets: dict) -> ScenarioError:
    """`exc` pointing at the ``--set`` whose value it is about, or naming the values set."""
    from .scenario.errors import format_key_path

    for key, target in targets.items():
        own = format_key_path(target.path) if target.kind == "scenario" else None
        if own and exc.key_path and (exc.key_path == own or exc.key_path.startswith((own + ".", own + "["))):
            return ScenarioError(path, f"--set {key}", None, exc.reason)
    scenario_keys = [k for k, t in targets.items() if t.kind == "scenario"]
    if not scenario_keys:
        return exc
    return ScenarioError(exc.path, exc.key_path, exc.line, f"{exc.reason} (with --set {', '.join(scenario_keys)})")


__all__ = ["ChangedScenario", "parse_set_option", "with_values"]
