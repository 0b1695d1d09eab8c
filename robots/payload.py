"""A rigid payload carried at the tool frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .errors import RobotError

# Payload inertial parameters, Pinocchio's dynamic-parameter order [m, m c (3), I (6)].
PAYLOAD_SIZE = 10


@dataclass(frozen=True)
class Payload:
    """Rigid body fixed to the tool frame.

    Attributes:
        mass: kg.
        com: centre of mass in the tool frame, m.
        inertia: 3x3 rotational inertia about the centre of mass, in tool-frame axes, kg m^2.
            Defaults to a solid sphere of radius 0.05 m (a compact billet), which keeps the
            body physically consistent for any mass.
    """

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        com = np.asarray(self.com, dtype=float).reshape(-1)
        if com.shape != (3,):
            raise RobotError(f"payload com must have 3 components, got {com.shape[0]}")
        object.__setattr__(self, "com", tuple(float(c) for c in com))
        if not np.isfinite(self.mass) or self.mass < 0.0:
            raise RobotError(f"payload mass must be a finite number >= 0 kg, got {self.mass}")
        if self.inertia is None:
            inertia = np.eye(3) * (0.4 * self.mass * 0.05**2)
        else:
            inertia = np.asarray(self.inertia, dtype=float)
            if inertia.shape == (3,):
                inertia = np.diag(inertia)
        if inertia.shape != (3, 3):
            raise RobotError(f"payload inertia must be 3x3 (or 3 principal moments), got {inertia.shape}")
        inertia.setflags(write=False)
        object.__setattr__(self, "inertia", inertia)
        check_rotational_inertia(inertia, what="payload inertia")

    @classmethod
    def none(cls) -> "Payload":
        """No payload: zero mass."""
        return cls(mass=0.0, inertia=np.zeros((3, 3)))

    @classmethod
    def from_dynamic_parameters(cls, pi: np.ndarray) -> "Payload":
        """Inverse of :meth:`dynamic_parameters`."""
        pi = np.asarray(pi, dtype=float).reshape(10)
        if pi[0] == 0.0:
            return cls.none()
        inertia = pin.Inertia.FromDynamicParameters(pi)
        return cls(mass=float(inertia.mass), com=tuple(inertia.lever), inertia=inertia.inertia.copy())

    def dynamic_parameters(self) -> np.ndarray:
        """Pinocchio's 10 dynamic parameters [m, mc, I_origin(6)] in the tool frame."""
        if self.mass == 0.0:
            return np.zeros(10)
        return self.to_pinocchio().toDynamicParameters()

    def to_pinocchio(self) -> pin.Inertia:
        """The payload as a ``pinocchio.Inertia`` expressed in the tool frame."""
        return pin.Inertia(self.mass, np.array(self.com), np.array(self.inertia))


def check_rotational_inertia(inertia: np.ndarray, what: str, tol: float = 1e-12) -> None:
    """Raise RobotError unless `inertia` is a physically possible rotational inertia.

    A real body's inertia about its centre of mass is symmetric, positive semi-definite and its
    principal moments satisfy the triangle inequalities (each at most the sum of the others).
    """
    inertia = np.asarray(inertia, dtype=float)
    if not np.all(np.isfinite(inertia)):
        raise RobotError(f"{what} has non-finite entries")
    if not np.allclose(inertia, inertia.T, atol=tol, rtol=1e-9):
        raise RobotError(f"{what} is not symmetric")
    moments = np.linalg.eigvalsh(inertia)
    scale = max(float(np.max(np.abs(moments))), 1.0)
    if moments[0] < -tol * scale:
        raise RobotError(f"{what} is not positive semi-definite (principal moments {moments})")
    a, b, c = moments
    if c > a + b + 1e-9 * scale:
        raise RobotError(f"{what} violates the triangle inequality: principal moment {c:.6g} > {a:.6g} + {b:.6g}")
