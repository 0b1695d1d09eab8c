"""Values that flow between the simulated cell and a controller (one control period).

The cell produces a ``Measurement`` (what a real controller cabinet reads: encoders and the
wrist force/torque sensor), the reference generator a ``Reference`` (what the plan wants at
that instant), and a controller maps them to joint torques:

    tau = controller.compute(t, measurement, reference)      # (n,) N m, joint side

Frames: world frame z up. Spatial vectors are [linear, angular]; tool twists and
accelerations are LOCAL_WORLD_ALIGNED (at the TCP, world axes), as the robot's Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class Measurement:
    """What the controller reads at one control instant.

    Attributes:
        t: time, s.
        q: joint positions from the encoders, rad (n,).
        qd: joint velocities, rad/s (n,).
        wrench: wrist force/torque sensor reading, [force (N), torque (N m)] (6,), expressed in
            the sensor frame (the MJCF site ``ft_sensor`` at the flange), as the force and
            torque the tool side (tool, payload, and whatever touches them) exerts on the arm
            side. It includes the weight and inertia of the tool and payload: compensation
            is the controller's job.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6))


_Row = TypeVar("_Row", bound="_PackedRow")


class _PackedRow:
    """A frozen value that may carry its fields packed as the C step reads them (``packed``,
    not an argument): a generator that has them in a table sets its row (``with_packed``), and
    a value made anew (also by ``dataclasses.replace``) never keeps one that no longer matches
    its fields."""

    packed: np.ndarray | None

    def with_packed(self: _Row, packed: np.ndarray) -> _Row:
        """This value, its ``packed`` vector set to `packed` (its fields' values, by the
        caller's construction)."""
        object.__setattr__(self, "packed", packed)
        return self


@dataclass(frozen=True)
class ContactReference(_PackedRow):
    """Desired contact with a surface, for hybrid force control (paper eq. 16-19).

    Attributes:
        normal: unit surface normal in the world frame, pointing out of the surface (towards
            the tool); the tool presses along -normal.
        point: a point of the (undeformed) surface, world frame, m (x_e of eq. 16).
        stiffness: environment stiffness k_e the controller assumes, N/m.
        force: desired normal force magnitude the tool exerts on the surface, N (>= 0).
        force_rate, force_accel: its first and second time derivatives, N/s, N/s^2.
        packed: these fields as ``pack_contact`` gives them, or None: packed when asked
            (``_PackedRow``).
    """

    normal: np.ndarray
    point: np.ndarray
    stiffness: float
    force: float
    force_rate: float = 0.0
    force_accel: float = 0.0
    packed: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def pack(self) -> np.ndarray:
        """Its fields as one vector (CONTACT_SIZE,) in fp_reference's order (``pack_contact``)."""
        if self.packed is not None:
            return self.packed
        return pack_contact(self.normal, self.point, self.stiffness, self.force, self.force_rate, self.force_accel)


# fp_reference, what the C step gets of the plan at one instant (world frame): its fields as
# (name, "double" or "int", count, what it is), the one definition of its layout. The C
# typedef (fp_reference_type.h, control/hybrid/controller_library.py) is written from it, and
# the packing below follows it.
def _joint_and_tool_fields(n: int) -> list[tuple[str, str, int, str]]:
    return [
        ("q", "double", n, "joint reference, rad"),
        ("qd", "double", n, "rad/s"),
        ("qdd", "double", n, "rad/s^2"),
        ("position", "double", 3, "TCP position, m"),
        ("rotation", "double", 9, "tool orientation, row-major 3x3"),
        ("twist", "double", 6, "[v (m/s), omega (rad/s)] at the TCP"),
        ("accel", "double", 6, "classical [a (m/s^2), alpha (rad/s^2)]"),
    ]


_CONTACT_FIELDS = [
    ("normal", "double", 3, "contact: the surface's unit normal, out of it"),
    ("point", "double", 3, "a point of the undeformed surface, m"),
    ("stiffness", "double", 1, "its stiffness k_e, N/m"),
    ("force", "double", 1, "desired normal force, N"),
    ("force_rate", "double", 1, "N/s"),
    ("force_accel", "double", 1, "N/s^2"),
]


def reference_fields(n: int) -> list[tuple[str, str, int, str]]:
    """The fields of fp_reference for `n` joints, in memory order: the joint and tool values
    (pack_joint_and_tool), the contact (pack_contact), the upcoming contact (the same fields:
    in free motion, the contact the next segment asks for at its start, so that an early touch
    of that surface switches to force control), then two flags."""
    upcoming = [(f"upcoming_{name}", kind, count, "" if i else "free motion: the next segment's contact, the same fields")
                for i, (name, kind, count, _) in enumerate(_CONTACT_FIELDS)]  # fmt: skip
    return [*_joint_and_tool_fields(n), *_CONTACT_FIELDS, *upcoming,
            ("in_contact", "int", 1, "the plan presses on the surface above now"),
            ("upcoming", "int", 1, "the upcoming_ fields hold a contact")]  # fmt: skip


