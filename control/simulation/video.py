"""MP4 videos of a simulated run of the cell, replayed from its log with MuJoCo's offscreen renderer.

    from forgepath.control.simulation.video import render_video
    render_video(cell, "run.mp4", log["t"], log["q"], log["tool_pos"], force, planned_path)

The replay sets the robot's joint positions of the logged control step at each frame time and
calls ``mj_forward``: nothing is simulated again. Each frame shows the cell (robot, tool,
surfaces), a floor and a sky added for the video only, and drawn into the scene:

- the planned tool path (blue line) and the tool's actual trace so far (green tube),
- the contact force on the tool as an arrow at the tool tip (``force_scale`` m per N, 1 mm per N
  by default),
- the payload as a translucent box of the same mass and inertia (its equivalent-inertia box),
- a text overlay: the title, the time, the contact force (and the desired one), and the playback
  speed when it is not real time.

Frames are rendered with ``mujoco.Renderer`` (set ``MUJOCO_GL=egl`` or ``MUJOCO_GL=osmesa``
before Python starts when there is no display) and encoded to H.264 (yuv420p, playable in
browsers) by the ffmpeg that ships in the ``imageio-ffmpeg`` wheel. The file is written under a
temporary name next to the destination and renamed at the end: there is never a half-written
video under the destination's name.

Frames: world z up, positions in m, forces in N, as in the simulation log.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from forgepath.control.cell.cell import PAYLOAD_SIZE, Cell
from forgepath.control.cell.scene import TOOL_SITE

_log = logging.getLogger(__name__)

ProgressCallback = Callable[[int, int], None]
"""``progress(frames_done, frames_total)``, called after each encoded frame."""

DEFAULT_WIDTH = 1280
DEFAULT_HEIGHT = 720
DEFAULT_FPS = 30.0
FORCE_SCALE_M_PER_N = 0.001  # the contact-force arrow: 1 mm per N
MIN_FORCE_ARROW_N = 0.5  # below this no arrow is drawn (noise of a touch)
PATH_TOLERANCE_M = 0.0005  # the drawn paths are polylines within this of every logged point
MAX_PATH_POINTS = 2000  # ... of at most this many points (the tolerance grows for longer paths)
DEFAULT_ELEVATION = -30.0  # deg: looking down on the work
FRAMING_SAMPLES = 40  # logged configurations the camera framing looks at
HUGE_GEOM_M = 3.0  # geoms with a larger bounding radius (unbounded plates) frame by their centre
# Software OpenGL (Mesa llvmpipe, what EGL gives without a GPU) spends most of a frame on
# shadows and multisampling (4x multisampling doubles it; a 2048 shadow map costs 15 % more than
# a 1024 one): see bench/bench_video.py.
SHADOW_SIZE = 1024
OFFSCREEN_SAMPLES = 0

# The paths are lines (a few pixels wide whatever the distance): a capsule costs about 1 ms a
# frame each with software OpenGL, a line about 0.04 ms.
PLANNED_WIDTH_PX = 2.0
TRACE_WIDTH_PX = 4.0
PLANNED_RGBA = (0.25, 0.55, 1.0, 1.0)
TRACE_RGBA = (0.15, 0.9, 0.3, 1.0)
FORCE_RGBA = (0.95, 0.1, 0.55, 1.0)
FORCE_ARROW_RADIUS_M = 0.016
PAYLOAD_RGBA = (0.55, 0.6, 0.7, 0.3)
TOOL_ALPHA = 0.35  # the tool's own geoms are drawn translucent: the force arrow runs along them


class RenderingUnavailableError(RuntimeError):
    """MuJoCo cannot render offscreen here (no OpenGL context: no EGL, OSMesa or display)."""


# -- camera ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraView:
    """A MuJoCo free camera.

    Attributes:
        lookat: point looked at, m, world frame.
        distance: camera distance from `lookat`, m.
        azimuth: deg, about world z; the camera looks along (cos az cos el, sin az cos el, sin el).
        elevation: deg, negative: looking down.
    """

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def camera(self) -> mujoco.MjvCamera:
        """The ``mujoco.MjvCamera`` (type free) of this view."""
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation
        return cam


def _forward_right_up(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    az, el = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    right = np.array([math.sin(az), -math.cos(az), 0.0])
    return forward, right, np.cross(right, forward)


def frame_camera(
    points: np.ndarray,
    radii: np.ndarray | None = None,
    *,
    azimuth: float,
    elevation: float = -20.0,
    fovy: float = 45.0,
    aspect: float = DEFAULT_WIDTH / DEFAULT_HEIGHT,
    margin: float = 1.05,
) -> CameraView:
    """The free camera at `azimuth` / `elevation` (deg) that looks at the centre of `points`
    and is just far enough for all of them to be in the picture.

    Args:
        points: (K, 3) points to frame, m, world frame.
        radii: (K,) radius of a ball around each point that must be in the picture too, m
            (default 0).
        fovy: vertical field of view, deg (``model.vis.global_.fovy``).
        aspect: width / height of the picture.
        margin: distance factor beyond the tightest fit.
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    radii = np.zeros(len(points)) if radii is None else np.asarray(radii, dtype=float).reshape(len(points))
    low, high = (points - radii[:, None]).min(axis=0), (points + radii[:, None]).max(axis=0)
    lookat = (low + high) / 2
    forward, right, up = _forward_right_up(azimuth, elevation)
    rel = points - lookat
    depth, x, y = rel @ forward, np.abs(rel @ right), np.abs(rel @ up)
    tan_y = math.tan(math.radians(fovy) / 2)
    tan_x = tan_y * aspect
    # A point (x, y) at depth d + depth is in the picture when |x| <= (d + depth) tan_x, etc.
    need = np.maximum((x + radii) / tan_x, (y + radii) / tan_y) - depth + radii
    distance = max(float(need.max()) * margin, 0.1)
    return CameraView(tuple(float(c) for c in lookat), distance, float(azimuth), float(elevation))


