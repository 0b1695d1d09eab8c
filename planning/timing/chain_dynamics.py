"""Inverse dynamics and tool speeds of a serial arm at thousands of samples in one call.

Planning evaluates the torque and the tool speed at every sample of its dense checks (20 000
and more per check, several checks per path). One ``pin.rnea`` call is fast in C++, but a
Python loop over the samples costs 1.5-2.5 us per sample, and the tool speed through the
Jacobian (``ToolKinematics.pose_and_jacobian``) about 5 us. This module runs the same recursive
Newton-Euler algorithm on all samples at once with numpy (measured on a 6-axis arm: about 0.7
us per sample for torques, 0.25 us for tool speeds), on the same Pinocchio model (link
inertias with the payload, armature), so the results agree with Pinocchio to round-off
(tests/test_chain_dynamics.py).

Every vector is a (3, kinds, m) array, one column per sample, in the frame of its joint.
Joints about a coordinate axis (RX, RY, RZ: most arms) rotate two components into each other;
other axes use Rodrigues' formula folded into constant 9 x 3 matrices ([R P; R (I - P); R K]
for R the joint placement, P = a a^T, K = [a]x for the axis a), one small matrix product and
two scalings. Samples go in chunks of a couple of thousand, so the working arrays stay in the
cache; cross products are written in place (each numpy call costs about a microsecond).

Only chains of 1-dof revolute and prismatic joints (any axis) are handled; ``from_model``
returns None for other models, and callers fall back to per-sample Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

_CHUNK = 2048  # samples per pass: the working arrays stay in the cache
_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _joint_kind(joint) -> tuple[bool, np.ndarray] | None:
    """(revolute?, unit axis) of a 1-dof revolute or prismatic Pinocchio joint, else None."""
    name = joint.shortname()
    for prefix, revolute in (("JointModelR", True), ("JointModelP", False)):
        suffix = name[len(prefix) :]
        if not name.startswith(prefix):
            continue
        if suffix in _AXES:
            return revolute, np.array(_AXES[suffix])
        if suffix in ("evoluteUnaligned", "rismaticUnaligned"):
            axis = np.asarray(joint.extract().axis, dtype=float)
            return revolute, axis / np.linalg.norm(axis)
    return None


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-wise cross product of (3, m) arrays (in place into one output: ~40 % faster
    than stacking three fresh rows)."""
    out = np.empty_like(a)
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def _double_cross(w: np.ndarray, r: np.ndarray) -> np.ndarray:
    """w x (w x r) for (3, m) w and a constant (3,) r: w (w . r) - r |w|^2."""
    return w * (r @ w) - r[:, None] * np.einsum("im,im->m", w, w)


