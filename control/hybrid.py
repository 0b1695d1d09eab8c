"""The QP-resolved hybrid position/force controller (paper section 3, eq. 6-21).

Each control step:

1. the wrist wrench moved to the TCP and the payload's own wrench (known, or estimated online
   in free motion, control/payload_estimation.py) subtracted to get the contact force
   (control/contact_force.py), in one compiled call with the joint acceleration estimate and
   the disturbance observer's update (control/sensor_readout.py);
2. the contact switch (control/contact_switch.py) decides whether the surface normal is
   position controlled, approached, or force controlled, and with which command;
3. the tasks (control/tasks.py) get their targets from the reference: tangential motion
   (eq. 12), normal force (eq. 19), orientation (SO(3) log) and posture;
4. one QP over (qdd, tau) (control/qp.py): the tasks' least-squares costs, the rigid-body
   dynamics with the measured wrench as equality (eq. 6, control/dynamics_constraint.py),
   corrected by the model error a disturbance observer estimates from the last period's
   torque and acceleration (control/disturbance_observer.py; zero with the exact model), and
   the torque, joint position and joint velocity limits as bounds (control/limits.py), on
   the model terms at the measured state (control/model_terms.py). Tasks, constraints and
   model are CasADi expressions compiled into one C function at construction; a step writes
   the state and targets into its inputs and reads OSQP's data out. When no limit is active,
   the QP's solution is the feedback-linearizing torque of eq. 8, so each task coordinate
   follows e'' + kv e' + kp e = 0 (eq. 13 and eq. 20);
5. a failed QP falls back to a damped hold, then a stop within limits (control/fallback.py).

The controller runs on the nominal model of the arm up to the wrist sensor; the payload
enters the motion loop only through the measured wrench, so it need not be known, and the
arm's own model errors (link masses, friction) are compensated by the observer.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from forgepath.robots import Robot

from .contact_switch import NO_OFFSET, ContactPhase, ContactSwitch, GuardedApproach
from .disturbance_observer import ObserverSettings
from .dynamics_constraint import RigidBodyDynamics
from .fallback import FallbackSettings, SafeFallback
from .gains import HybridGains
from .limits import JointPositionLimit, JointVelocityLimit, Limit, TorqueLimit
from .model_terms import ControllerModel, model_terms
from .parameter import Parameter
from .payload_estimation import EstimatorSettings, PayloadEstimator
from .qp import QpData, QpSettings, QpSnapshot, TaskQp, assemble_qp
from .sensor_readout import SensorReadout
from .signals import ContactReference, Measurement, Reference
from .tasks import NormalForceTask, OrientationTask, PostureTask, TangentialMotionTask

# A QP torque beyond the limit by more than this fraction (OSQP's tolerance is far smaller)
# means the solution is not trustworthy: fall back.
TORQUE_LIMIT_SLACK = 1e-3


@dataclass(frozen=True)
class HybridSettings:
    """Everything the hybrid controller can be tuned with.

    Attributes:
        gains: outer-loop gains and task weights.
        approach: guarded approach and switching thresholds.
        qp: OSQP settings.
        fallback: damped hold and stop.
        estimator: online payload estimation.
        observer: joint-torque disturbance observer that compensates model errors.
        position_horizon, velocity_horizon: s, look-ahead of the joint position and velocity
            limits (control/limits.py).
        acceleration_filter_time: s, time constant of the first-order low-pass on the joint
            acceleration differentiated from measured velocities, which the payload's inertial
            wrench is computed from (velocity noise / control period would otherwise reach
            the force loop as several N of force noise).
        known_payload: use the reference's payload for the force reading's compensation
            instead of estimating it.
        stiffness_scale: factor on the surface stiffness the controller assumes.
    """

    gains: HybridGains = field(default_factory=HybridGains)
    approach: GuardedApproach = field(default_factory=GuardedApproach)
    qp: QpSettings = field(default_factory=QpSettings)
    fallback: FallbackSettings = field(default_factory=FallbackSettings)
    estimator: EstimatorSettings = field(default_factory=EstimatorSettings)
    observer: ObserverSettings = field(default_factory=ObserverSettings)
    position_horizon: float = 0.1
    acceleration_filter_time: float = 0.01
    velocity_horizon: float = 0.02
    known_payload: bool = False
    stiffness_scale: float = 1.0


def default_limits(robot: Robot, settings: HybridSettings) -> list[Limit]:
    """Torque (Table 1 maximum), joint position and joint velocity limits of `robot`."""
    lim = robot.limits
    return [
        TorqueLimit(lim.torque_max),
        JointPositionLimit(lim.position_min, lim.position_max, settings.position_horizon),
        JointVelocityLimit(lim.velocity_max, settings.velocity_horizon),
    ]


class HybridController:
    """Hybrid position/force control resolved by a QP over (qdd, tau).

    Args:
        robot: the model the controller runs on (the nominal arm, or a perturbed one); its
            tool frame is the TCP the reference describes.
        settings: gains and the rest (HybridSettings).
        upcoming_contact: maps a free-motion segment index to the contact its successor will
            ask for (None if none), so that touching that surface early switches to force
            control; None: no look-ahead.
        limits: the QP's limits; default: ``default_limits(robot, settings)``.
        compile: compile the QP's data and the sensor readout to C, and OSQP's embedded code
            for the QP (cached; a few s the first time for a model and gains), rather than
            evaluate them in CasADi's virtual machine and solve with OSQP's Python extension
            (~10x slower per step).

    ``compute(t, state, reference) -> tau`` (N m, joint side); ``last_info`` describes the step.
    """

    def __init__(
        self,
        robot: Robot,
        settings: HybridSettings = HybridSettings(),
        upcoming_contact: Callable[[int], ContactReference | None] | None = None,
        limits: Sequence[Limit] | None = None,
        compile: bool = True,
    ):
        self.robot = robot
        self.settings = settings
        self.upcoming_contact = upcoming_contact
        n = robot.nq
        g, w = settings.gains, settings.gains.weights
        self.tangential = TangentialMotionTask(g.translation, w.tangential)
        self.normal = NormalForceTask(g.force, w.normal, approach_gains=g.translation, integral_gain=g.force_integral)
        self.orientation = OrientationTask(g.orientation, w.orientation)
        self.posture = PostureTask(n, g.posture, w.posture)
        self.tasks = (self.tangential, self.normal, self.orientation, self.posture)
        self.dynamics = RigidBodyDynamics(n)
        self.limits = list(default_limits(robot, settings) if limits is None else limits)
        self.torque_max = np.asarray(robot.limits.torque_max, dtype=float)
        self._torque_min = -self.torque_max
        self._trust_bound = self.torque_max * (1.0 + TORQUE_LIMIT_SLACK)

        # The measured state is a Parameter of the compiled QP like the tasks' targets.
        self.q = Parameter("q", n)
        self.qd = Parameter("qd", n)
        self.wrench = Parameter("wrench", 6)
        self.disturbance = Parameter("disturbance", n)
        terms = model_terms(robot, self.q.symbol, self.qd.symbol, self.wrench.symbol)
        constraints = [self.dynamics.compute_qp_equality(terms, self.disturbance.symbol)]
        constraints += [limit.compute_qp_inequalities(terms) for limit in self.limits]
        # Hessian diagonal of the tau block: torque_regularization * sum (tau_i / tau_max_i)^2.
        regularization = settings.qp.torque_regularization / self.torque_max**2
        problem = assemble_qp(self.tasks, constraints, terms, regularization)
        state = [self.q, self.qd, self.wrench, self.disturbance]
        parameters = state + [p for task in self.tasks for p in task.parameters]
        torque_scale = self.torque_max if settings.qp.scale_torques else None
        self.qp_data = QpData(problem, parameters, torque_scale, compile=compile)
        self.initial_qp = self._initial_qp()
        self.qp = TaskQp(settings.qp, initial=self.initial_qp, embedded=compile)
        self.qp.prepare(self.qp_data)  # compiles the embedded QP step now (cached), not in the first step

        self.model = ControllerModel(robot, compile=compile)  # numeric terms for the fallback
        # acceleration, tool measurement and observer in one call, reading the state Parameters'
        # buffers in place
        self.readout = SensorReadout(robot, self.torque_max, settings.observer, settings.acceleration_filter_time,
                                     (self.q.buffer, self.qd.buffer, self.wrench.buffer), compile=compile)  # fmt: skip
        self.switch = ContactSwitch(settings.approach, settings.stiffness_scale)
        self.estimator = PayloadEstimator(settings.estimator)
        self.fallback = SafeFallback(robot, self.torque_max, settings.fallback)
        self._payload_override: np.ndarray | None = None
        self.reset()

    def _initial_qp(self) -> QpSnapshot | None:
        """The QP at the robot's neutral pose, at rest, every target there: the data the
        solver is set up with before the first step loads its own (so that the exported C
        controller, whose solver OSQP generates from the same set-up, takes the same steps)."""
        n = self.robot.nq
        neutral = np.asarray(self.robot.neutral, dtype=float)
        self.q.set(neutral)
        self.posture.q.set(neutral)
        self.qp_data.evaluate()
        snapshot = self.qp_data.snapshot()
        self.q.set(np.zeros(n))
        self.posture.q.set(np.zeros(n))
        if (snapshot.l > snapshot.u).any() or not all(np.isfinite(x).all() for x in vars(snapshot).values()):
            return None  # (limits that contradict each other) the solver is set up with the first step's QP
        return snapshot

    def set_payload(self, parameters: np.ndarray) -> None:
        """The payload assumed from now on (10 dynamic parameters, tool frame, Pinocchio's
        order): with online estimation the estimator restarts from it, with a known payload
        it replaces the plan's. Kept over ``reset()``."""
        parameters = np.asarray(parameters, dtype=float).reshape(10)
        if not np.isfinite(parameters).all():
            raise ValueError(f"payload parameters must be finite, got {parameters}")
        if self.settings.known_payload:
            self._payload_override = parameters.copy()
        else:
            self.estimator.restart_from(parameters)

    def reset(self) -> None:
        """Back to the state before the first step (phase, estimates, warm start, fallback)."""
        self.qp.reset()
        self.switch.reset()
        self.estimator.reset()
        self.readout.reset()
        self.fallback.reset()
        self._last_tau: np.ndarray | None = None
        self.last_info: dict = {}
        self.last_solution = None  # the last QpSolution (None when no QP was solved)

    def compute(self, t: float, state: Measurement, reference: Reference) -> np.ndarray:
        """Joint torques (N m, joint side) for the measured `state` and the plan's `reference`."""
        tic = time.perf_counter()
        # The readings go straight into the buffers the compiled functions read.
        self.q.set(state.q)
        self.qd.set(state.qd)
        self.wrench.set(state.wrench)

        # The contact force: the wrist reading without the payload's own wrench.
        known = self.settings.known_payload
        if known:
            payload = reference.payload if self._payload_override is None else self._payload_override
        else:
            payload = self.estimator.estimate
        readout = self.readout.update(t, payload, self._last_tau)  # at the q, qd, wrench just written
        tool, qdd_measured, disturbance = readout.tool, readout.qdd_filtered, readout.disturbance

        upcoming = None
        if reference.contact is None and self.upcoming_contact is not None:
            upcoming = self.upcoming_contact(reference.segment)
        reference_position = reference.position
        switch = self.switch.update(t, reference.contact, upcoming, tool.contact_force, tool.position,
                                    reference_position)  # fmt: skip
        if switch.phase == ContactPhase.FREE and reference.contact is None and not known:
            self.estimator.observe(t, tool.regressor, tool.wrench_tool)

        self.disturbance.set(disturbance)
        if switch.position_offset is NO_OFFSET:  # (no release blending out: most steps)
            self.tangential.set_target(reference_position, reference.twist[:3], reference.accel[:3])
        else:
            self.tangential.set_target(
                reference_position + switch.position_offset,
                reference.twist[:3] + switch.velocity_offset,
                reference.accel[:3] + switch.acceleration_offset,
            )
        command = switch.normal_command
        self.tangential.set_normal(None if command is None else command.normal)
        self.normal.set_command(command)
        self.orientation.set_target(reference.rotation, reference.twist[3:], reference.accel[3:])
        self.posture.set_target(reference.q, reference.qd, reference.qdd)

        solution = None
        if not self.fallback.stopping:
            self.qp_data.evaluate()
            solution = self.qp.solve(self.qp_data)
        self.last_solution = solution
        ok = solution is not None and solution.solved and bool((np.abs(solution.tau) <= self._trust_bound).all())
        if ok:
            self.fallback.record_success()
            tau = np.minimum(np.maximum(solution.tau, self._torque_min), self.torque_max)  # np.clip: 3x slower
        else:
            terms = self.model(self.q.buffer, self.qd.buffer, self.wrench.buffer)
            tau = self.fallback.torque(t, terms, terms.wrench, qdd_measured, payload)
        self._last_tau = tau.copy()

        self.last_info = {
            "qp_solve_us": solution.solve_us if solution is not None else 0.0,
            "qp_iterations": solution.iterations if solution is not None else 0,
            "qp_status": solution.status if solution is not None else "not solved (stopping)",
            "fallback": 0 if ok else 1,
            "stopping": int(self.fallback.stopping),
            "phase": int(switch.phase),
            "normal_force": command.measured_force if command is not None else 0.0,
            "contact_force": tool.contact_force.copy(),
            "force_command": command.force if command is not None and not command.approach else 0.0,
            "payload_mass": float(payload[0]),
            "disturbance": disturbance,  # the observer replaces (never edits) its estimate
            "step_us": (time.perf_counter() - tic) * 1e6,
        }
        return tau


def make_hybrid(plan, options: dict) -> HybridController:
    """Registry factory for the hybrid controller.

    Options (all optional): any HybridSettings field, nested as dicts (``gains`` =
    {"translation": {"natural_frequency": 20}, "force": {"kp": 1600, "kv": 80}, "weights": {...}},
    ``approach``, ``qp``, ``fallback``, ``estimator``, ``position_horizon``, ...), and

        model_mass_scale: run on a model whose link masses are this factor off (1.2: +20 %);
        stiffness_scale: the surface stiffness k_e the controller assumes, times this;
        known_payload: compensate the wrist reading with the plan's payload (default: estimate).
    """
    from .model_error import with_scaled_link_masses
    from .gains import replace_from_options
    from .reference import upcoming_contacts

    options = dict(options or {})
    mass_scale = float(options.pop("model_mass_scale", 1.0))
    settings = replace_from_options(HybridSettings(), options)
    robot = with_scaled_link_masses(plan.robot, mass_scale)
    return HybridController(robot, settings, upcoming_contact=upcoming_contacts(plan).get)


def _register() -> None:
    from .registry import register

    register("hybrid")(make_hybrid)


_register()