def _geom_points(model: mujoco.MjModel, data: mujoco.MjData, geoms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points and radii covering the geoms `geoms` in their current poses: a box by its corners,
    a capsule or cylinder by the balls at its ends, anything else by its bounding sphere; a huge
    geom (an unbounded plate) by its centre."""
    points, radii = [], []
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    for g in geoms:
        pos = data.geom_xpos[g]
        rbound = float(model.geom_rbound[g])
        if rbound > HUGE_GEOM_M:
            points.append(pos[None])
            radii.append([0.0])
        elif model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            rot = data.geom_xmat[g].reshape(3, 3)
            points.append(pos + (corners * model.geom_size[g]) @ rot.T)
            radii.append(np.zeros(8))
        elif model.geom_type[g] in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g][1]
            points.append(np.array([pos - axis, pos + axis]))
            radii.append(np.full(2, model.geom_size[g][0]))
        else:
            points.append(pos[None])
            radii.append([rbound])
    return np.concatenate(points), np.concatenate(radii).astype(float)


def _root_body(model: mujoco.MjModel, body: int) -> int:
    """The ancestor of `body` that hangs from the world (the robot's base)."""
    while int(model.body_parentid[body]) != 0:
        body = int(model.body_parentid[body])
    return body


def default_azimuth(base: np.ndarray, work: np.ndarray) -> float:
    """Azimuth (deg) of a camera in front of and to the right of the robot: it looks at the
    work from 60 deg off the line robot base -> work (seen from above), so that both the arm's
    side and the work are in view."""
    d = np.asarray(work, dtype=float)[:2] - np.asarray(base, dtype=float)[:2]
    toward = math.degrees(math.atan2(d[1], d[0])) if np.linalg.norm(d) > 1e-6 else 0.0
    return toward + 120.0


def cell_camera(
    cell: Cell,
    q: np.ndarray,
    path_points: np.ndarray,
    *,
    azimuth: float | None = None,
    elevation: float = DEFAULT_ELEVATION,
    aspect: float = DEFAULT_WIDTH / DEFAULT_HEIGHT,
) -> CameraView:
    """A free camera that frames the cell: the robot in the configurations `q` (K, n rad, e.g.
    the log's, a sample of them is used), the surfaces and `path_points` (m, world).

    Args:
        azimuth: deg; default :func:`default_azimuth` (from the robot base to the path's centre).
        elevation: deg (negative: looking down).
        aspect: width / height of the picture.
    """
    model = cell.model
    data = mujoco.MjData(model)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    rows = np.unique(np.linspace(0, len(q) - 1, min(FRAMING_SAMPLES, len(q))).round().astype(int))
    geoms = np.arange(model.ngeom)
    points, radii = [np.asarray(path_points, dtype=float).reshape(-1, 3)], [np.zeros(len(path_points))]
    for k in rows:
        data.qpos[cell.qpos_adr] = q[k]
        mujoco.mj_kinematics(model, data)
        p, r = _geom_points(model, data, geoms)
        points.append(p)
        radii.append(r)
    base = data.xpos[_root_body(model, int(model.jnt_bodyid[model.joint(cell.robot.joint_names[0]).id]))]
    work = points[0].mean(axis=0) if len(points[0]) else data.site_xpos[cell.tool_site_id]
    if azimuth is None:
        azimuth = default_azimuth(base, work)
    return frame_camera(np.concatenate(points), np.concatenate(radii), azimuth=azimuth, elevation=elevation,
                        fovy=float(model.vis.global_.fovy), aspect=aspect)  # fmt: skip


# -- what is drawn into the scene -------------------------------------------------------------------


def simplify_path(
    points: np.ndarray, tolerance: float = PATH_TOLERANCE_M, max_points: int = MAX_PATH_POINTS
) -> np.ndarray:
    """Indices of `points` (K, 3, m) that draw the polyline within `tolerance` m of all of them
    (Ramer-Douglas-Peucker: a straight stretch keeps its two ends, a curve what it needs), first
    and last included; the tolerance doubles until at most `max_points` are kept."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(points)
    if n <= 2:
        return np.arange(n)
    while True:
        keep = np.zeros(n, dtype=bool)
        keep[[0, -1]] = True
        stack = [(0, n - 1)]
        while stack:
            i, j = stack.pop()
            if j <= i + 1:
                continue
            a, ab = points[i], points[j] - points[i]
            inner = points[i + 1 : j] - a
            length_sq = float(ab @ ab)
            along = np.clip(inner @ ab / length_sq, 0.0, 1.0) if length_sq > 0.0 else np.zeros(len(inner))
            distance = np.linalg.norm(inner - along[:, None] * ab, axis=1)
            k = int(np.argmax(distance))
            if distance[k] > tolerance:
                m = i + 1 + k
                keep[m] = True
                stack += [(i, m), (m, j)]
        if np.count_nonzero(keep) <= max_points:
            return np.flatnonzero(keep)
        tolerance *= 2.0


def _payload_boxes(payload: np.ndarray) -> tuple[np.ndarray, dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Per logged row, the key of its payload (-1: nothing carried), and per key the payload's
    equivalent-inertia box in the tool frame: centre (m), axes (3x3) and half-sizes (m)."""
    import pinocchio as pin

    payload = np.asarray(payload, dtype=float).reshape(-1, PAYLOAD_SIZE)
    unique, inverse = np.unique(payload, axis=0, return_inverse=True)
    keys = np.asarray(inverse).reshape(-1).copy()
    boxes = {}
    for key, params in enumerate(unique):
        mass = float(params[0])
        if mass <= 0.0:
            keys[keys == key] = -1
            continue
        inertia = pin.Inertia.FromDynamicParameters(params)
        principal, axes = np.linalg.eigh(inertia.inertia)
        if np.linalg.det(axes) < 0:
            axes[:, 0] *= -1.0
        # A uniform box of sides a_i has I_i = m (a_j^2 + a_k^2) / 12 about its centre.
        total = principal.sum()
        sides_sq = 6.0 * (total - 2.0 * principal) / mass
        half = 0.5 * np.sqrt(np.clip(sides_sq, 0.0, None))
        half = np.maximum(half, 0.01)  # a point mass still shows as a small cube
        boxes[key] = (np.array(inertia.lever), axes, half)
    return keys, boxes


class SceneDecorations:
    """The geoms a replay adds to a MuJoCo scene (``mjvScene``): the planned tool path, the
    tool's actual trace up to the row shown, the contact-force arrow at the tool tip and the
    payload's equivalent-inertia box; also what the tool's own geoms look like (translucent).

    Args:
        model: the cell's model (it has the ``tool`` site).
        tool_pos: (N, 3) actual TCP positions, m, world frame, one per logged row.
        force: (N, 3) contact force on the tool, N, world frame.
        planned_path: (M, 3) planned TCP path, m, world frame.
        payload: (N, 10) payload carried, Pinocchio dynamic parameters in the tool frame
            (zeros: nothing); None draws no payload.
        force_scale: length of the arrow per newton, m/N.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        tool_pos: np.ndarray,
        force: np.ndarray,
        planned_path: np.ndarray,
        payload: np.ndarray | None = None,
        force_scale: float = FORCE_SCALE_M_PER_N,
    ):
        self.tool_pos = np.asarray(tool_pos, dtype=float).reshape(-1, 3)
        self.force = np.asarray(force, dtype=float).reshape(len(self.tool_pos), 3)
        planned = np.asarray(planned_path, dtype=float).reshape(-1, 3)
        self.planned = planned[simplify_path(planned)]
        self.trace_rows = simplify_path(self.tool_pos)
        self.force_scale = float(force_scale)
        self.tool_site = model.site(TOOL_SITE).id
        tool_body = int(model.site_bodyid[self.tool_site])
        self._tool_geoms = {g for g in range(model.ngeom) if int(model.geom_bodyid[g]) == tool_body}
        if payload is None:
            self._payload_key, self._boxes = np.full(len(self.tool_pos), -1), {}
        else:
            self._payload_key, self._boxes = _payload_boxes(np.asarray(payload).reshape(len(self.tool_pos), -1))
        self._eye = np.eye(3).reshape(-1)

    @property
    def max_geoms(self) -> int:
        """The most geoms :meth:`add` appends to a scene."""
        return len(self.planned) + len(self.trace_rows) + 4

    def _next(self, scn: mujoco.MjvScene) -> mujoco.MjvGeom | None:
        if scn.ngeom >= scn.maxgeom:
            return None
        geom = scn.geoms[scn.ngeom]
        scn.ngeom += 1
        return geom

    def _segment(self, scn, kind: int, width: float, a: np.ndarray, b: np.ndarray, rgba) -> None:
        geom = self._next(scn)
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), self._eye, np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, kind, width, a, b)

    def add(self, scn: mujoco.MjvScene, data: mujoco.MjData, row: int) -> None:
        """Append the decorations of logged row `row` to `scn` (after ``mjv_updateScene``; the
        payload box is placed at the tool site of `data`)."""
        for i in range(scn.ngeom):  # the tool translucent: the force arrow runs along it
            geom = scn.geoms[i]
            if geom.objtype == mujoco.mjtObj.mjOBJ_GEOM and geom.objid in self._tool_geoms:
                geom.rgba[3] = min(geom.rgba[3], TOOL_ALPHA)
        line = mujoco.mjtGeom.mjGEOM_LINE
        for a, b in zip(self.planned[:-1], self.planned[1:]):
            self._segment(scn, line, PLANNED_WIDTH_PX, a, b, PLANNED_RGBA)
        shown = self.trace_rows[self.trace_rows <= row]
        trace = self.tool_pos[shown]
        for a, b in zip(trace[:-1], trace[1:]):
            self._segment(scn, line, TRACE_WIDTH_PX, a, b, TRACE_RGBA)
        if len(trace) and shown[-1] != row:
            self._segment(scn, line, TRACE_WIDTH_PX, trace[-1], self.tool_pos[row], TRACE_RGBA)
        force = self.force[row]
        magnitude = float(np.linalg.norm(force))
        if magnitude >= MIN_FORCE_ARROW_N and scn.ngeom < scn.maxgeom:
            tip = self.tool_pos[row]
            self._segment(
                scn, mujoco.mjtGeom.mjGEOM_ARROW, FORCE_ARROW_RADIUS_M, tip, tip + self.force_scale * force, FORCE_RGBA
            )
            # MuJoCo's renderer draws an arrow half as long as its size[2], which mjv_connector sets
            # to the distance (measured with MuJoCo 4.1 against a box of known length): doubled.
            scn.geoms[scn.ngeom - 1].size[2] = 2.0 * self.force_scale * magnitude
        key = int(self._payload_key[row])
        if key >= 0 and (geom := self._next(scn)) is not None:
            centre, axes, half = self._boxes[key]
            site_pos = data.site_xpos[self.tool_site]
            site_rot = data.site_xmat[self.tool_site].reshape(3, 3)
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_BOX, half, site_pos + site_rot @ centre,
                                (site_rot @ axes).reshape(-1), np.asarray(PAYLOAD_RGBA, dtype=np.float32))  # fmt: skip


# -- the model rendered -----------------------------------------------------------------------------


def video_model(cell: Cell, width: int, height: int, floor_half_size: float = 3.0) -> mujoco.MjModel:
    """The cell's model for pictures: the same bodies and joints (same ``qpos`` layout), with a
    floor at z = 0, a sky gradient and an offscreen buffer of `width` x `height` pixels. The
    cell's own model is left as it is."""
    spec = mujoco.MjSpec.from_string(cell.xml)
    spec.visual.global_.offwidth = max(int(width), int(spec.visual.global_.offwidth))
    spec.visual.global_.offheight = max(int(height), int(spec.visual.global_.offheight))
    spec.visual.quality.shadowsize = SHADOW_SIZE
    spec.visual.quality.offsamples = OFFSCREEN_SAMPLES
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    sky = spec.add_texture(name="video_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.65, 0.78],
                           rgb2=[0.12, 0.14, 0.18], width=512, height=3072)  # fmt: skip
    del sky
    spec.add_texture(name="video_floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.32, 0.33, 0.35],
                     rgb2=[0.27, 0.28, 0.3], mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.4, 0.4, 0.42],
                     width=256, height=256)  # fmt: skip
    material = spec.add_material(name="video_floor", texrepeat=[1, 1], texuniform=True)  # no reflectance: a reflection
    # pass renders the scene twice (doubling the frame time with software OpenGL)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "video_floor"
    spec.worldbody.add_geom(name="video_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[floor_half_size, floor_half_size, 0.05], material="video_floor",
                            rgba=[1, 1, 1, 1], contype=0, conaffinity=0, group=0)  # fmt: skip
    model = spec.compile()
    if model.nq != cell.model.nq:  # pragma: no cover - the spec round trip keeps the joints
        raise RuntimeError(f"the video model has {model.nq} positions, the cell {cell.model.nq}")
    return model


def _renderer(model: mujoco.MjModel, width: int, height: int, max_geom: int):
    try:
        return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom)
    except Exception as exc:  # noqa: BLE001 - every backend fails its own way (ImportError, GLFWError, FatalError)
        backend = os.environ.get("MUJOCO_GL")
        raise RenderingUnavailableError(
            f"MuJoCo cannot render offscreen here (MUJOCO_GL={backend if backend is not None else 'unset'}: {exc}); "
            "set MUJOCO_GL=egl (GPU or Mesa EGL) or MUJOCO_GL=osmesa (software) in the environment before Python starts"
        ) from exc


