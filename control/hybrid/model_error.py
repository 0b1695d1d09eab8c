"""Deliberately wrong models, for running a controller on a model that differs from the cell."""

from __future__ import annotations

from dataclasses import replace

import pinocchio as pin

from forgepath.robots import Robot


def with_scaled_link_masses(robot: Robot, scale: float) -> Robot:
    """`robot` whose links are `scale` times as heavy (mass and rotational inertia together,
    as if the links were made of a denser material: centres of mass stay put).

    The motors' reflected rotor inertia (armature) and the friction are left as they are: they
    come from the drive data, not from the link masses. scale = 1 returns `robot` itself.
    The new model's dynamics are generated on first use (a fraction of a second once the
    generator is built).
    """
    if scale <= 0.0:
        raise ValueError(f"model_mass_scale must be > 0, got {scale}")
    if scale == 1.0:
        return robot
    model = robot.model.copy()
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(inertia.mass * scale, inertia.lever.copy(), inertia.inertia * scale)
    return replace(robot, model=model)
