"""`load`: built-in robots by name, parameter files, and any URDF or MJCF arm."""

from __future__ import annotations

import logging
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from .description import RobotSpec, load_spec
from .errors import RobotError
from .limits import JointLimits
from .mjcf import build_mjcf, complete_imported_mjcf, tool_site_location
from .payload import Payload
from .robot import Robot
from .urdf import TOOL_FRAME, build_urdf

DATA_DIR = Path(__file__).parent / "data"
logger = logging.getLogger(__name__)


def builtin_names() -> list[str]:
    """Names of the robots shipped with forgepath."""
    return sorted(p.stem for p in DATA_DIR.glob("*.yaml"))


def package_roots() -> list[Path]:
    """Folders holding ROS-style packages: those of ``$ROS_PACKAGE_PATH``, then the
    ``cmeel.prefix/share`` folders of the Python path (where the example-robot-data wheel puts
    its robots)."""
    roots = [Path(p) for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    roots += [Path(p) / "cmeel.prefix" / "share" for p in sys.path if p]
    return [r for r in roots if r.is_dir()]


def resolve_package_uri(text: str) -> Path | None:
    """The file of a ``package://PKG/path`` URI (also once a path joined it to a folder, which
    turns ``//`` into ``/``), looked up in :func:`package_roots`; None if `text` is no such URI
    or no root holds it."""
    match = re.search(r"package:/+(.+)$", text.replace("\\", "/"))
    if match is None:
        return None
    rest = match.group(1)
    return next((root / rest for root in package_roots() if (root / rest).is_file()), None)


def load(source: str | Path, payload: Payload | None = None, tool_frame: str | None = None) -> Robot:
    """Load a robot.

    Args:
        source: a built-in name (see :func:`builtin_names`), a forgepath parameter file
            (``.yaml``), a URDF (``.urdf``) or an MJCF (``.xml``, ``.mjcf``) file; a file may be
            a ``package://PKG/path`` URI (:func:`resolve_package_uri`), e.g.
            ``package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf``.
        payload: payload carried at the tool frame by default (none if omitted).
        tool_frame: for URDF/MJCF files, the frame used as tool; default is the last frame
            of the kinematic chain.

    Raises:
        RobotError: naming the file and the reason when it cannot be used.
    """
    text = str(source)
    if text in builtin_names():
        robot = from_spec(load_spec(DATA_DIR / f"{text}.yaml"), DATA_DIR / f"{text}.yaml")
    else:
        path = resolve_package_uri(text) or Path(source)
        if not path.exists():
            known = ", ".join(builtin_names())
            raise RobotError(f"{path}: no such robot file (built-in robots: {known})")
        suffix = path.suffix.lower()
        if suffix in (".yaml", ".yml"):
            robot = from_spec(load_spec(path), path)
        elif suffix == ".urdf":
            robot = from_urdf(path, tool_frame)
        elif suffix in (".xml", ".mjcf"):
            robot = from_mjcf(path, tool_frame)
        else:
            raise RobotError(f"{path}: unknown robot file type '{suffix}' (expected .urdf, .xml/.mjcf or .yaml)")
    return robot if payload is None else robot.with_payload(payload)


def from_spec(spec: RobotSpec, path: Path | None = None) -> Robot:
    """Build a Robot from a parameter file: URDF for Pinocchio, MJCF for MuJoCo."""
    urdf = build_urdf(spec)
    model = pin.buildModelFromXML(urdf)
    drives = spec.drive_list()
    model.armature = np.array([d.armature for d in drives])
    # Pinocchio keeps these for reference; forgepath's friction model is Dynamics.friction.
    model.friction = np.array(spec.friction.coulomb_Nm, dtype=float)
    model.damping = np.array(spec.friction.viscous_Nms_per_rad, dtype=float)
    model.gravity = pin.Motion(np.array(spec.gravity), np.zeros(3))
    return Robot(
        name=spec.name,
        model=model,
        tool_frame=TOOL_FRAME,
        limits=spec.limits(),
        mjcf=build_mjcf(spec),
        drives=tuple(drives),
        friction_coulomb=np.array(spec.friction.coulomb_Nm, dtype=float),
        friction_viscous=np.array(spec.friction.viscous_Nms_per_rad, dtype=float),
        source=path,
        urdf=urdf,
        link_shapes=spec.link_shapes(),
    )


def _parse_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise RobotError(f"{path}: malformed XML ({exc})") from None
    except OSError as exc:
        raise RobotError(f"{path}: cannot read ({exc.strerror})") from None


def _check_movable(path: Path, model: pin.Model) -> None:
    if model.nv == 0:
        raise RobotError(f"{path}: the robot has no movable joint")


def _default_tool_frame(model: pin.Model) -> str:
    """The last body or operational frame attached to the last joint."""
    last_joint = model.njoints - 1
    for frame in reversed(model.frames):
        if frame.parentJoint == last_joint and frame.type in (pin.FrameType.BODY, pin.FrameType.OP_FRAME):
            return frame.name
    return model.names[last_joint]


def _resolve_tool_frame(path: Path, model: pin.Model, tool_frame: str | None) -> str:
    name = tool_frame or _default_tool_frame(model)
    if not model.existFrame(name):
        raise RobotError(f"{path}: no frame named '{name}' for the tool")
    return name


def _limits_from_model(model: pin.Model) -> JointLimits:
    """Limits as written in the file; what a URDF or MJCF does not say is unbounded."""
    inf = np.full(model.nv, np.inf)

    def finite_or_inf(values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=float).copy()
        values[(values <= 0) | (values >= 1e10)] = np.inf  # parsers use 0 or a huge number for "none"
        return values

    torque = finite_or_inf(model.effortLimit)
    return JointLimits(
        position_min=np.asarray(model.lowerPositionLimit, dtype=float),
        position_max=np.asarray(model.upperPositionLimit, dtype=float),
        velocity_max=finite_or_inf(model.velocityLimit),
        acceleration_max=inf,  # neither URDF nor MJCF has joint acceleration limits
        torque_rated=torque,
        torque_max=torque,
    )


MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")


def _resolve_mesh(filename: str, path: Path) -> Path | None:
    """The file a URDF mesh `filename` names (``package://pkg/rel``, ``file://``, relative to the
    URDF's folder, or absolute), or None if it is not found."""
    from .collision import package_dirs

    if filename.startswith("file://"):
        candidates = [Path(filename[len("file://") :])]
    elif filename.startswith("package://"):
        rest = filename[len("package://") :]
        without_package = rest.split("/", 1)[1] if "/" in rest else rest
        candidates = [Path(d) / r for d in package_dirs(path) for r in (rest, without_package)]
    else:
        candidates = [path.parent / filename]
    return next((c.resolve() for c in candidates if c.is_file()), None)


def _urdf_for_mujoco(root: ET.Element, path: Path) -> tuple[str, list[str]]:
    """The URDF for MuJoCo's importer: visuals removed, collision meshes as absolute files.

    MuJoCo reads STL, OBJ and MSH meshes, not DAE: a ``<collision>`` with another mesh format
    (or a mesh file that cannot be found) is left out of the simulated cell, and a note says so
    (the planner's collision model, robots.collision, still has it). Returns the text and the notes.
    """
    root = ET.fromstring(ET.tostring(root))
    notes = []
    for link in root.iter("link"):
        for child in link.findall("visual"):
            link.remove(child)
        for child in link.findall("collision"):
            mesh = child.find("geometry/mesh")
            if mesh is None:
                continue
            filename = mesh.get("filename", "")
            resolved = _resolve_mesh(filename, path)
            if resolved is None or resolved.suffix.lower() not in MUJOCO_MESH_SUFFIXES:
                why = "not found" if resolved is None else f"MuJoCo cannot read {resolved.suffix} meshes"
                notes.append(f"{path.name}: collision mesh '{filename}' of link '{link.get('name')}' left out "
                             f"of the MuJoCo cell ({why}; STL or OBJ needed)")  # fmt: skip
                link.remove(child)
            else:
                mesh.set("filename", str(resolved))
    extension = ET.SubElement(root, "mujoco")
    # fusestatic=false keeps fixed links as bodies so the tool site can sit on its own link;
    # strippath=false keeps the absolute mesh paths.
    ET.SubElement(extension, "compiler", discardvisual="false", fusestatic="false", balanceinertia="false",
                  strippath="false")  # fmt: skip
    return ET.tostring(root, encoding="unicode"), notes


def _full_precision_mjcf(mjcf: str, mj) -> str:
    """Rewrite the numbers that mj_saveLastXML rounds to 6 digits from the compiled model.

    MuJoCo's XML writer prints %g; a 1e-6 relative rounding of inertias and joint ranges
    would make the MJCF a slightly different robot from the URDF it was imported from.
    """
    import mujoco

    def numbers(values) -> str:
        return " ".join(repr(float(v)) for v in np.asarray(values).reshape(-1))

    root = ET.fromstring(mjcf)
    for element in root.iter("body"):
        b = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, element.get("name"))
        element.set("pos", numbers(mj.body_pos[b]))
        element.set("quat", numbers(mj.body_quat[b]))
        inertial = element.find("inertial")
        if inertial is not None:
            inertial.attrib.clear()
            inertial.set("pos", numbers(mj.body_ipos[b]))
            inertial.set("quat", numbers(mj.body_iquat[b]))
            inertial.set("mass", numbers([mj.body_mass[b]]))
            inertial.set("diaginertia", numbers(mj.body_inertia[b]))
        for joint in element.findall("joint"):
            j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, joint.get("name"))
            joint.set("axis", numbers(mj.jnt_axis[j]))
            if mj.jnt_limited[j]:
                joint.set("range", numbers(mj.jnt_range[j]))
    return ET.tostring(root, encoding="unicode")


