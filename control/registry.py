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
from collections.abc import Callable
from typing import Any

ControllerFactory = Callable[[Any, dict], Any]
"""(plan, options) -> controller."""


class ControllerOptionError(ValueError):
    """An option a controller's factory does not take (a bad input, not a bug: the command
    line exits BAD_INPUT). Factories raise it naming the option and the ones they know."""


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
