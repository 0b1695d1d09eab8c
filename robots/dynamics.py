"""The robot's symbolic dynamics as casadi.Functions (Pinocchio's algorithms on casadi::SX).

The generator (``forgepath.robots.codegen``) is run for the arm with its tool frame at the
origin of the tool's parent joint; :func:`load_dynamics` then composes the tool placement (the
TCP offset a scenario sets with ``Robot.with_tool``) onto those functions in CasADi, with
rigid-body formulas that are exact, not approximations:

* pose: ``T_tool = T_joint M`` (``M`` the tool's placement in the joint frame);
* Jacobian (LOCAL_WORLD_ALIGNED): ``J_lin = J_lin_joint - [r]x J_ang`` with ``r = R_joint p_M``
  the tool point's offset in world axes; the angular rows are those of the joint;
* ``dJ/dt v``: the classical acceleration of the tool point for zero joint acceleration,
  ``a_joint + alpha x r + omega x (omega x r)``, ``omega = J_ang v``, ``alpha`` the angular part;
* roll-pitch-yaw and its rate map: the closed forms of the generator's kinematics.cpp
  (Pinocchio's ``computeRpyJacobianInverse``, WORLD), on the composed rotation;
* payload: its dynamic parameters are linear in the frame they are given in, so a payload in
  the tool frame is ``A(M) pi`` in the joint frame; rnea, aba, the mass matrix, gravity and the
  nonlinear effects take ``A(M) payload`` and the regressor becomes ``Y_joint A(M)``.

So every TCP offset of one arm shares one set of generated functions, which lets forgepath ship
them for its built-in robots (``robots/data/generated``) and start without a C++ compile.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import casadi
import numpy as np
import pinocchio as pin

# Coulomb friction is smoothed as coulomb * tanh(v / FRICTION_SMOOTHING) so that the friction
# model stays differentiable for optimisation and control; 0.01 rad/s is well below any
# commanded speed, so the smoothing changes the friction torque only while reversing.
FRICTION_SMOOTHING = 0.01  # rad/s


@dataclass(frozen=True)
class Dynamics:
    """casadi.Functions of one robot, joint order as in ``robot.model``.

    Inputs: q (rad), v (rad/s), a (rad/s^2), tau (N m) and ``payload``: the payload's 10
    Pinocchio dynamic parameters ``[m, m c, I_origin]`` in the tool frame (zeros: no payload).
    All spatial quantities are in the world frame; Jacobians are 6 x n, LOCAL_WORLD_ALIGNED
    (linear velocity of the tool point first, then angular velocity).
    """

    fk: casadi.Function  # fk(q) -> 4x4 homogeneous tool pose in the world frame
    jacobian: casadi.Function  # jacobian(q) -> 6 x n
    jacobian_dot_v: casadi.Function  # jacobian_dot_v(q, v) -> 6: dJ/dt v (m/s^2, rad/s^2)
    mass_matrix: casadi.Function  # mass_matrix(q, payload) -> n x n, armature included
    nonlinear_effects: casadi.Function  # nonlinear_effects(q, v, payload) -> n: C(q, v) v + g(q)
    gravity: casadi.Function  # gravity(q, payload) -> n
    friction: casadi.Function  # friction(v) -> n: viscous and (smoothed) Coulomb friction torque
    rnea: casadi.Function  # rnea(q, v, a, payload) -> n: inverse dynamics, N m
    aba: casadi.Function  # aba(q, v, tau, payload) -> n: forward dynamics, rad/s^2
    rpy_rate_map: casadi.Function  # rpy_rate_map(q) -> 3x3 T of eq. 5: d(rpy)/dt = T omega
    tool_rpy: casadi.Function  # tool_rpy(q) -> 3: roll, pitch, yaw of the tool (rad)
    payload_regressor: casadi.Function  # (q, v, a) -> n x 10: rnea(.., p) - rnea(.., 0) = Y p
    # Where the serialized functions generated for the tool frame at its parent joint live (the
    # tool placement is composed onto them when loading, see the module docstring).
    directory: Path

    def functions(self) -> dict[str, casadi.Function]:
        """Every casadi.Function, by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "directory"}


def friction_function(coulomb: np.ndarray, viscous: np.ndarray) -> casadi.Function:
    """friction(v) = viscous * v + coulomb * tanh(v / FRICTION_SMOOTHING), joint side."""
    v = casadi.SX.sym("v", len(coulomb))
    tau = casadi.DM(viscous) * v + casadi.DM(coulomb) * casadi.tanh(v / FRICTION_SMOOTHING)
    return casadi.Function("friction", [v], [tau], ["v"], ["tau"])


def _skew(r) -> casadi.SX:
    return casadi.vertcat(
        casadi.horzcat(0, -r[2], r[1]), casadi.horzcat(r[2], 0, -r[0]), casadi.horzcat(-r[1], r[0], 0)
    )