def _across(parts: np.ndarray, x: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Vectors x (3, kinds, m) moved across a joint: A x + cos B x + sin C x, parts = [A; B; C]."""
    y = (parts @ x.reshape(3, -1)).reshape(3, 3, *x.shape[1:])
    out = y[1] * cos
    out += y[0]
    out += y[2] * sin
    return out


def _rotate_about_axis(x: np.ndarray, k: int, cos: np.ndarray, sin: np.ndarray, inverse: bool) -> np.ndarray:
    """Rot(e_k, q) x (or its transpose, `inverse`) for x (3, kinds, m): two components mix."""
    a, b = (k + 1) % 3, (k + 2) % 3
    s = -sin if inverse else sin
    out = np.empty_like(x)
    out[k] = x[k]
    np.multiply(x[a], cos, out=out[a])
    out[a] -= x[b] * s
    np.multiply(x[b], cos, out=out[b])
    out[b] += x[a] * s
    return out


@dataclass(frozen=True)
class _Joint:
    parent: int  # index of the parent joint, -1 for the base
    revolute: bool
    axis: np.ndarray  # (3,) in the joint frame
    axis_index: int  # k if the axis is the unit vector e_k (RX, RY, RZ joints), else -1
    translation: np.ndarray  # (3,) joint origin in the parent joint's frame
    to_child_parts: np.ndarray  # (9, 3): parent-frame vector -> [1, cos, sin] parts in the joint frame
    to_parent_parts: np.ndarray  # (9, 3): joint-frame vector -> the same parts in the parent's frame
    translation_cross: np.ndarray  # (3, 3): x -> translation x x
    mass: float
    com: np.ndarray  # (3,) centre of mass in the joint frame
    com_cross: np.ndarray  # (3, 3): x -> com x x
    inertia: np.ndarray  # (3, 3) rotational inertia about the centre of mass
    armature: float
    rotation: np.ndarray  # (3, 3) of the joint placement
    rotated: bool  # whether that rotation is not the identity

    def to_child(self, x: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
        """Vectors x (3, kinds, m) in the parent's frame, expressed in this joint's frame."""
        if not (self.revolute and self.axis_index >= 0):
            return _across(self.to_child_parts, x, cos, sin)
        if self.rotated:
            x = (self.rotation.T @ x.reshape(3, -1)).reshape(x.shape)
        return _rotate_about_axis(x, self.axis_index, cos, sin, inverse=True)

    def to_parent(self, x: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
        """Vectors x (3, kinds, m) in this joint's frame, expressed in the parent's frame."""
        if not (self.revolute and self.axis_index >= 0):
            return _across(self.to_parent_parts, x, cos, sin)
        out = _rotate_about_axis(x, self.axis_index, cos, sin, inverse=False)
        return (self.rotation @ out.reshape(3, -1)).reshape(x.shape) if self.rotated else out


@dataclass(frozen=True)
class SerialChain:
    """A Pinocchio model of 1-dof joints, arranged for batched Newton-Euler recursions."""

    joints: tuple[_Joint, ...]
    gravity: np.ndarray  # (3,) in the world (base) frame, m/s^2

    @classmethod
    def from_model(cls, model: pin.Model) -> "SerialChain | None":
        """The chain of `model`, or None if some joint is not a 1-dof revolute or prismatic one."""
        if model.nq != model.nv or model.nq != model.njoints - 1:
            return None
        joints = []
        for j in range(1, model.njoints):
            kind = _joint_kind(model.joints[j])
            if kind is None or model.joints[j].idx_q != j - 1:
                return None
            revolute, axis = kind
            placement = model.jointPlacements[j]
            rotation, translation = placement.rotation, placement.translation
            if revolute:
                P, K = np.outer(axis, axis), _skew(axis)
            else:
                P, K = np.eye(3), np.zeros((3, 3))  # a prismatic joint does not rotate
            # Rot(a, q) = P + cos (I - P) + sin K, so Rot^T R^T x and R Rot x split into
            # constant, cos and sin parts of constant matrices.
            to_child = np.vstack([P @ rotation.T, (np.eye(3) - P) @ rotation.T, -K @ rotation.T])
            to_parent = np.vstack([rotation @ P, rotation @ (np.eye(3) - P), rotation @ K])
            inertia = model.inertias[j]
            com = np.array(inertia.lever)
            joints.append(_Joint(
                parent=model.parents[j] - 1, revolute=revolute, axis=axis,
                axis_index=int(np.argmax(axis)) if np.count_nonzero(axis) == 1 and axis.max() == 1.0 else -1,
                translation=np.array(translation),
                to_child_parts=to_child, to_parent_parts=to_parent, translation_cross=_skew(translation),
                mass=float(inertia.mass), com=com, com_cross=_skew(com), inertia=np.array(inertia.inertia),
                armature=float(model.armature[j - 1]), rotation=np.array(rotation),
                rotated=not np.allclose(rotation, np.eye(3), rtol=0.0, atol=1e-15),
            ))  # fmt: skip
        return cls(tuple(joints), np.array(model.gravity.linear, dtype=float))

    @property
    def nq(self) -> int:
        return len(self.joints)

    def _forward(self, q, cos, sin, qd, qdd) -> list[np.ndarray]:
        """Per joint, in its frame, a (3, kinds, m) array: angular velocity w and linear
        velocity v of its origin (qdd None), or w, angular acceleration dw and the linear
        acceleration of its origin with gravity (qdd given).

        A prismatic joint's origin is its placement's, moved by d = axis q along the axis."""
        m = qd.shape[0]
        kinds = 2 if qdd is None else 3
        states: list[np.ndarray] = []
        for i, joint in enumerate(self.joints):
            if joint.parent < 0:
                parent = np.zeros((3, kinds, m))
                if qdd is not None:
                    parent[:, 2] = -self.gravity[:, None]  # the base accelerates up at g instead
            else:
                p = states[joint.parent]
                parent = np.empty((3, kinds, m))
                w_p = p[:, 0]
                parent[:, 0] = w_p
                # r x w = -(w x r): cross products with constant vectors are matrix products.
                if qdd is None:
                    parent[:, 1] = p[:, 1] - joint.translation_cross @ w_p
                else:
                    parent[:, 1] = p[:, 1]
                    parent[:, 2] = (p[:, 2] - joint.translation_cross @ p[:, 1]
                                    + _double_cross(w_p, joint.translation))  # fmt: skip
            state = joint.to_child(parent, cos[i], sin[i])
            axis = joint.axis[:, None]
            if joint.revolute and joint.axis_index >= 0:
                # About e_k: w += e_k qd, dw += e_k qdd + w x e_k qd, component by component.
                k = joint.axis_index
                a, b = (k + 1) % 3, (k + 2) % 3
                w = state[:, 0]
                w[k] += qd[:, i]
                if qdd is not None:
                    dw = state[:, 1]
                    dw[k] += qdd[:, i]
                    dw[a] += w[b] * qd[:, i]
                    dw[b] -= w[a] * qd[:, i]
            elif joint.revolute:
                w = state[:, 0]
                w += axis * qd[:, i]
                if qdd is not None:
                    state[:, 1] += axis * qdd[:, i] + _cross(w, axis * qd[:, i])
            else:
                w, d, slide = state[:, 0], axis * q[:, i], axis * qd[:, i]
                if qdd is None:
                    state[:, 1] += _cross(w, d) + slide
                else:
                    dw = state[:, 1]
                    state[:, 2] += _cross(dw, d) + _cross(w, _cross(w, d)) + 2.0 * _cross(w, slide) + axis * qdd[:, i]
            states.append(state)
        return states

    def _chunks(self, m: int):
        return (slice(k, min(k + _CHUNK, m)) for k in range(0, m, _CHUNK))

    def rnea(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques (m, n) for samples (m, n) of q, qd, qdd: what ``pin.rnea`` gives."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        tau = np.empty_like(q)
        for chunk in self._chunks(len(q)):
            tau[chunk] = self._rnea(q[chunk], qd[chunk], qdd[chunk])
        return tau

    def _trig(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        revolute = np.array([j.revolute for j in self.joints])
        angle = np.where(revolute, q, 0.0).T  # prismatic joints do not rotate
        return np.cos(angle), np.sin(angle)

    def _rnea(self, q, qd, qdd) -> np.ndarray:
        cos, sin = self._trig(q)
        states = self._forward(q, cos, sin, qd, qdd)
        wrench = []  # per joint (3, 2, m): force and moment about its origin, in its frame
        for joint, state in zip(self.joints, states):
            w, dw, acc = state[:, 0], state[:, 1], state[:, 2]
            out = np.empty_like(state[:, :2])
            # m (a_origin + dw x c + w x (w x c)) at the centre of mass c
            out[:, 0] = joint.mass * (acc - joint.com_cross @ dw + _double_cross(w, joint.com))
            out[:, 1] = joint.inertia @ dw + _cross(w, joint.inertia @ w) + joint.com_cross @ out[:, 0]
            wrench.append(out)
        tau = np.empty_like(q)
        for i in range(self.nq - 1, -1, -1):
            joint, out = self.joints[i], wrench[i]
            load = out[:, 1] if joint.revolute else out[:, 0]  # moment about / force along the axis
            along = load[joint.axis_index] if joint.axis_index >= 0 else joint.axis @ load
            tau[:, i] = along + joint.armature * qdd[:, i]
            if joint.parent >= 0:
                if not joint.revolute:  # moment about the placement's origin, d = axis q behind
                    out[:, 1] += _cross(joint.axis[:, None] * q[:, i], out[:, 0])
                moved = joint.to_parent(out, cos[i], sin[i])
                parent = wrench[joint.parent]
                parent += moved
                parent[:, 1] += joint.translation_cross @ moved[:, 0]
        return tau

    def point_speeds(
        self, joint: int, point: np.ndarray, q: np.ndarray, qd: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Linear speed (m,) of a point fixed to `joint`'s body (`point` in that joint's frame)
        and the body's angular speed (m,), for samples (m, n) of q and qd."""
        q, qd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd))
        linear, angular = np.empty(len(q)), np.empty(len(q))
        point_cross = _skew(np.asarray(point, dtype=float))
        for chunk in self._chunks(len(q)):
            cos, sin = self._trig(q[chunk])
            state = self._forward(q[chunk], cos, sin, qd[chunk], None)[joint]
            w, v = state[:, 0], state[:, 1]
            speed = v - point_cross @ w
            linear[chunk] = np.sqrt(np.einsum("ij,ij->j", speed, speed))
            angular[chunk] = np.sqrt(np.einsum("ij,ij->j", w, w))
        return linear, angular