def _offsets(fields) -> dict[str, slice]:
    out, at = {}, 0
    for name, _, count, _ in fields:
        out[name], at = slice(at, at + count), at + count
    return out


CONTACT_SIZE = sum(count for _, _, count, _ in _CONTACT_FIELDS)  # doubles of fp_reference's contact fields
_CONTACT_OFFSETS = _offsets(_CONTACT_FIELDS)
CONTACT_NORMAL = _CONTACT_OFFSETS["normal"]  # where pack_contact puts the normal
CONTACT_FORCE = _CONTACT_OFFSETS["force"].start  # and the desired force


def pack_contact(normal, point, stiffness, force, force_rate, force_accel) -> np.ndarray:
    """A contact's fields (normal (3), point (3, m), stiffness (N/m), force (N), force_rate
    (N/s), force_accel (N/s^2)) as one vector (CONTACT_SIZE,) in fp_reference's order. With
    arrays of rows (the scalars (rows,), normal and point (3,) or (rows, 3)), one such vector
    per row."""
    values = dict(normal=normal, point=point, stiffness=stiffness, force=force, force_rate=force_rate,
                  force_accel=force_accel)  # fmt: skip
    scalar = (float, int)  # np.float64 is a float
    if (isinstance(stiffness, scalar) and isinstance(force, scalar) and isinstance(force_rate, scalar)
            and isinstance(force_accel, scalar) and getattr(normal, "ndim", 0) == 1 and getattr(point, "ndim", 0) == 1):  # fmt: skip
        # one contact (normal and point 1-D arrays), each step of a Python-called controller:
        # filled in place (the broadcasting below costs ~30 us, three times the C step)
        out = np.empty(CONTACT_SIZE)
        for name, where in _CONTACT_OFFSETS.items():
            out[where] = values[name]
        return out
    columns = [np.asarray(values[name], dtype=float) for name, _, _, _ in _CONTACT_FIELDS]
    columns = [c if count > 1 else c[..., None] for c, (_, _, count, _) in zip(columns, _CONTACT_FIELDS)]
    rows = np.broadcast_shapes(*(c.shape[:-1] for c in columns))
    return np.concatenate([np.broadcast_to(c, (*rows, c.shape[-1])) for c in columns], axis=-1)


_JOINT_AND_TOOL = tuple(name for name, _, _, _ in _joint_and_tool_fields(0))  # their order


def pack_joint_and_tool(q, qd, qdd, position, rotation, twist, accel) -> np.ndarray:
    """The joint and tool values as one vector (3 n + 24,) in fp_reference's order, the
    rotation row by row; stacked rows (a leading axis, rotations (rows, 3, 3)) give one such
    vector per row."""
    rotation = np.asarray(rotation)
    values = dict(q=q, qd=qd, qdd=qdd, position=position, rotation=rotation.reshape(*rotation.shape[:-2], 9),
                  twist=twist, accel=accel)  # fmt: skip
    return np.concatenate([values[name] for name in _JOINT_AND_TOOL], axis=-1)


@dataclass(frozen=True)
class Reference(_PackedRow):
    """What the plan wants at one instant.

    Attributes:
        t: time, s.
        q, qd, qdd: joint reference, rad, rad/s, rad/s^2 (n,).
        position: desired TCP position in the world frame, m (3,).
        rotation: desired TCP rotation in the world frame (3, 3); with ``position``, the pose
            (``pose`` gives it as a pin.SE3).
        twist: desired tool twist [v (m/s), omega (rad/s)] (6,), LOCAL_WORLD_ALIGNED.
        accel: desired tool acceleration [a (m/s^2), alpha (rad/s^2)] (6,), classical.
        contact: the desired contact, or None in free motion.
        payload: the 10 payload parameters the plan assumes carried (tool frame); a robust
            controller does not rely on it (the scenario says when it may).
        segment: index of the scenario segment being executed.
        packed: the joint and tool values as one vector, in the order of ``joint_and_tool``,
            or None: built when asked (``_PackedRow``).

    The arrays may be read-only views into the reference generator's tables: copy before
    editing.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    twist: np.ndarray
    accel: np.ndarray
    contact: ContactReference | None = None
    payload: np.ndarray = field(default_factory=lambda: np.zeros(10))
    segment: int = 0
    packed: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def joint_and_tool(self) -> np.ndarray:
        """[q, qd, qdd, position, rotation (row by row), twist, accel] as one vector (3 n + 24,)."""
        if self.packed is not None:
            return self.packed
        return pack_joint_and_tool(self.q, self.qd, self.qdd, self.position, self.rotation, self.twist, self.accel)

    @property
    def pose(self) -> pin.SE3:
        """The desired TCP pose in the world frame (a new pin.SE3 each access)."""
        return pin.SE3(np.array(self.rotation), np.array(self.position))
