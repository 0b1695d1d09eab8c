"""Shared fixtures: robots and their references (numeric Pinocchio, MuJoCo)."""

from __future__ import annotations

import os
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

import forgepath.robots as fr

# The rendering tests need offscreen OpenGL: without a display MuJoCo's default (GLFW) aborts
# the whole process, so choose EGL as the CLI does, before any test imports mujoco.
if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ["MUJOCO_GL"] = "egl"

UR5_RELATIVE = "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"


def ur5_urdf_path() -> Path:
    """The UR5 URDF shipped in the example-robot-data wheel."""
    return Path(metadata.distribution("example-robot-data").locate_file(UR5_RELATIVE))


def random_payload(rng: np.random.Generator) -> fr.Payload:
    """A physically consistent random payload: a cloud of point masses about its centre."""
    points = rng.normal(scale=0.08, size=(6, 3))
    masses = rng.uniform(0.5, 5.0, size=6)
    com = masses @ points / masses.sum()
    r = points - com
    inertia = sum(m * (np.dot(x, x) * np.eye(3) - np.outer(x, x)) for m, x in zip(masses, r))
    return fr.Payload(mass=float(masses.sum()), com=tuple(rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.1]), inertia=inertia)


def random_state(robot: fr.Robot, rng: np.random.Generator):
    """q inside the joint range (within +-pi), v, a, tau of realistic size."""
    lo = np.maximum(robot.limits.position_min, -np.pi)
    hi = np.minimum(robot.limits.position_max, np.pi)
    q = rng.uniform(lo, hi)
    v = rng.normal(scale=1.0, size=robot.nq)
    a = rng.normal(scale=3.0, size=robot.nq)
    tau = rng.normal(scale=50.0, size=robot.nq)
    return q, v, a, tau


def rel_err(actual, expected) -> float:
    """Max abs difference over the reference's magnitude (floored at 1 to avoid 0/0)."""
    expected = np.asarray(expected, dtype=float)
    actual = np.asarray(actual, dtype=float)  # casadi.DM -> column or matrix
    assert actual.size == expected.size
    actual = actual.reshape(expected.shape)
    return float(np.max(np.abs(actual - expected)) / max(np.max(np.abs(expected)), 1.0))


def dynamics_cases(seed: int):
    """(robot fixture name, label, payload): smec6 with none, 20 kg and a random payload; UR5."""
    rng = np.random.default_rng(seed)
    yield "smec6", "none", fr.Payload.none()
    yield "smec6", "20kg", fr.Payload(mass=20.0, com=(0.0, 0.0, 0.12))
    yield "smec6", "random", random_payload(rng)
    yield "ur5", "none", fr.Payload.none()
    yield "ur5", "random", random_payload(rng)


@pytest.fixture(scope="session")
def smec6() -> fr.Robot:
    return fr.load("smec6")


@pytest.fixture(scope="session")
def ur5() -> fr.Robot:
    return fr.load(ur5_urdf_path())
