"""Any URDF arm: load the UR5 of example-robot-data, generate its symbolic dynamics, check them
against numeric Pinocchio, and time a joint move with Ruckig within its limits.

    python examples/04_external_urdf_arm.py

(`pip install example-robot-data`; the first call of `dynamics()` for a new robot compiles
forgepath's dynamics generator once, which takes minutes.)
"""

from importlib import metadata
from pathlib import Path

import numpy as np
import pinocchio as pin

import forgepath as fp
from forgepath.planning.timing.ruckig_moves import move

# The UR5 description inside the example-robot-data wheel.
urdf = Path(
    metadata.distribution("example-robot-data").locate_file(
        "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
    )
)
robot = fp.robots.load(urdf, tool_frame="tool0")
print(f"{robot.name}: {robot.nq} joints, torque limits {robot.limits.torque_max} N m")

dyn = robot.dynamics()  # casadi.Functions: Pinocchio's algorithms on CasADi symbols
rng = np.random.default_rng(0)
q, v, a = rng.uniform(-1, 1, (3, robot.nq))
payload = fp.robots.Payload(mass=2.0, com=(0, 0, 0.05))
tau = np.asarray(dyn.rnea(q, v, a, payload.dynamic_parameters())).ravel()
model = robot.model_with_payload(payload)
reference = pin.rnea(model, model.createData(), q, v, a)
print(f"rnea: CasADi vs numeric Pinocchio, largest difference {np.abs(tau - reference).max():.1e} N m")

q_goal = np.array([0.5, -1.2, 1.0, -0.5, 1.2, 0.3])
piece = move(robot, np.zeros(robot.nq), q_goal)  # jerk-limited, within the joint limits (Ruckig)
print(f"joint move to {q_goal}: {piece.duration:.3f} s")
