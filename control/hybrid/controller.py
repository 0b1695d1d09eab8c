"""The QP-resolved hybrid position/force controller (paper section 3, eq. 6-21).

Each control step, in C (control/hybrid/controller_c/: forgepath_controller.c and its parts, the one
implementation, which ``forgepath export-c`` ships too):

1. the wrist wrench moved to the TCP and the payload's own wrench (known, or estimated online
   in free motion by recursive least squares, control/hybrid/payload_estimation.py) subtracted to
   get the contact force (control/cell/contact_force.py);
2. the contact switch decides whether the surface normal is position controlled, approached,
   or force controlled, and with which command (control/hybrid/contact_switch.py);
3. the tasks (control/hybrid/tasks.py) get their targets from the reference: tangential motion
   (eq. 12), normal force (eq. 19), orientation (SO(3) log) and posture;
4. one QP over (qdd, tau) (control/hybrid/qp.py): the tasks' least-squares costs, the rigid-body
   dynamics with the measured wrench as equality (eq. 6, control/hybrid/dynamics_constraint.py),
   corrected by the model error a disturbance observer estimates from the last period's
   torque and acceleration (control/hybrid/disturbance_observer.py), and the torque, joint position
   and joint velocity limits as bounds (control/hybrid/limits.py), solved by OSQP's embedded code
   warm-started from the prediction of its last two solutions. When no limit is active, the
   QP's solution is the feedback-linearizing torque of eq. 8, so each task coordinate
   follows e'' + kv e' + kp e = 0 (eq. 13 and eq. 20);
5. a failed QP falls back to the torque last sent, then a jerk-limited stop (control/hybrid/fallback.py).

What Python does: write the tasks, limits and model as CasADi expressions, have them
generated and compiled with the C step into one library (cached, control/hybrid/controller_library.py),
fill its settings from HybridSettings, and each step hand it the measurement and the
reference (``compute``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from forgepath.control.cell.contact_force import tool_measurement_function
from forgepath.control.cell.signals import ContactReference, Measurement, Reference
from forgepath.control.hybrid.contact_switch import GuardedApproach
from forgepath.control.hybrid.controller_binding import ControllerBinding
from forgepath.control.hybrid.controller_library import ControllerCode, build_library
from forgepath.control.hybrid.disturbance_observer import ObserverSettings, observer_update_function
from forgepath.control.hybrid.dynamics_constraint import RigidBodyDynamics
from forgepath.control.hybrid.fallback import FallbackSettings, stop_limits
from forgepath.control.hybrid.gains import HybridGains
from forgepath.control.hybrid.limits import JointPositionLimit, JointVelocityLimit, Limit, TorqueLimit
from forgepath.control.hybrid.model_terms import model_terms, model_terms_function
from forgepath.control.hybrid.parameter import Parameter, constant
from forgepath.control.hybrid.payload_estimation import (
    EstimatorSettings,
    prior_covariance,
    rls_update_function,
    row_weight,
)
from forgepath.control.hybrid.qp import (
    MAX_ITER_RESIDUAL_FACTOR,
    QpData,
    QpSettings,
    QpSnapshot,
    assemble_qp,
    osqp_settings,
)
from forgepath.control.hybrid.tasks import NormalForceTask, OrientationTask, PostureTask, TangentialMotionTask
from forgepath.robots import Robot
from forgepath.robots.dynamics import FRICTION_SMOOTHING

# A QP torque beyond the limit by more than this fraction (OSQP's tolerance is far smaller)
# means the solution is not trustworthy: fall back.
TORQUE_LIMIT_SLACK = 1e-3


@dataclass(frozen=True)
class SupervisionSettings:
    """The step's supervision (issue 14): each rule's event engages the protective stop.

    Attributes:
        enabled: check the rules.
        force_limit: N, contact force limit (None: the plan's largest ``max_force``, see
            make_hybrid; 1e9 without a plan).
        collision_torque_fraction: joint torque residual threshold floor, fraction of Table 1's
            torque; the threshold adds ``collision_residual_factor`` x |model error estimate|
            (the observer's), so a model error the observer carries widens it.
        collision_filter_time: s, the fast residual's low-pass.
        collision_steps, force_limit_steps: steps beyond a collision threshold / the force
            limit in a row (the compensated reading spikes for up to 3 samples where an
            unsmoothed plan's acceleration jumps).
        collision_force: N, change of the payload-compensated wrist force over its slow
            baseline (``collision_force_filter_time``) in free motion: a tool collision. Off
            (1e9 N) by default: on the deburring plan's last fast move the compensated force
            changes by 108 N with the 6 kg spindle known and by 265 N with a 20 kg payload the
            controller is estimating, so no fixed threshold both catches a tool collision and
            spares a normal run; the joint-torque residual rule watches collisions instead.
        contact_side_force: N, the payload-compensated contact force across the surface normal
            while pressing beyond which the tool has run into something (a frictionless
            surface gives none; with friction mu, set it above mu x max_force); counted like
            the force limit, ``force_limit_steps`` in a row.
        reference_jump_accel: m/s^2, a step of the reference's TCP acceleration between two
            periods this large holds the side-force rule off for 3 acceleration filter times
            (the compensated reading lags the real acceleration by that filter, and spikes by
            the payload's mass times the step: 600 N for 20 kg at a sharp turn without jerk
            limits).
        tracking_error_max: m, TCP position error (tangential in contact).
        force_error_fraction, force_error_floor, force_error_time: pressing, the size of the
            payload-compensated reading's error against the plan's force, low-passed over 20
            ms, beyond this share of the plan's force plus this floor (N) for this long (s),
            the time of a search for a lost touch not counted: the force loop does not hold the
            plan's force, or oscillates (0 s: off).
        ft_frozen_steps, ft_invalid_steps: a bit-identical F/T reading while moving (or all
            zeros after a load while pressing: ft_dropout) / a non-finite one, that many steps
            in a row.
        ft_force_range, ft_torque_range: N, N m, the F/T sensor's range.
        encoder_jump_max: rad, a position step beyond the velocities' trapezoidal integral.
        retract_distance, retract_time: m, s, the stop's retraction (quintic) along the contact
            normal, or along the force of a tool collision. retract_time is its duration after
            a collision, the force limit or a fall (surface_missing): a reflex. After other
            events (nothing pushes) it is at least that, and long enough to keep each joint's
            share within half the braking's acceleration and jerk limits (the braking takes
            the other half).
        model_error_fraction: the disturbance observer's model-error estimate beyond this
            share of its bound (``ObserverSettings.limit_fraction`` of Table 1's torque) on a
            joint: the model, the reading in it, no longer explains the arm's torques (a
            reading that drifts, a link leaning on something). 0: off. Normal runs reach 38 %
            of the bound at most (ur10_deburr with its links' model 20 % heavier).
        model_error_time: s, for this long (a link that hits something is the collision
            rule's, within 2 ms; the observer's estimate takes up the hit too).
        implied_force_filter_time: s, pressing, the low-pass on the contact force the joint
            torques imply: the reading less what the disturbance observer took up along the
            normal (its estimate's force there, (J^T n).d_hat / |J^T n|^2) since the press
            settled. Beyond ``force_limit``, or as far below the plan's force as that is above
            it with the reading not, the reading disagrees with the joints: the tool presses
            harder, or less, than read (an F/T bias drifting): event ``implied_force``. 0: off.
        payload_mismatch_time: s, in free motion with the payload estimated, the estimator
            rejecting every observation (a force residual beyond its ``outlier_force``) for
            this long: the reading no longer fits the payload it had learnt (a payload dropped
            or broken off, a sensor offset that jumped). 0: off.
        collision_retract_angle: rad, after a link collision (the joint-torque residual rule)
            the stop gives way by this much in joint space along the external joint torque,
            each joint's share scaled by its Table 1 torque (a reflex, as industrial arms
            back off after a collision rather than stay pressed against the obstacle).
    """

    enabled: bool = True
    force_limit: float | None = None
    collision_torque_fraction: float = 0.05
    collision_residual_factor: float = 0.5
    collision_filter_time: float = 0.002
    collision_steps: int = 2
    force_limit_steps: int = 4
    collision_force: float = 1e9  # off by default: see the docstring
    collision_force_filter_time: float = 0.2
    contact_side_force: float = 100.0
    reference_jump_accel: float = 0.5
    tracking_error_max: float = 0.02
    force_error_fraction: float = 0.25
    force_error_floor: float = 5.0
    force_error_time: float = 0.5
    ft_frozen_steps: int = 10
    ft_invalid_steps: int = 5
    ft_force_range: float = 5000.0
    ft_torque_range: float = 500.0
    encoder_jump_max: float = 5e-4
    retract_distance: float = 0.005
    retract_time: float = 0.04
    collision_retract_angle: float = 0.05
    model_error_fraction: float = 0.9
    model_error_time: float = 0.1
    payload_mismatch_time: float = 0.2
    implied_force_filter_time: float = 0.05


@dataclass(frozen=True)
class HybridSettings:
    """Everything the hybrid controller can be tuned with.

    Attributes:
        gains: outer-loop gains and task weights.
        approach: guarded approach and switching thresholds.
        qp: OSQP settings.
        fallback: the hold and the stop of a failed QP.
        estimator: online payload estimation.
        observer: joint-torque disturbance observer that compensates model errors.
        position_horizon, velocity_horizon: s, look-ahead of the joint position and velocity
            limits (control/hybrid/limits.py).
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
    supervision: SupervisionSettings = field(default_factory=SupervisionSettings)


def default_limits(robot: Robot, settings: HybridSettings) -> list[Limit]:
    """Torque (Table 1 maximum), joint position and joint velocity limits of `robot`."""
    lim = robot.limits
    return [
        TorqueLimit(lim.torque_max),
        JointPositionLimit(lim.position_min, lim.position_max, settings.position_horizon),
        JointVelocityLimit(lim.velocity_max, settings.velocity_horizon),
    ]


class HybridController:
    """Hybrid position/force control resolved by a QP over (qdd, tau): the C step, bound.

    Args:
        robot: the model the controller runs on (the nominal arm, or a perturbed one); its
            tool frame is the TCP the reference describes.
        settings: gains and the rest (HybridSettings); run-time values of the C step, so
            other settings reuse the compiled library.
        upcoming_contact: maps a free-motion segment index to the contact its successor will
            ask for (None if none), so that touching that surface early switches to force
            control; None: no look-ahead.
        limits: the QP's limits; default: ``default_limits(robot, settings)``.

    ``compute(t, state, reference) -> tau`` (N m, joint side); ``last_info`` describes the step.
    The C library is built (a C compiler is needed) once per robot model and QP shape and
    cached on disk.
    """

    def __init__(
        self,
        robot: Robot,
        settings: HybridSettings = HybridSettings(),
        upcoming_contact: Callable[[int], ContactReference | None] | None = None,
        limits: Sequence[Limit] | None = None,
    ):
        self.robot = robot
        self.settings = settings
        self.upcoming_contact = upcoming_contact
        n = robot.nq
        self.torque_max = np.asarray(robot.limits.torque_max, dtype=float)
        self.limits = list(default_limits(robot, settings) if limits is None else limits)
        self.qp_data = _qp_data(robot, settings, self.limits)
        self.code = ControllerCode(
            n, self.qp_data,
            (self.qp_data.function, tool_measurement_function(robot), observer_update_function(robot),
             rls_update_function(), model_terms_function(robot)),
            osqp_settings(settings.qp), _equality_rows(robot, self.qp_data),
        )  # fmt: skip
        self.binding = ControllerBinding(build_library(self.code), n, self.code.constants, upcoming_contact)
        self.c_settings = c_settings(self)
        self.binding.init(self.c_settings)
        m = self.qp_data.structure.shape[0]
        self._qp = self.binding.qp_view(m, len(self.qp_data.p_index[0]), len(self.qp_data.a_index[0]))
        self._payload_override: np.ndarray | None = None
        self.reset()

    def set_payload(self, parameters: np.ndarray) -> None:
        """The payload assumed from now on (10 dynamic parameters, tool frame, Pinocchio's
        order): with online estimation the estimator restarts from it, with a known payload
        it replaces the plan's. Kept over ``reset()``."""
        parameters = np.asarray(parameters, dtype=float).reshape(10)
        if not np.isfinite(parameters).all():
            raise ValueError(f"payload parameters must be finite, got {parameters}")
        if self.settings.known_payload:
            self._payload_override = parameters.copy()
        self.binding.set_payload(parameters)

    def request_stop(self) -> None:
        """A protective stop from the next step on, as the cell's safety controller asks for
        one (a light curtain, a door, a stop button): out of a pressed surface along its
        normal, then each joint's jerk-limited braking, held until ``reset()``; the event
        ``stop_requested`` unless another came first (fp_controller_request_stop)."""
        self.binding.request_stop()

    def reset(self) -> None:
        """Back to the state before the first step (phase, estimates, warm start, stop)."""
        self.binding.reset()
        self._payload: np.ndarray | None = None  # the reference's payload last set (known_payload)
        if self._payload_override is not None:
            self.binding.set_payload(self._payload_override)
        self._info: dict | None = None
        self._stepped = False

    @property
    def stopped(self) -> bool:
        """The last step was in the protective stop (latched until ``reset()``)."""
        return self._stepped and self.binding.stopping

    def compute(self, t: float, state: Measurement, reference: Reference) -> np.ndarray:
        """Joint torques (N m, joint side) for the measured `state` and the plan's `reference`.
        In a protective stop the plan's picks and places are not taken up: the cell's program
        has halted with the arm, and the stop holds the payload it had."""
        b = self.binding
        if reference.payload is not self._payload and not self._payload_held():
            # the plan picks or places something: a known payload is the model from here; an
            # estimated one restarts from what the plan says (and the collision rule's wrist
            # baseline with it), not blaming the change on a collision
            changed = self._payload is not None and not np.array_equal(reference.payload, self._payload)
            if changed or (self._payload is None and self.settings.known_payload):
                b.set_payload(reference.payload)
            self._payload = reference.payload
        self._stepped = True
        b.load(state, reference)
        b.step(t, state.t)
        self._info = None
        return b.tau.copy()

    def _payload_held(self) -> bool:
        """The plan's payload is not taken up: in the stop (the cell's program has halted), or a
        payload set by ``set_payload`` replaces the plan's."""
        return self.stopped or (self.settings.known_payload and self._payload_override is not None)

    def c_step(self):
        """The C step's binding (control/hybrid/controller_binding.ControllerBinding), for a loop
        that calls it without Python between the steps (control/simulation/loop_c) while the
        reference's payload stays that of the last :meth:`compute`; call
        :meth:`stepped_in_c` after."""
        return self.binding

    def stepped_in_c(self) -> None:
        """Steps were taken through :meth:`c_step`: what the last one did is the C step's."""
        self._stepped = True
        self._info = None

    @property
    def last_info(self) -> dict:
        """What the last step did (read from the C step's fp_step_info when asked)."""
        if self._info is None:
            self._info = self.binding.info() if self._stepped else {}
        return self._info

    def info_recorder(self, steps: int):
        """What a simulation logs of `steps` steps: ``record(k)`` after step k keeps its
        ``last_info``, ``columns(rows)`` gives them as arrays by key (the loop's log)."""
        return self.binding.info_recorder(steps)

    @property
    def payload_estimate(self) -> np.ndarray:
        """The payload the last step compensated the wrench with (10, tool frame)."""
        return self.binding.info_record["payload"][0].copy()

    def qp_solution(self) -> tuple[np.ndarray, np.ndarray]:
        """(qdd, tau) of the last step's QP solution (NaN when it was refused)."""
        n = self.robot.nq
        return self._qp["x"][:n].copy(), self._qp["x"][n:].copy()

    def qp_snapshot(self) -> QpSnapshot:
        """The last step's QP data (copies), in OSQP's form."""
        q = self._qp
        return QpSnapshot(q["P_x"].copy(), q["q"].copy(), q["A_x"].copy(), q["l"].copy(), q["u"].copy())


def _qp_data(robot: Robot, settings: HybridSettings, limits: Sequence[Limit]) -> QpData:
    """The QP (tasks, dynamics, limits) as one CasADi function of its parameters."""
    n = robot.nq
    g, w = settings.gains, settings.gains.weights
    tasks = (
        TangentialMotionTask(g.translation, w.tangential),
        NormalForceTask(g.force, w.normal, approach_gains=g.translation, integral_gain=g.force_integral),
        OrientationTask(g.orientation, w.orientation),
        PostureTask(n, g.posture, w.posture),
    )
    state = [Parameter("q", n), Parameter("qd", n), Parameter("wrench", 6), Parameter("disturbance", n),
             Parameter("contact_force_offset", 3)]  # fmt: skip
    q, qd, wrench, disturbance, force_offset = (p.symbol for p in state)
    terms = model_terms(robot, q, qd, wrench)
    constraints = [RigidBodyDynamics(n).compute_qp_equality(terms, disturbance, force_offset)]
    constraints += [limit.compute_qp_inequalities(terms) for limit in limits]
    # Hessian diagonal of the tau block: torque_regularization * sum (tau_i / tau_max_i)^2.
    torque_max = np.asarray(robot.limits.torque_max, dtype=float)
    regularization = constant("torque_regularization", settings.qp.torque_regularization / torque_max**2)
    problem = assemble_qp(tasks, constraints, terms, regularization.symbol)
    parameters = state + [p for task in tasks for p in task.parameters]
    parameters += [p for limit in limits for p in limit.parameters] + [regularization]
    return QpData(problem, parameters)


def _equality_rows(robot: Robot, data: QpData) -> np.ndarray:
    """The QP rows with l == u at the neutral pose (the dynamics: structural)."""
    n = robot.nq
    values = {"q": np.asarray(robot.neutral, dtype=float), "qd": np.zeros(n), "wrench": np.zeros(6),
              "disturbance": np.zeros(n), "stiffness": np.ones(1), "normal": np.array([0.0, 0.0, 1.0])}  # fmt: skip
    for p in data.parameters:
        if not p.constant and p.name not in values:
            values[p.name] = np.eye(3) if p.shape == (3, 3) else np.zeros(p.shape[0])
    snapshot = data.evaluate(values)
    return np.asarray(snapshot.l == snapshot.u)


def c_settings(controller: HybridController):
    """The controller's settings as the C step's fp_settings (what fp_controller_init takes)."""
    s = controller.settings
    a, e, f, o = s.approach, s.estimator, s.fallback, s.observer
    struct = controller.binding.settings_type()
    covariance = prior_covariance(e)
    velocity, acceleration, jerk = stop_limits(controller.robot, f)
    values = dict(
        known_payload=int(bool(s.known_payload)), observer_enabled=int(bool(o.enabled)),
        predict_warm_start=int(bool(s.qp.predict_warm_start)), failures_before_stop=int(f.failures_before_stop),
        stiffness_scale=s.stiffness_scale, acceleration_filter_time=s.acceleration_filter_time,
        torque_limit_slack=TORQUE_LIMIT_SLACK, max_iter_residual=MAX_ITER_RESIDUAL_FACTOR * s.qp.eps_abs,
        detect_force=a.detect_force, lost_force=a.lost_force, approach_speed=a.approach_speed, approach_impact_force=a.approach_impact_force,
        max_depth=a.max_depth, max_search_time=a.max_search_time, wrench_filter_time=a.wrench_filter_time, handover_time=a.handover_time, release_time=a.release_time,
        early_contact_distance=a.early_contact_distance, early_contact_time=a.early_contact_time,
        integral_limit=a.integral_limit, estimator_forgetting_time=e.forgetting_time,
        estimator_filter_time=e.filter_time, estimator_force_noise=e.force_noise,
        estimator_outlier_force=e.outlier_force, estimator_warmup_time=e.warmup_time,
        estimator_update_period=e.update_period, estimator_trace_limit=float(np.trace(covariance)),
        estimator_prior=np.zeros(10), estimator_prior_covariance=covariance.T.reshape(-1),
        estimator_row_weight=row_weight(e), observer_filter_time=o.filter_time,
        observer_bound=o.limit_fraction * controller.torque_max, hold_damping=f.hold_damping,
        friction_coulomb=np.asarray(controller.robot.friction_coulomb, dtype=float),
        friction_presliding=float(o.friction_presliding),
        friction_smoothing=FRICTION_SMOOTHING,
        stop_kp=f.stop_gains.kp, stop_kv=f.stop_gains.kv, brake_velocity_max=velocity,
        brake_acceleration_max=acceleration, brake_jerk_max=jerk, torque_max=controller.torque_max,
        force_schedule=int(bool(s.gains.force_schedule)), force_bandwidth_max=float(s.gains.force_bandwidth_max),
        applied_force_integral=float(s.gains.applied_force_integral),
        payload_gain_margin=float(s.gains.payload_gain_margin),
        qp_constants=np.concatenate([p.flat_value() for p in controller.qp_data.constants] or [np.zeros(1)]),
    )  # fmt: skip
    v = s.supervision
    values.update(
        supervision_enabled=int(bool(v.enabled)), ft_frozen_steps=int(v.ft_frozen_steps),
        ft_invalid_steps=int(v.ft_invalid_steps), collision_steps=int(v.collision_steps),
        force_limit_steps=int(v.force_limit_steps),
        force_limit=1e9 if v.force_limit is None else float(v.force_limit),
        collision_torque_floor=v.collision_torque_fraction * controller.torque_max,
        collision_residual_factor=v.collision_residual_factor, collision_filter_time=v.collision_filter_time,
        collision_force=v.collision_force, collision_force_filter_time=v.collision_force_filter_time,
        model_error_fraction=v.model_error_fraction, model_error_time=v.model_error_time,
        payload_mismatch_time=v.payload_mismatch_time, implied_force_filter_time=v.implied_force_filter_time,
        contact_side_force=v.contact_side_force, reference_jump_accel=v.reference_jump_accel,
        force_error_fraction=v.force_error_fraction, force_error_floor=v.force_error_floor,
        force_error_time=v.force_error_time,
        tracking_error_max=v.tracking_error_max, ft_force_range=v.ft_force_range, ft_torque_range=v.ft_torque_range,
        encoder_jump_max=v.encoder_jump_max, retract_distance=v.retract_distance, retract_time=v.retract_time,
        collision_retract_angle=v.collision_retract_angle,
    )  # fmt: skip
    for name, value in values.items():
        if isinstance(value, np.ndarray):
            getattr(struct, name)[:] = value.tolist()
        else:
            setattr(struct, name, value)
    return struct


def make_hybrid(plan, options: dict) -> HybridController:
    """Registry factory for the hybrid controller.

    Options (all optional): any HybridSettings field, nested as dicts (``gains`` =
    {"translation": {"natural_frequency": 20}, "force": {"kp": 1600, "kv": 80}, "weights": {...}},
    ``approach``, ``qp``, ``fallback``, ``estimator``, ``position_horizon``, ...), and

        model_mass_scale: run on a model whose link masses are this factor off (1.2: +20 %);
        stiffness_scale: the surface stiffness k_e the controller assumes, times this;
        known_payload: compensate the wrist reading with the plan's payload (default: estimate).
    """
    from dataclasses import replace

    from forgepath.control.hybrid.gains import replace_from_options
    from forgepath.control.hybrid.model_error import with_scaled_link_masses
    from forgepath.control.registry import pop_model_errors
    from forgepath.control.simulation.reference import upcoming_contacts

    options = dict(options or {})
    model = pop_model_errors(options)
    settings = replace_from_options(HybridSettings(), options)
    settings = replace(settings, stiffness_scale=model.stiffness_scale, known_payload=model.known_payload)
    if settings.supervision.force_limit is None:
        limits = [float(c.max_force) for c in plan.contacts if c is not None]
        if limits:
            settings = replace(settings, supervision=replace(settings.supervision, force_limit=max(limits)))
    check_press_depth(plan, settings.approach)
    robot = with_scaled_link_masses(plan.robot, model.mass_scale)
    return HybridController(robot, settings, upcoming_contact=upcoming_contacts(plan).get)


class PressBeyondMaxDepth(ValueError):
    """A plan presses a surface as deep as the guarded approach's ``max_depth`` or deeper.

    Attributes:
        segment_index: the segment's place in the scenario's segments.
        reason: what is wrong, in words.
    """

    def __init__(self, segment_index: int, reason: str):
        super().__init__(segment_index, reason)  # the constructor's arguments: it pickles intact
        self.segment_index, self.reason = segment_index, reason

    def __str__(self) -> str:
        return f"segment {self.segment_index}: {self.reason}"


def check_press_depth(plan, approach: GuardedApproach) -> None:
    """Refuse a plan whose press goes as deep as ``approach.max_depth`` into its surface (its
    largest force over the surface's stiffness, m): that deep the step reports surface_missing.

    Raises:
        PressBeyondMaxDepth: naming the segment, the surface and both depths.
    """
    from forgepath.planning.task.segment_contact import largest_force

    for timing, contact in zip(plan.segments, plan.contacts):
        if contact is None:
            continue
        force, stiffness = largest_force(contact.force), plan.surfaces[contact.surface].stiffness
        if force / stiffness >= approach.max_depth:
            raise PressBeyondMaxDepth(
                timing.index,
                f"presses {force:g} N on surface '{contact.surface}' ({stiffness:g} N/m): "
                f"{1e3 * force / stiffness:.1f} mm deep, not within the guarded approach's max_depth "
                f"({1e3 * approach.max_depth:g} mm), beyond which the hybrid controller reports surface_missing: "
                f"press less, or give the approach a larger max_depth (the hybrid controller's option "
                f"approach={{'max_depth': ...}}, m)",
            )


def _register() -> None:
    from forgepath.control.registry import register

    register("hybrid")(make_hybrid)


_register()