def parameter_transform(placement: pin.SE3) -> np.ndarray:
    """The 10 x 10 matrix A with ``pi_parent = A pi_child`` for a body whose Pinocchio dynamic
    parameters ``[m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (inertia about the frame origin) are
    given in a frame at `placement` in the parent frame.

    ``m' = m``, ``h' = R h + m p`` and ``I' = R I R^T + [Rh]x^T [p]x + [p]x^T [Rh]x + m [p]x^T [p]x``
    are linear in the parameters, so the columns are the images of the unit vectors (exact).
    """
    R, p = placement.rotation, placement.translation

    def skew(x):
        return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])

    def moved(pi):
        m, h = pi[0], pi[1:4]
        Ixx, Ixy, Iyy, Ixz, Iyz, Izz = pi[4:]
        inertia = np.array([[Ixx, Ixy, Ixz], [Ixy, Iyy, Iyz], [Ixz, Iyz, Izz]])
        Rh, P = R @ h, skew(p)
        out = R @ inertia @ R.T + skew(Rh).T @ P + P.T @ skew(Rh) + m * P.T @ P
        return np.concatenate([[m], Rh + m * p, out[[0, 0, 1, 0, 1, 2], [0, 1, 1, 2, 2, 2]]])

    return np.column_stack([moved(e) for e in np.eye(10)])


def compose_tool(functions: dict[str, casadi.Function], placement: pin.SE3) -> dict[str, casadi.Function]:
    """The functions of the tool at `placement` in its parent joint's frame, from the generated
    ones of the tool frame at the joint origin (names, inputs and outputs unchanged)."""
    f = functions
    n = f["rnea"].size1_in(0)
    q, v, a, tau = (casadi.SX.sym(name, n) for name in ("q", "v", "a", "tau"))
    payload = casadi.SX.sym("payload", 10)
    A = casadi.DM(parameter_transform(placement))
    at_joint = casadi.mtimes(A, payload)
    joint_pose = f["fk"](q)
    pose = casadi.mtimes(joint_pose, casadi.DM(placement.homogeneous))
    R = pose[:3, :3]
    r = casadi.mtimes(joint_pose[:3, :3], casadi.DM(placement.translation))  # joint -> tool point, world axes
    J_joint = f["jacobian"](q)
    J = casadi.vertcat(J_joint[:3, :] - casadi.mtimes(_skew(r), J_joint[3:, :]), J_joint[3:, :])
    omega = casadi.mtimes(J_joint[3:, :], v)
    jdv = f["jacobian_dot_v"](q, v)
    alpha = jdv[3:]
    jdv_tool = casadi.vertcat(jdv[:3] + casadi.cross(alpha, r) + casadi.cross(omega, casadi.cross(omega, r)), alpha)
    # R = Rz(yaw) Ry(pitch) Rx(roll), as in kinematics.cpp (matrixToRpy branches on values).
    rpy = casadi.vertcat(
        casadi.atan2(R[2, 1], R[2, 2]),
        casadi.atan2(-R[2, 0], casadi.sqrt(R[2, 1] * R[2, 1] + R[2, 2] * R[2, 2])),
        casadi.atan2(R[1, 0], R[0, 0]),
    )
    sp, cp, sy, cy = casadi.sin(rpy[1]), casadi.cos(rpy[1]), casadi.sin(rpy[2]), casadi.cos(rpy[2])
    tp = sp / cp
    T = casadi.vertcat(
        casadi.horzcat(cy / cp, sy / cp, 0), casadi.horzcat(-sy, cy, 0), casadi.horzcat(cy * tp, sy * tp, 1)
    )

    def fn(name, inputs, output):
        # cse merges the subexpressions that two inlined functions (e.g. jacobian and
        # jacobian_dot_v, each with its own forward kinematics) compute alike.
        template = f[name]
        return casadi.Function(name, inputs, [casadi.cse(output)], template.name_in(), template.name_out())

    return {
        "fk": fn("fk", [q], pose),
        "tool_rpy": fn("tool_rpy", [q], rpy),
        "rpy_rate_map": fn("rpy_rate_map", [q], T),
        "jacobian": fn("jacobian", [q], J),
        "jacobian_dot_v": fn("jacobian_dot_v", [q, v], jdv_tool),
        "rnea": fn("rnea", [q, v, a, payload], f["rnea"](q, v, a, at_joint)),
        "nonlinear_effects": fn("nonlinear_effects", [q, v, payload], f["nonlinear_effects"](q, v, at_joint)),
        "gravity": fn("gravity", [q, payload], f["gravity"](q, at_joint)),
        "mass_matrix": fn("mass_matrix", [q, payload], f["mass_matrix"](q, at_joint)),
        "aba": fn("aba", [q, v, tau, payload], f["aba"](q, v, tau, at_joint)),
        "payload_regressor": fn("payload_regressor", [q, v, a], casadi.mtimes(f["payload_regressor"](q, v, a), A)),
    }


def load_dynamics(
    directory: Path, coulomb: np.ndarray, viscous: np.ndarray, tool_placement: pin.SE3 | None = None
) -> Dynamics:
    """Load the generated functions from `directory` and add the friction model.

    `tool_placement`: where the tool frame is in the frame the functions were generated for
    (its parent joint's, see the module docstring); None: use them as they are.
    """
    loaded = {p.stem: casadi.Function.load(str(p)) for p in Path(directory).glob("*.casadi")}
    if tool_placement is not None:
        loaded = compose_tool(loaded, tool_placement)
    return Dynamics(friction=friction_function(coulomb, viscous), directory=Path(directory), **loaded)