# -- the overlay ------------------------------------------------------------------------------------


class _TextOverlay:
    """Text boxes drawn onto the frames (Pillow, which matplotlib brings)."""

    def __init__(self, width: int, height: int):
        from PIL import ImageFont

        self.size = max(12, round(height / 32))
        try:
            self.font = ImageFont.load_default(size=self.size)
        except TypeError:  # pragma: no cover - Pillow < 10.1 has one bitmap size
            self.font = ImageFont.load_default()
        self.pad = self.size // 2
        self.width, self.height = width, height

    def draw(self, frame: np.ndarray, lines: list[str], corner: str = "top-left",
             swatches: list[tuple[float, ...] | None] | None = None) -> None:  # fmt: skip
        """Draw `lines` in a dark translucent box into `frame` (H, W, 3 uint8, in place)."""
        from PIL import Image, ImageDraw

        line_h = round(self.size * 1.3)
        swatch = self.size * 2 if swatches else 0
        text_w = max(self.font.getlength(text) for text in lines)
        box_w = int(min(self.width, text_w + swatch + 2 * self.pad))
        box_h = int(min(self.height, len(lines) * line_h + 2 * self.pad))
        x0 = self.pad if "left" in corner else self.width - box_w - self.pad
        y0 = self.pad if "top" in corner else self.height - box_h - self.pad
        region = frame[y0 : y0 + box_h, x0 : x0 + box_w]
        patch = Image.fromarray((region * 0.35).astype(np.uint8))
        pen = ImageDraw.Draw(patch)
        for i, text in enumerate(lines):
            y = self.pad + i * line_h
            colour = swatches[i] if swatches else None
            if colour is not None:
                mid = y + line_h // 2
                rgb = tuple(int(255 * c) for c in colour[:3])
                pen.line([(self.pad, mid), (self.pad + swatch - self.pad, mid)], fill=rgb, width=max(3, self.size // 5))
            pen.text((self.pad + swatch, y), text, font=self.font, fill=(240, 240, 240))
        region[...] = np.asarray(patch)


def _overlay_lines(title: str, t: float, force: float, force_ref: float | None, speed: float) -> list[str]:
    clock = f"t = {t:6.2f} s"
    if speed != 1.0:
        clock += f"   (playback {speed:g}x {'faster' if speed > 1 else 'slower'} than real time)"
    if force >= MIN_FORCE_ARROW_N:
        contact = f"contact force {force:6.1f} N"
    else:
        contact = "no contact force"
    if force_ref is not None and force_ref > 0.0:
        contact += f"   (desired {force_ref:.1f} N)"
    return [line for line in (title, clock, contact) if line]


# -- the video --------------------------------------------------------------------------------------


def frame_times(duration: float, fps: float = DEFAULT_FPS, speed: float = 1.0) -> np.ndarray:
    """Simulated times (s) of the frames of a video of `duration` simulated seconds played at
    `fps` frames per second and `speed` x real time: round(duration * fps / speed) frames, the
    k-th at k * speed / fps."""
    if not duration > 0 or not fps > 0 or not speed > 0:
        raise ValueError(f"duration, fps and speed must be > 0, got {duration}, {fps}, {speed}")
    count = max(1, int(round(duration * fps / speed)))
    return np.arange(count) * (speed / fps)


class ReplayRenderer:
    """Pictures of a logged run of `cell`, one logged row at a time (no re-simulation).

    Args:
        cell: the cell the run was simulated in (its model and joint layout; left unchanged).
        t: (N,) times of the logged rows, s.
        q: (N, n) robot joint positions, rad (``log["q"]``).
        tool_pos: (N, 3) actual TCP positions, m, world frame (``log["tool_pos"]``).
        force: (N, 3) contact force the surfaces exert on the tool, N, world frame (the normal
            force ``log["force_n"]`` along the touched surface's normal).
        planned_path: (M, 3) the planned TCP path, m, world frame.
        force_ref: (N,) desired normal force, N, shown in the overlay (``log["force_n_ref"]``).
        payload: (N, 10) payload carried, Pinocchio dynamic parameters in the tool frame
            (``plan.trajectory.payload(t)``); None: none drawn.
        width, height: pixels (even numbers: H.264 yuv420p).
        camera: the view; default :func:`cell_camera` (frames robot, surfaces and path).
        title: first line of the overlay (e.g. "deburr_casting / hybrid").
        force_scale: arrow length per newton of contact force, m/N (default 1 mm per N).
        speed: playback speed stated in the overlay when it is not 1.
        shadows: draw the light's shadows (with software OpenGL they take about half of a
            frame's render time: bench/bench_video.py).

    Raises:
        RenderingUnavailableError: MuJoCo cannot render offscreen (see ``MUJOCO_GL``).
        ValueError: arrays of inconsistent shapes, odd or non-positive sizes.
    """

    def __init__(
        self,
        cell: Cell,
        t: np.ndarray,
        q: np.ndarray,
        tool_pos: np.ndarray,
        force: np.ndarray,
        planned_path: np.ndarray,
        *,
        force_ref: np.ndarray | None = None,
        payload: np.ndarray | None = None,
        width: int = DEFAULT_WIDTH,
        height: int = DEFAULT_HEIGHT,
        camera: CameraView | None = None,
        title: str = "",
        force_scale: float = FORCE_SCALE_M_PER_N,
        speed: float = 1.0,
        shadows: bool = True,
    ):
        self.t = np.asarray(t, dtype=float).reshape(-1)
        n = len(self.t)
        if n == 0:
            raise ValueError("nothing to render: the log has no rows")
        self.q = np.asarray(q, dtype=float).reshape(n, -1)
        tool_pos = np.asarray(tool_pos, dtype=float)
        force = np.asarray(force, dtype=float)
        if tool_pos.shape != (n, 3) or force.shape != (n, 3):
            raise ValueError(f"tool_pos and force must be ({n}, 3), got {tool_pos.shape} and {force.shape}")
        if self.q.shape[1] != cell.nq:
            raise ValueError(f"q has {self.q.shape[1]} joints, the cell's robot {cell.nq}")
        if width <= 0 or height <= 0 or width % 2 or height % 2:
            raise ValueError(f"width and height must be positive even numbers (H.264 yuv420p), got {width}x{height}")
        self.width, self.height = int(width), int(height)
        self.force_n = np.linalg.norm(force, axis=1)
        self.force_ref = None if force_ref is None else np.asarray(force_ref, dtype=float).reshape(n)
        self.title, self.speed = title, float(speed)
        planned = np.asarray(planned_path, dtype=float).reshape(-1, 3)
        if camera is None:
            camera = cell_camera(cell, self.q, np.concatenate([planned, tool_pos]), aspect=width / height)
        self.camera = camera
        self.model = video_model(cell, width, height)
        self.data = mujoco.MjData(self.model)
        self._qpos_adr = np.array([int(self.model.joint(name).qposadr[0]) for name in cell.robot.joint_names])
        self.decorations = SceneDecorations(self.model, tool_pos, force, planned, payload, force_scale)
        self._renderer = _renderer(self.model, self.width, self.height,
                                   max_geom=2 * self.model.ngeom + self.decorations.max_geoms + 64)  # fmt: skip
        self._cam = camera.camera()
        self.shadows = bool(shadows)
        self._text = _TextOverlay(self.width, self.height)
        self._legend = ["planned tool path", "actual tool path",
                        f"contact force on the tool ({force_scale * 1e3:g} mm per N)"]  # fmt: skip
        self._legend_colours = [PLANNED_RGBA, TRACE_RGBA, FORCE_RGBA]
        if payload is not None:
            self._legend.append("payload (equivalent-inertia box)")
            self._legend_colours.append(PAYLOAD_RGBA)

    def row_at(self, times: np.ndarray) -> np.ndarray:
        """The logged row shown at each time (s from the first row): the last at or before it."""
        rows = np.searchsorted(self.t - self.t[0], np.asarray(times, dtype=float) + 1e-9, side="right") - 1
        return np.clip(rows, 0, len(self.t) - 1)

    def frame(self, row: int, t: float | None = None) -> np.ndarray:
        """The picture of logged row `row` (H, W, 3) uint8 RGB; the overlay shows time `t`
        (s, default the row's)."""
        row = int(row)
        self.data.qpos[self._qpos_adr] = self.q[row]
        mujoco.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, self._cam)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        self.decorations.add(self._renderer.scene, self.data, row)
        picture = self._renderer.render()
        shown = float(self.t[row] - self.t[0]) if t is None else float(t)
        ref = None if self.force_ref is None else float(self.force_ref[row])
        self._text.draw(picture, _overlay_lines(self.title, shown, float(self.force_n[row]), ref, self.speed))
        self._text.draw(picture, self._legend, "bottom-left", self._legend_colours)
        return picture

    def close(self) -> None:
        """Free the OpenGL context."""
        self._renderer.close()

    def __enter__(self) -> ReplayRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def render_video(
    cell: Cell,
    path: str | Path,
    t: np.ndarray,
    q: np.ndarray,
    tool_pos: np.ndarray,
    force: np.ndarray,
    planned_path: np.ndarray,
    *,
    force_ref: np.ndarray | None = None,
    payload: np.ndarray | None = None,
    duration: float | None = None,
    width: int = DEFAULT_WIDTH,
    height: int = DEFAULT_HEIGHT,
    fps: float = DEFAULT_FPS,
    speed: float = 1.0,
    camera: CameraView | None = None,
    title: str = "",
    force_scale: float = FORCE_SCALE_M_PER_N,
    shadows: bool = True,
    progress: ProgressCallback | bool | None = None,
) -> Path:
    """Render an MP4 (H.264, yuv420p) of a logged run of `cell`, replayed (no re-simulation).

    The arrays are those of :class:`ReplayRenderer` (times s, joint positions rad, positions m
    and forces N in the world frame, one row per logged control step).

    Args:
        cell: the cell the run was simulated in (left unchanged).
        path: the .mp4 file to write (replaced if it exists; written under a temporary name
            in the same folder and renamed when complete).
        duration: simulated time covered, s; default t[-1] - t[0] + the logged period.
        fps: frames per second of the video.
        speed: playback speed, x real time (2: twice as fast). The video has
            round(duration * fps / speed) frames; frame k shows the row at or before the
            simulated time k * speed / fps.
        progress: ``progress(frames_done, frames_total)``; True: a tqdm bar on stderr; False:
            nothing; None: a tqdm bar when stderr is a terminal.
        t, q, tool_pos, force, planned_path, force_ref, payload, width, height, camera, title,
        force_scale, shadows: as in :class:`ReplayRenderer`.

    Returns:
        `path`.

    Raises:
        RenderingUnavailableError: MuJoCo cannot render offscreen (see ``MUJOCO_GL``).
        ValueError: arrays of inconsistent shapes, odd or non-positive sizes, fps or speed <= 0.
    """
    import imageio_ffmpeg

    path = Path(path)
    t = np.asarray(t, dtype=float).reshape(-1)
    if duration is None:
        duration = float(t[-1] - t[0]) + (float(t[1] - t[0]) if len(t) > 1 else 1.0 / fps) if len(t) else 0.0
    times = frame_times(duration, fps, speed)
    replay = ReplayRenderer(cell, t, q, tool_pos, force, planned_path, force_ref=force_ref, payload=payload,
                            width=width, height=height, camera=camera, title=title, force_scale=force_scale,
                            speed=speed, shadows=shadows)  # fmt: skip
    rows = replay.row_at(times)
    bar = _progress_bar(progress, len(times), path.name)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.partial.mp4")
    _log.info("rendering %d frames %dx%d at %g fps (%g x real time) to %s", len(times), width, height, fps, speed, path)
    started = time.perf_counter()
    # x264's veryfast preset: 60 % of the default preset's CPU time (26 against 44 ms a 720p frame,
    # measured), for these mostly still pictures at about the same size (0.2 Mbit/s at 720p)
    writer = imageio_ffmpeg.write_frames(
        str(temporary), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
        macro_block_size=1, ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4"],
    )  # fmt: skip
    try:
        writer.send(None)  # starts ffmpeg
        for k, (shown, row) in enumerate(zip(times, rows)):
            writer.send(replay.frame(int(row), float(shown)))
            if bar is not None:
                bar(k + 1, len(times))
        writer.close()
        os.replace(temporary, path)
    except BaseException:
        try:
            writer.close()
        except Exception:  # noqa: BLE001 - ffmpeg's own failure; the first error is the one to report
            _log.debug("closing ffmpeg after a failed render", exc_info=True)
        temporary.unlink(missing_ok=True)
        raise
    finally:
        replay.close()
        if isinstance(bar, _TqdmProgress):
            bar.close()
    elapsed = time.perf_counter() - started
    _log.info(
        "rendered %s: %d frames in %.1f s (%.1f ms a frame)", path, len(times), elapsed, 1e3 * elapsed / len(times)
    )
    return path


class _TqdmProgress:
    def __init__(self, total: int, name: str, disable: bool | None):
        from tqdm.auto import tqdm

        self._bar = tqdm(total=total, unit="frame", desc=f"rendering {name}", disable=disable, leave=False)

    def __call__(self, done: int, total: int) -> None:
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        self._bar.close()


def _progress_bar(progress: ProgressCallback | bool | None, total: int, name: str):
    if callable(progress):
        return progress
    if progress is False:
        return None
    return _TqdmProgress(total, name, disable=None if progress is None else False)


__all__ = [
    "CameraView",
    "RenderingUnavailableError",
    "ReplayRenderer",
    "SceneDecorations",
    "cell_camera",
    "default_azimuth",
    "frame_camera",
    "frame_times",
    "render_video",
    "simplify_path",
    "video_model",
]
