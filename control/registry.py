"""Controllers by name, for ``forgepath.simulate(scenario, controller="hybrid")`` and the CLI.

A factory takes the plan and a dict of options and returns a controller (an object with
``compute(t, measurement, reference) -> tau``)::

    from forgepath.control.registry import register

    @register("pid")
    def make_pid(plan, options):
        return JointPID(plan.robot, **options)

The built-in controllers register themselves when their module is imported; :func:`factory`
imports that module on first use, so callers need not know where a controller lives.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

ControllerFactory = Callable[[Any, dict], Any]
"""(plan, options) -> controller."""


class ControllerOptionError(ValueError):
    """An option a controller's factory does not take, or a value it cannot use (a bad input,
    not a bug: the command line exits BAD_INPUT). Factories raise it naming the option."""


MODEL_OPTIONS = ("model_mass_scale", "stiffness_scale", "known_payload")
"""The model errors every controller's factory accepts (those that use no model ignore them)."""


@dataclass(frozen=True)
class ModelErrors:
    """What a controller gets wrong about the cell, as factory options.

    Attributes:
        mass_scale: the controller's model has link masses this factor off (1.2: +20 %).
        stiffness_scale: the surface stiffness k_e the controller assumes, times this.
        known_payload: the controller is given the plan's payload (else it estimates it, or,
            without an estimator, ignores it).
    """

    mass_scale: float = 1.0
    stiffness_scale: float = 1.0
    known_payload: bool = False


def pop_model_errors(options: dict) -> ModelErrors:
    """The model errors of `options` (a factory's own copy: they are removed from it).

    Raises:
        ControllerOptionError: a scale that is not a finite number > 0, a known_payload that
            is not true or false.
    """
    scales = {}
    for name in ("model_mass_scale", "stiffness_scale"):
        value = options.pop(name, 1.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ControllerOptionError(f"{name} is a factor > 0, got {value!r}")
        scales[name] = float(value)
    known = options.pop("known_payload", False)
    if not isinstance(known, bool):
        raise ControllerOptionError(f"known_payload is true or false, got {known!r}")
    return ModelErrors(scales["model_mass_scale"], scales["stiffness_scale"], known)


CONTROLLERS: dict[str, ControllerFactory] = {}

# Where the built-in controllers register themselves.
BUILTIN_MODULES = {
    "hybrid": "forgepath.control.hybrid.controller",
    "pid": "forgepath.control.baselines.pid",
    "ctc": "forgepath.control.baselines.ctc",
}


def register(name: str) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator registering a controller factory under `name` (replacing any earlier one)."""

    def decorate(factory: ControllerFactory) -> ControllerFactory:
        CONTROLLERS[name] = factory
        return factory

    return decorate


def controller_names() -> list[str]:
    """Every name `factory` accepts: the built-in controllers and those registered so far."""
    return sorted(set(CONTROLLERS) | set(BUILTIN_MODULES))


def factory(name: str) -> ControllerFactory:
    """The factory registered as `name`, importing the built-in controller's module if needed.

    Raises:
        KeyError: naming the known controllers, if `name` is not registered (or its built-in
            module does not exist yet or does not register it).
    """
    if name not in CONTROLLERS and name in BUILTIN_MODULES:
        module = BUILTIN_MODULES[name]
        try:
            importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:  # the module exists but something it imports does not
                raise
    if name not in CONTROLLERS:
        known = sorted(set(CONTROLLERS) | set(BUILTIN_MODULES))
        available = sorted(CONTROLLERS)
        raise KeyError(
            f"unknown controller '{name}' (names: {', '.join(known)}; available now: "
            f"{', '.join(available) or 'none'}); pass a controller object or register a factory "
            "with forgepath.control.registry.register"
        )
    return CONTROLLERS[name]