def _add_tool_site(mjcf: str, body: str, placement: pin.SE3) -> str:
    root = ET.fromstring(mjcf)
    for element in root.iter("body"):
        if element.get("name") == body:
            q = pin.Quaternion(placement.rotation)
            ET.SubElement(
                element,
                "site",
                name=TOOL_FRAME,
                pos=" ".join(repr(float(x)) for x in placement.translation),
                quat=f"{q.w!r} {q.x!r} {q.y!r} {q.z!r}",
                size="0.01",
            )
            return ET.tostring(root, encoding="unicode")
    raise RobotError(f"MuJoCo model has no body '{body}' for the tool site")


def _with_drives(mjcf: str, model: pin.Model) -> str:
    """The imported MJCF with torque motors, joint limits, damping and friction of the description
    and the arm's geoms as collision geoms (``robots.mjcf.complete_imported_mjcf``)."""
    limits = _limits_from_model(model)
    names = [model.names[j] for j in range(1, model.njoints)]
    return complete_imported_mjcf(mjcf, names, limits.torque_max, damping=np.asarray(model.damping),
                                  frictionloss=np.asarray(model.friction), armature=np.asarray(model.armature))  # fmt: skip


def from_urdf(path: Path, tool_frame: str | None = None) -> Robot:
    """A Robot from a URDF: Pinocchio parses it; MuJoCo's own URDF importer makes the MJCF."""
    import mujoco

    root = _parse_xml(path)
    if root.tag != "robot":
        raise RobotError(f"{path}: not a URDF (root element is <{root.tag}>, expected <robot>)")
    try:
        model = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"{path}: Pinocchio cannot read it as URDF ({exc})") from None
    _check_movable(path, model)
    tool = _resolve_tool_frame(path, model, tool_frame)
    urdf_for_mujoco, notes = _urdf_for_mujoco(root, path)
    for note in notes:
        logger.warning(note)
    try:
        mj = mujoco.MjModel.from_xml_string(urdf_for_mujoco)
    except ValueError as exc:
        raise RobotError(f"{path}: MuJoCo cannot import it ({exc})") from None
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "robot.xml"
        mujoco.mj_saveLastXML(str(out), mj)
        mjcf = _full_precision_mjcf(out.read_text(), mj)
    body, placement = tool_site_location(model, tool)
    mjcf = _with_drives(mjcf, model)
    return Robot(
        name=root.get("name") or path.stem,
        model=model,
        tool_frame=tool,
        limits=_limits_from_model(model),
        mjcf=_add_tool_site(mjcf, body, placement),
        friction_coulomb=np.asarray(model.friction, dtype=float).copy(),
        friction_viscous=np.asarray(model.damping, dtype=float).copy(),
        source=path,
        urdf=path.read_text(),
    )


