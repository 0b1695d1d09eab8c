"""The simulated cell: a compiled MuJoCo model of the scene and its state.

``build_cell(robot, plan.surfaces)`` compiles the scene of :mod:`.scene` and returns a
:class:`Cell`, which reads the robot's sensors (encoders, wrist F/T), applies joint torques
through the motors, carries a payload that can change while running, and reports the true
contact between tool and surfaces (what a real cell cannot measure, for logging and metrics).

Frames: world z up. Wrenches are [force (N), torque (N m)].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from forgepath.control.cell.scene import (
    FT_FORCE_SENSOR,
    FT_SITE,
    FT_TORQUE_SENSOR,
    OBSTACLE_AFFINITY,
    OBSTACLE_PREFIX,
    PAYLOAD_BODY,
    PAYLOAD_SHAPE_PREFIX,
    SOLID_PREFIX,
    SURFACE_PREFIX,
    TIP_GEOM,
    TOOL_SHAPE_BIT,
    TOOL_SITE,
    CellOptions,
    contact_timeconst,
    joint_friction_timeconst,
    scene_spec,
)
from forgepath.planning.task.surface_patch import SurfacePatch
from forgepath.robots import Robot
from forgepath.robots.mjcf import ROBOT_COLLISION_BIT
from forgepath.robots.payload import PAYLOAD_SIZE

# Roles of geoms for the unplanned-contact check.
_OTHER, _ARM, _TIP, _CARRIED = 0, 1, 2, 3


def intended_contacts(task) -> dict[int, frozenset[str]]:
    """Per segment index of a ``CellTask``: the surfaces the tool tip may touch then, those the
    segment presses on and those of the segments just before and after it (the approach to a
    contact, the departure from it)."""
    segments, contacts = list(task.segments), list(task.contacts)
    out = {}
    for i, timing in enumerate(segments):
        near = [contacts[j] for j in (i - 1, i, i + 1) if 0 <= j < len(contacts)]
        out[int(timing.index)] = frozenset(c.surface for c in near if c is not None)
    return out


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    sensor = model.sensor(name)
    start = int(sensor.adr[0])
    return slice(start, start + int(sensor.dim[0]))


class Cell:
    """A compiled cell and its simulation state (``model``, ``data``).

    Use :func:`build_cell` to make one. The robot's joints are those of ``robot.joint_names``;
    the surfaces' slide joints come after them in ``qpos``.

    Attributes:
        robot: the robot simulated (its tool frame is the ``tool`` site).
        surfaces: the surfaces in the scene (``SurfacePatch``), by name.
        options: the modelling choices.
        xml: MJCF text of the scene.
        model, data: MuJoCo's ``MjModel`` and ``MjData``.
        gear: joint torque per motor torque of each actuator (N eta), (n,).
        ctrl_range: motor torque range of each actuator (Table 1 max torque), N m, (n, 2).
    """

    def __init__(
        self,
        robot: Robot,
        surfaces: Mapping[str, SurfacePatch],
        options: CellOptions,
        spec: mujoco.MjSpec,
        obstacles: Sequence = (),
        task=None,
    ):
        self.robot = robot
        self.task = task
        self.obstacles = {o.name: o for o in obstacles}
        self.surfaces = dict(surfaces)
        self.options = options
        self.model = spec.compile()
        self.xml = spec.to_xml()
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)  # for mj_setConst, which clobbers its data
        m = self.model
        joints = [m.joint(name) for name in robot.joint_names]
        self.qpos_adr = np.array([int(j.qposadr[0]) for j in joints])
        self.dof_adr = np.array([int(j.dofadr[0]) for j in joints])
        actuators = [m.actuator(f"{name}_motor") for name in robot.joint_names]
        self.actuator_ids = np.array([a.id for a in actuators])
        self.gear = np.array([float(a.gear[0]) for a in actuators])
        self.ctrl_range = np.array([a.ctrlrange for a in actuators], dtype=float)
        # a motor without ctrlrange (an imported arm without effort limits) is unbounded
        self.ctrl_range[~m.actuator_ctrllimited[[a.id for a in actuators]].astype(bool)] = [-np.inf, np.inf]
        # what command_torque uses every control step, precomputed: the ctrl entries as a slice
        # when the motors are numbered in joint order (as generated), the range as two arrays
        ids = self.actuator_ids
        contiguous = len(ids) > 0 and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids)))
        self._ctrl_entries = slice(int(ids[0]), int(ids[0]) + len(ids)) if contiguous else ids
        self._ctrl_low, self._ctrl_high = self.ctrl_range[:, 0].copy(), self.ctrl_range[:, 1].copy()
        self._q_index = np.array([_sensor_slice(m, f"{name}_pos").start for name in robot.joint_names])
        self._qd_index = np.array([_sensor_slice(m, f"{name}_vel").start for name in robot.joint_names])
        self._force = _sensor_slice(m, FT_FORCE_SENSOR)
        self._torque = _sensor_slice(m, FT_TORQUE_SENSOR)
        self.tool_site_id = m.site(TOOL_SITE).id
        self.ft_site_id = m.site(FT_SITE).id
        self.payload_body_id = m.body(PAYLOAD_BODY).id
        self.tip_geom_id = m.geom(TIP_GEOM).id
        self._surface_of_geom = {m.geom(f"{SURFACE_PREFIX}{name}_geom").id: name for name in self.surfaces}
        # The compiler marks a body whose inertial frame coincides with (or is parallel to) the
        # body frame, and kinematics then skips body_ipos / body_iquat for it. The payload's
        # inertial frame changes at run time, so it must always be computed.
        m.body_sameframe[self.payload_body_id] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
        self._payload = np.zeros(PAYLOAD_SIZE)
        self._contact_force = np.zeros(6)
        self._nominal = {name: self._surface_nominal(name) for name in self.surfaces}
        self._obstacle_geoms = {m.geom(f"{OBSTACLE_PREFIX}{name}_geom").id: name for name in self.obstacles}
        self._obstacle_rgba = {g: m.geom_rgba[g].copy() for g in self._obstacle_geoms}
        # the geoms given the tip contact's parameters (scene._contact_parameters)
        prefixes = (SURFACE_PREFIX, OBSTACLE_PREFIX, SOLID_PREFIX)
        self._contact_geoms = np.array([g for g in range(m.ngeom) if m.geom(g).name == TIP_GEOM
                                        or m.geom(g).name.startswith(prefixes)], dtype=int)  # fmt: skip
        self._init_contact_roles(task)
        self.set_physics_step(float(m.opt.timestep))  # the joints' friction follows the step too

    def set_physics_step(self, dt: float) -> None:
        """MuJoCo's time step (s), and the time constants of the contacts and of the joints'
        friction with it when the options leave them to the step (``CellOptions``'s
        ``contact_timeconst`` and ``joint_friction_timeconst`` None)."""
        self.model.opt.timestep = dt
        self.model.geom_solref[self._contact_geoms, 0] = contact_timeconst(self.options, dt)
        self.model.dof_solref[self.dof_adr, 0] = joint_friction_timeconst(self.options, dt)

    @property
    def nq(self) -> int:
        return len(self.qpos_adr)

    @property
    def time(self) -> float:
        return float(self.data.time)

    # --- state ---------------------------------------------------------------------------

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Robot at joint positions `q` (rad) and velocities `qd` (rad/s, default 0), surfaces
        at rest, time 0; then the derived quantities (sensors included) for it.

        The motors start holding the arm against gravity and velocity-dependent forces
        (MuJoCo's qfrc_bias, within the motors' range), as if the arm had been held there
        before t = 0; with the motors off, the first F/T sample would read a falling arm.
        """
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.qpos_adr] = q
        if qd is not None:
            self.data.qvel[self.dof_adr] = qd
        mujoco.mj_forward(self.model, self.data)
        self.command_torque(self.data.qfrc_bias[self.dof_adr])
        mujoco.mj_forward(self.model, self.data)

    def set_payload(self, parameters: np.ndarray) -> None:
        """Carry the payload of Pinocchio dynamic parameters [m, m c, I_origin] (tool frame).

        Zero mass detaches it. MuJoCo reads body_mass, body_ipos, body_iquat and body_inertia
        at every step (the payload body is exempt from the compiler's same-frame shortcut), so
        the rigid-body dynamics follow at once. The compiler's derived constants do not:
        subtree masses, and the inverse weights at qpos0 (dof_invweight0, ...) that set the
        regularisation of joint friction, limits and contacts. Without them a run drifts
        (2e-4 rad in 4 s on the deburring plan) from one with the payload compiled in; so
        mj_setConst recomputes them (about 6 us), on a scratch MjData since it overwrites the
        state of the one it is given. Then a run-time payload is the compiled one exactly.
        """
        parameters = np.asarray(parameters, dtype=float).reshape(PAYLOAD_SIZE)
        if np.array_equal(parameters, self._payload):
            return
        m, b = self.model, self.payload_body_id
        mass = float(parameters[0])
        if mass <= 0.0:
            com, principal, quat = np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        else:
            com = parameters[1:4] / mass
            com_inertia = _rotational_inertia_about_com(parameters)
            principal, axes = np.linalg.eigh(com_inertia)
            if np.linalg.det(axes) < 0:  # a rotation, not a reflection
                axes[:, 0] *= -1.0
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, axes.reshape(-1))
        m.body_mass[b] = mass
        m.body_ipos[b] = com
        m.body_iquat[b] = quat
        m.body_inertia[b] = np.maximum(principal, 0.0)
        mujoco.mj_setConst(m, self._scratch)
        self._payload = parameters.copy()

    @property
    def payload(self) -> np.ndarray:
        """The payload carried now, 10 dynamic parameters (tool frame)."""
        return self._payload.copy()

    def forward(self) -> None:
        """Recompute everything derived from the state and controls (``mj_forward``): sensors,
        contacts, site poses."""
        mujoco.mj_forward(self.model, self.data)

    def step(self) -> None:
        """Advance the physics by one time step (``mj_step``)."""
        mujoco.mj_step(self.model, self.data)

    # --- actuation -----------------------------------------------------------------------

    def command_torque(self, tau: np.ndarray) -> np.ndarray:
        """Command joint torques `tau` (N m, joint side) to the motors: ctrl = tau / gear.

        MuJoCo clips ctrl to ctrlrange (Table 1 max motor torque), so the joint torque applied
        saturates at gear * max motor torque. Returns which joints saturate, (n,) bool.

        Raises:
            ValueError: for a non-finite torque, which MuJoCo would spread through the whole
                state (the simulation loop replaces such commands before they get here).
        """
        ctrl = np.asarray(tau, dtype=float) / self.gear
        if not math.isfinite(ctrl.sum()):  # a NaN or inf anywhere makes the sum non-finite
            raise ValueError(f"non-finite joint torque command {tau}")
        self.data.ctrl[self._ctrl_entries] = ctrl
        return (ctrl < self._ctrl_low) | (ctrl > self._ctrl_high)

    # --- sensors -------------------------------------------------------------------------

    def encoders(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and velocities (rad/s) from the jointpos/jointvel sensors."""
        s = self.data.sensordata
        return s[self._q_index], s[self._qd_index]

    def wrist_wrench(self) -> np.ndarray:
        """Wrist F/T sensor: [force (N), torque (N m)] the tool side exerts on the arm side,
        in the ``ft_sensor`` site frame (flange), torque about the site.

        MuJoCo's force/torque sensors report what the parent body exerts on the child (the
        arm holding the tool up reads +m g); the sign is flipped to the convention of
        ``Measurement.wrench``.
        """
        s = self.data.sensordata
        if self._force.stop == self._torque.start:  # one slice (as the scene declares them)
            return -s[self._force.start : self._torque.stop]
        return -np.concatenate([s[self._force], s[self._torque]])

    def tool_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Simulated TCP (the ``tool`` site): position (m) and 3x3 rotation, world frame."""
        site = self.tool_site_id
        return self.data.site_xpos[site].copy(), self.data.site_xmat[site].reshape(3, 3).copy()

    def sensor_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The F/T sensor frame (``ft_sensor`` site): position (m) and 3x3 rotation, world."""
        site = self.ft_site_id
        return self.data.site_xpos[site].copy(), self.data.site_xmat[site].reshape(3, 3).copy()

    # --- unplanned contacts --------------------------------------------------------------

    def _init_contact_roles(self, task) -> None:
        m = self.model
        role = [_OTHER] * m.ngeom
        for g in range(m.ngeom):
            if g == self.tip_geom_id:
                role[g] = _TIP
            elif m.geom_contype[g] & ROBOT_COLLISION_BIT:
                role[g] = _ARM
            elif m.geom_contype[g] & TOOL_SHAPE_BIT or m.geom(g).name.startswith(PAYLOAD_SHAPE_PREFIX):
                role[g] = _CARRIED
        self._role = role
        self._surface_geom_ids = {name: g for g, name in self._surface_of_geom.items()}
        self._intended = {} if task is None else {
            index: frozenset(self._surface_geom_ids[s] for s in names if s in self._surface_geom_ids)
            for index, names in intended_contacts(task).items()
        }  # fmt: skip
        # payload name -> its solids' geoms, and what each segment carries
        self._payload_geoms: dict[str, list[int]] = {}
        for g in range(m.ngeom):
            name = m.geom(g).name
            if name.startswith(PAYLOAD_SHAPE_PREFIX):
                owner = name[len(PAYLOAD_SHAPE_PREFIX) :].rsplit("_", 1)[0]
                self._payload_geoms.setdefault(owner, []).append(g)
        self._carried_of_segment = {} if task is None else {
            int(t.index): c for t, c in zip(task.segments, task.carried)
        }  # fmt: skip
        self._segment: int | None = None
        self._carried: str | None = None

    def set_segment(self, segment: int) -> None:
        """The plan is in segment `segment` (its index): the payload it carries has colliding
        solids (the others none); the tip's intended contacts are that segment's."""
        if segment == self._segment:
            return
        self._segment = segment
        carried = self._carried_of_segment.get(int(segment))
        if carried != self._carried:
            for name, geoms in self._payload_geoms.items():
                for g in geoms:
                    self.model.geom_contype[g] = TOOL_SHAPE_BIT if name == carried else 0
            self._carried = carried

    def contact_tables(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What the simulation loop (control/simulation/loop_c/fp_loop.c) needs of each geom to
        tell the tool's contacts from unplanned ones: the index of its surface in ``surfaces``
        (-1: none), int32; nonzero for what moves with the arm (its collision geoms, the tip,
        the tool's and the carried payload's solids), int32; whether the tip may touch it in
        the segment of the last :meth:`set_segment` (:func:`intended_contacts`), uint8."""
        ngeom = self.model.ngeom
        names = list(self.surfaces)
        surface = np.full(ngeom, -1, dtype=np.int32)
        for g, name in self._surface_of_geom.items():
            surface[g] = names.index(name)
        intended = np.zeros(ngeom, dtype=np.uint8)
        if self._segment is not None:
            intended[list(self._intended.get(self._segment, ()))] = 1
        return surface, np.asarray(self._role, dtype=np.int32), intended

    def geom_bodies(self) -> tuple[str, ...]:
        """The body name of each geom (by geom id), for naming contacts."""
        m = self.model
        return tuple(m.body(int(m.geom_bodyid[g])).name for g in range(m.ngeom))

    # --- run-time changes of the scene (fault injection) ---------------------------------

    def _surface_nominal(self, name: str) -> dict:
        m = self.model
        body = m.body(f"{SURFACE_PREFIX}{name}").id
        joint = m.joint(f"{SURFACE_PREFIX}{name}_slide")
        geom = m.geom(f"{SURFACE_PREFIX}{name}_geom").id
        dof = int(joint.dofadr[0])
        return {"body": body, "joint": joint.id, "dof": dof, "geom": geom, "pos": m.body_pos[body].copy(),
                "stiffness": float(m.jnt_stiffness[joint.id]), "mass": float(m.body_mass[body]),
                "inertia": m.body_inertia[body].copy(), "damping": float(m.dof_damping[dof]),
                "contype": int(m.geom_contype[geom]), "conaffinity": int(m.geom_conaffinity[geom]),
                "rgba": m.geom_rgba[geom].copy()}  # fmt: skip

    def set_surface_offset(self, name: str, offset: np.ndarray) -> None:
        """Move surface `name` by `offset` (m, world frame) from where the scenario puts it."""
        nominal = self._nominal[name]
        self.model.body_pos[nominal["body"]] = nominal["pos"] + np.asarray(offset, dtype=float)

    def set_surface_present(self, name: str, present: bool) -> None:
        """Surface `name` collides and is drawn (True, as built) or is gone (False)."""
        nominal, m = self._nominal[name], self.model
        geom = nominal["geom"]
        m.geom_contype[geom] = nominal["contype"] if present else 0
        m.geom_conaffinity[geom] = nominal["conaffinity"] if present else 0
        m.geom_rgba[geom] = nominal["rgba"] if present else [0.0, 0.0, 0.0, 0.0]

    def set_surface_stiffness_factor(self, name: str, factor: float) -> None:
        """Surface `name`'s stiffness k_e times `factor` (1: as built). The plate's mass,
        inertia and damping scale with it, so its natural frequency and damping ratio stay
        those of ``CellOptions``; mj_setConst then updates the constants MuJoCo derives from
        masses (as for the payload)."""
        nominal, m = self._nominal[name], self.model
        factor = float(factor)
        m.jnt_stiffness[nominal["joint"]] = nominal["stiffness"] * factor
        m.body_mass[nominal["body"]] = nominal["mass"] * factor
        m.body_inertia[nominal["body"]] = nominal["inertia"] * factor
        m.dof_damping[nominal["dof"]] = nominal["damping"] * factor
        mujoco.mj_setConst(m, self._scratch)

    def surface_stiffness(self, name: str) -> float:
        """Surface `name`'s stiffness now, N/m."""
        return float(self.model.jnt_stiffness[self._nominal[name]["joint"]])

    def set_obstacle_present(self, name: str, present: bool) -> None:
        """Unplanned obstacle `name` collides and is drawn (True, as built) or not."""
        m = self.model
        for geom, owner in self._obstacle_geoms.items():
            if owner == name:
                m.geom_conaffinity[geom] = OBSTACLE_AFFINITY if present else 0
                m.geom_rgba[geom] = self._obstacle_rgba[geom] if present else [0.0, 0.0, 0.0, 0.0]

    def reset_faults(self) -> None:
        """Every surface and obstacle as built (undoes the set_surface_* / set_obstacle_* calls)."""
        for name, nominal in self._nominal.items():
            m = self.model
            changed = m.jnt_stiffness[nominal["joint"]] != nominal["stiffness"]
            self.set_surface_offset(name, np.zeros(3))
            self.set_surface_present(name, True)
            if changed:
                self.set_surface_stiffness_factor(name, 1.0)
        for name in self.obstacles:
            self.set_obstacle_present(name, True)

    def obstacle_force(self) -> float:
        """Total normal contact force on the unplanned obstacles (from any geom), N."""
        d, total = self.data, 0.0
        if not self._obstacle_geoms:
            return 0.0
        for i in range(d.ncon):
            contact = d.contact[i]
            if int(contact.geom1) in self._obstacle_geoms or int(contact.geom2) in self._obstacle_geoms:
                mujoco.mj_contactForce(self.model, d, i, self._contact_force)
                total += max(float(self._contact_force[0]), 0.0)
        return total

    def obstacle_contacts(self) -> list[tuple[str, str]]:
        """(obstacle, other geom's name) of each contact with an unplanned obstacle now."""
        d, m, out = self.data, self.model, []
        for i in range(d.ncon):
            pair = (int(d.contact[i].geom1), int(d.contact[i].geom2))
            for a, b in (pair, pair[::-1]):
                if a in self._obstacle_geoms:
                    out.append((self._obstacle_geoms[a], m.geom(b).name))
        return out

    def surface_displacement(self, name: str) -> float:
        """How far surface `name` is pushed in along -normal, m (positive when pressed)."""
        joint = self.model.joint(f"{SURFACE_PREFIX}{name}_slide")
        return -float(self.data.qpos[int(joint.qposadr[0])])


def _rotational_inertia_about_com(parameters: np.ndarray) -> np.ndarray:
    """3x3 inertia about the centre of mass from Pinocchio's dynamic parameters."""
    import pinocchio as pin

    return pin.Inertia.FromDynamicParameters(np.asarray(parameters, dtype=float)).inertia.copy()


def build_cell(
    robot: Robot,
    surfaces: Mapping[str, SurfacePatch],
    options: CellOptions = CellOptions(),
    obstacles: Sequence = (),
    task=None,
) -> Cell:
    """Compile the cell of `robot` (tool frame at the TCP, e.g. ``plan.robot``) with
    `surfaces` (``plan.surfaces``: ``SurfacePatch`` by name) and unplanned `obstacles`
    (``forgepath.control.faults.UnplannedObstacle``; other faults need nothing compiled in).
    `task` (``plan.task``, a ``CellTask``): its planned obstacles, tool and payload solids
    become geoms, and its contact segments say which tip contacts are intended
    (the log's ``unplanned_contact_*``). The robot starts at its neutral pose."""
    cell = Cell(robot, surfaces, options, scene_spec(robot, surfaces, options, obstacles, task), obstacles, task)
    cell.reset(robot.neutral)
    return cell