def _mjcf_with_absolute_assets(mjcf: str, path: Path) -> str:
    """The MJCF text with its mesh and texture folders absolute, so it compiles from a string."""
    root = ET.fromstring(mjcf)
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.Element("compiler")
        root.insert(0, compiler)
    base = path.resolve().parent
    assets = Path(compiler.get("assetdir", ""))
    for key in ("meshdir", "texturedir"):
        compiler.set(key, str(base / Path(compiler.get(key, assets))))
    compiler.attrib.pop("assetdir", None)
    return ET.tostring(root, encoding="unicode")


def from_mjcf(path: Path, tool_frame: str | None = None) -> Robot:
    """A Robot from an MJCF: Pinocchio's MJCF parser for the model, the file itself for MuJoCo."""
    import mujoco

    root = _parse_xml(path)
    if root.tag != "mujoco":
        raise RobotError(f"{path}: not an MJCF (root element is <{root.tag}>, expected <mujoco>)")
    try:
        compiled = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise RobotError(f"{path}: MuJoCo cannot load it ({exc})") from None
    try:
        model = pin.buildModelFromMJCF(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotError(f"{path}: Pinocchio cannot read it as MJCF ({exc})") from None
    _check_movable(path, model)
    tool = _resolve_tool_frame(path, model, tool_frame)
    body, placement = tool_site_location(model, tool)
    mjcf = _mjcf_with_absolute_assets(path.read_text(), path)
    if not re.search(rf'<site[^>]*name="{TOOL_FRAME}"', mjcf):
        mjcf = _add_tool_site(mjcf, body, placement)

    def colliding(body_name: str | None, k: int) -> bool:
        b = mujoco.mj_name2id(compiled, mujoco.mjtObj.mjOBJ_BODY, body_name or "")
        if b < 0 or k >= compiled.body_geomnum[b]:
            return False
        g = compiled.body_geomadr[b] + k
        return bool(compiled.geom_contype[g] or compiled.geom_conaffinity[g])

    limits = _limits_from_model(model)
    names = [model.names[j] for j in range(1, model.njoints)]
    # The file's own joint damping, friction and armature stay (they are its description).
    mjcf = complete_imported_mjcf(mjcf, names, limits.torque_max, colliding=colliding)
    return Robot(
        name=root.get("model") or path.stem,
        model=model,
        tool_frame=tool,
        limits=_limits_from_model(model),
        mjcf=mjcf,
        friction_coulomb=np.asarray(model.friction, dtype=float).copy(),
        friction_viscous=np.asarray(model.damping, dtype=float).copy(),
        source=path,
    )
