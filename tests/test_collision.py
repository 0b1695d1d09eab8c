"""Collision geometry and checking (issue 13): the arm's solids, the pair rule, the dense check by
conservative advancement, the scenario's obstacles and shapes, and collision-checked plans.
Real coal and Pinocchio, no mocks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import forgepath.robots as fr
from forgepath.planning.collision import (
    AttachedSolid,
    CollisionChecker,
    CollisionModel,
    Obstacle,
    flange_to_tcp_solid,  # fmt: skip
)
from forgepath.planning.collision.model import adjacent
from forgepath.planning.timing.ruckig_moves import move
from forgepath.planning.timing.trajectory import Trajectory

SAMPLE_PERIOD = 0.001  # s: the trajectory's output rate


@pytest.fixture(scope="module")
def smec6():
    return fr.load("smec6")


def _move(robot, q0, q1) -> Trajectory:
    return Trajectory((move(robot, np.asarray(q0, float), np.asarray(q1, float), np.zeros(10), np.zeros(10)),))


def _tcp(robot, q) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.tool_frame_id].translation.copy()


# -- the arm's geometry ---------------------------------------------------------------------


def test_smec6_collision_solids_are_the_same_in_pinocchio_urdf_and_mujoco(smec6):
    import mujoco

    geometry = smec6.collision_model()
    assert geometry.ngeoms == 7  # pedestal + one per link
    from_urdf = pin.buildGeomFromUrdfString(smec6.model, smec6.urdf, pin.GeometryType.COLLISION)
    assert from_urdf.ngeoms == 15  # 5 capsules as cylinder + 2 spheres, 2 cylinders
    mj = smec6.mujoco_model()
    q = np.array([0.4, -0.3, 0.7, 1.1, -0.6, 2.0])
    data = mujoco.MjData(mj)
    data.qpos[:] = q
    mujoco.mj_kinematics(mj, data)
    gd = pin.GeometryData(geometry)
    pin.updateGeometryPlacements(smec6.model, smec6.model.createData(), geometry, gd, q)
    for k, obj in enumerate(geometry.geometryObjects):
        link, n = obj.name.split("/")
        g = mj.geom(f"{link}_collision{n}")
        assert mj.geom_contype[g.id] == fr.mjcf.ROBOT_COLLISION_BIT and mj.geom_conaffinity[g.id] == 0
        np.testing.assert_allclose(data.geom_xpos[g.id], gd.oMg[k].translation, atol=1e-12)
        np.testing.assert_allclose(data.geom_xmat[g.id].reshape(3, 3), gd.oMg[k].rotation, atol=1e-12)


def test_adjacent_links_are_never_checked_others_are(smec6):
    model = CollisionModel.build(smec6, [], [flange_to_tcp_solid((0, 0, -0.2), 0.04)])
    pairs = {frozenset(p) for p in model.pair_bodies}
    links = ["base_link"] + [f"link{j}" for j in range(1, 7)]
    for a in range(len(links)):
        for b in range(a + 1, len(links)):
            expected = b - a > 1  # joints a and b are parent and child when b = a + 1
            assert (frozenset((links[a], links[b])) in pairs) == expected, (links[a], links[b])
            assert adjacent(smec6.model, a, b) == (not expected)
    # The tool is fixed to link6: not checked against it, but against link5 and the rest.
    assert frozenset(("tool", "link6")) not in pairs
    assert {frozenset(("tool", f"link{j}")) for j in range(1, 6)} <= pairs
    # At home nothing touches, and no adjacent pair is reported.
    checker = CollisionChecker(model)
    assert checker.is_valid(smec6.neutral)


def test_a_self_colliding_pose_is_found(smec6):
    checker = CollisionChecker(CollisionModel.build(smec6))
    folded = np.radians([0, 17, 90, 0, 0, 0])  # forearm folded down onto the turret
    closest = checker.closest(folded)
    assert closest.distance < -0.05
    assert {closest.body_a, closest.body_b} == {"link1", "link4"}
    assert checker.in_collision(folded) and not checker.is_valid(folded)
    assert not checker.in_collision(smec6.neutral)


def test_a_thin_plate_between_two_samples_is_found(smec6):
    """A 2 mm plate that the tool tip crosses between two 1 kHz samples: sampling misses it,
    conservative advancement does not."""
    tip = AttachedSolid("tool", "sphere", (0.001,))  # a 1 mm ball at the TCP
    trajectory = _move(smec6, [-0.3, 0, 0, 0, 0, 0], [1.5, 0, 0, 0, 0, 0])
    t = np.arange(0.0, trajectory.duration, SAMPLE_PERIOD)
    q = trajectory.sample(t)[0]
    tcp = np.array([_tcp(smec6, qk) for qk in q])
    k = int(np.argmax(np.linalg.norm(np.diff(tcp, axis=0), axis=1)))
    step = tcp[k + 1] - tcp[k]
    assert np.linalg.norm(step) > 0.004  # the tip moves more than plate + ball per sample
    x = step / np.linalg.norm(step)
    z = np.array([0.0, 0.0, 1.0])
    rotation = np.column_stack([x, np.cross(z, x), z])
    plate = Obstacle("plate", "box", (0.002, 0.02, 0.02), tuple(0.5 * (tcp[k] + tcp[k + 1])), rotation)
    checker = CollisionChecker(CollisionModel.build(smec6, [plate], [tip]), clearance=0.0)
    checker.exempt([(a, b) for a, b in checker.model.pair_bodies if "obstacle plate" not in (a, b)])
    sampled = [checker.clearance(qk) for qk in q]
    assert min(sampled) > 0.0  # plain sampling at the output rate sees nothing
    report = checker.check_trajectory(trajectory)
    seg = report.segments[0]
    assert seg.min_clearance < 0.0
    assert {seg.body_a, seg.body_b} == {"tool", "obstacle plate"}
    assert abs(seg.time - (t[k] + 0.5 * SAMPLE_PERIOD)) < SAMPLE_PERIOD


def test_a_dwell_is_checked_at_its_ends_only(smec6):
    from forgepath.planning.timing.trajectory import Dwell

    trajectory = Trajectory((Dwell(smec6.neutral, 2.0, np.zeros(10), np.zeros(10)),))
    report = CollisionChecker(CollisionModel.build(smec6)).check_trajectory(trajectory)
    assert report.segments[0].checks == 2 and report.collision_free


def test_the_per_pair_bound_counts_only_the_joints_between_the_two_bodies(smec6):
    model = CollisionModel.build(smec6, [Obstacle("post", "box", (0.2, 0.2, 1.0), (0.9, 0.0, 0.5))],
                                 [flange_to_tcp_solid((0, 0, -0.2), 0.04)])  # fmt: skip
    for k, (a, b) in enumerate(model.pair_bodies):
        ja, jb = model.bodies[a].joint, model.bodies[b].joint
        lo, hi = min(ja, jb), max(ja, jb)  # a serial arm: the lower joint is the other's ancestor
        moving = model.pair_reach[k] > 0
        np.testing.assert_array_equal(moving, (np.arange(1, 7) > lo) & (np.arange(1, 7) <= hi), err_msg=f"{a} / {b}")
    assert np.all(model.pair_reach <= model.reach + 1e-12)  # never looser than the global bound


def _lipschitz_violations(checker, q0, q1, samples: int):
    """Along q0 -> q1 (s in [0, 1], |dq_j/ds| = |q1_j - q0_j|), per pair the largest
    |d(s) - d(s')| - bound |s - s'| over all sample pairs where both distances are positive."""
    s = np.linspace(0.0, 1.0, samples)
    distances = np.array([checker.pair_distances(q0 + x * (q1 - q0)) for x in s])  # samples x pairs
    bound = checker.model.pair_reach @ np.abs(q1 - q0)
    worst = []
    for k in range(distances.shape[1]):
        d = distances[:, k]
        ok = d > 0.0
        change = np.abs(d[ok, None] - d[None, ok])
        allowed = bound[k] * np.abs(s[ok, None] - s[None, ok])
        worst.append(float(np.max(change - allowed)) if ok.any() else -np.inf)
    return np.array(worst), bound


@pytest.mark.parametrize("arm", ["smec6", "ur10"])
def test_the_per_pair_bound_is_conservative_for_random_moves(smec6, arm):
    """For random joint moves, no pair's coal distance changes by more than its bound times the
    time (at the ends and at many points between, every pair of samples)."""
    robot = smec6 if arm == "smec6" else fr.load(UR10_URI, tool_frame="tool0")
    obstacles = [
        Obstacle("post", "box", (0.2, 0.2, 1.2), (0.7, 0.3, 0.6)),
        Obstacle("ball", "sphere", (0.15,), (-0.5, 0.4, 0.9)),
    ]
    checker = CollisionChecker(CollisionModel.build(robot, obstacles, [flange_to_tcp_solid((0, 0, -0.15), 0.035)]))
    rng = np.random.default_rng(7)
    moves, samples = (12, 61) if arm == "smec6" else (3, 21)
    for _ in range(moves):
        q0 = rng.uniform(-np.pi, np.pi, robot.model.nq)
        q1 = q0 + rng.uniform(-1.0, 1.0, robot.model.nq) * rng.uniform(0.05, 1.0)
        worst, bound = _lipschitz_violations(checker, q0, q1, samples)
        assert np.all(worst <= 1e-9), [(checker.model.pair_bodies[k], worst[k]) for k in np.flatnonzero(worst > 1e-9)]


UR10_URI = "package://example-robot-data/robots/ur_description/urdf/ur10_robot.urdf"


# -- the scenario: obstacles and shapes -------------------------------------------------------

from pathlib import Path  # noqa: E402

import forgepath as fp  # noqa: E402
from forgepath.scenario import ScenarioError, parse_scenario  # noqa: E402

SCENARIOS = sorted((Path(__file__).parent.parent / "scenarios").glob("*.yaml"))

CELL = """\
name: cell
start: {{joints: [0 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}}
surfaces:
  die: {{position: [1.10 m, 0 m, 0.50 m], normal: [0, 0, 1], stiffness: 3e5 N/m, size: [0.4 m, 0.4 m]}}
{obstacles}
segments:
{segments}
"""
DOWN = """\
  - {type: move, name: over_die, to: {pose: {position: [1.10 m, 0 m, 0.80 m], rpy: [180 deg, 0 deg, 180 deg]}}}
  - {type: line, name: touch_down, to: [1.10 m, 0 m, 0.50 m], speed: {linear: 50 mm/s, angular: 30 deg/s}}
  - type: dwell
    name: press
    duration: 0.3 s
    contact: {surface: die, force: {profile: hold, value: 50 N}}
"""


def _scenario(tmp_path: Path, obstacles: str = "", segments: str = DOWN):
    text = CELL.format(obstacles=obstacles, segments=segments)
    return parse_scenario(text, source=tmp_path / "cell.yaml")


def test_obstacles_and_shapes_load_in_si(tmp_path):
    (tmp_path / "part.stl").write_text(
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 100 0 0\nvertex 0 100 0\nendloop\nendfacet\n"
        "facet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0 100 0\nvertex 0 0 100\nendloop\nendfacet\nendsolid t\n"
    )
    sc = _scenario(
        tmp_path,
        """\
clearance: 15 mm
obstacles:
  block: {type: box, size: [600 mm, 0.6 m, 0.4 m], pose: {position: [1.1 m, 0.9 m, 0.2 m], rpy: [0 deg, 0 deg, 90 deg]}}
  column: {type: cylinder, radius: 150 mm, length: 3 m, pose: {position: [1.4 m, -0.9 m, 1.5 m], rpy: [0 deg, 0 deg, 0 deg]}}
  ball: {type: sphere, radius: 0.1 m, pose: {position: [0 m, 1 m, 2 m], rpy: [0 deg, 0 deg, 0 deg]}}
  part: {type: mesh, file: part.stl, scale: 0.001, pose: {position: [0 m, -1.2 m, 0 m], rpy: [0 deg, 0 deg, 0 deg]}}
""",
    )
    assert sc.clearance == pytest.approx(0.015)
    assert sc.obstacles["block"].size == (0.6, 0.6, 0.4) and sc.obstacles["column"].radius == 0.15
    assert sc.obstacles["part"].file == tmp_path / "part.stl" and sc.obstacles["part"].scale == (0.001,) * 3
    assert sc.surfaces["die"].thickness == pytest.approx(0.05)  # the documented default


@pytest.mark.parametrize(
    "obstacle, words",
    [
        (
            "  x: {type: cone, radius: 1 m, pose: {position: [0 m, 0 m, 0 m], rpy: [0 deg, 0 deg, 0 deg]}}",
            "unknown type 'cone'",
        ),
        ("  x: {type: box, pose: {position: [0 m, 0 m, 0 m], rpy: [0 deg, 0 deg, 0 deg]}}", "missing key 'size'"),
        ("  x: {type: box, size: [1 m, 0 m, 1 m]}", "must be > 0 m"),
        ("  x: {type: sphere, radius: 10}", "missing unit"),
        ("  x: {type: mesh, file: nowhere.stl}", "no such mesh file"),
    ],
)
def test_bad_obstacles_are_one_line_errors_naming_file_and_line(tmp_path, obstacle, words):
    with pytest.raises(ScenarioError) as err:
        _scenario(tmp_path, "obstacles:\n" + obstacle + "\n")
    message = str(err.value)
    assert "\n" not in message and words in message, message
    assert message.startswith(f"{tmp_path / 'cell.yaml'}:6: obstacles.x"), message


def test_the_shipped_schema_has_obstacles_and_shapes():
    import json

    schema = json.loads((Path(__file__).parent.parent / "scenarios" / "scenario.schema.json").read_text())
    assert {"obstacles", "clearance"} <= set(schema["properties"])
    assert "thickness" in schema["$defs"]["Surface"]["properties"]
    assert "shape" in schema["$defs"]["Tool"]["properties"] and "shape" in schema["$defs"]["PayloadSpec"]["properties"]


# -- plans ----------------------------------------------------------------------------------


def test_intended_tool_contact_is_allowed_but_an_arm_link_on_the_surface_is_not(tmp_path):
    plan = fp.plan(_scenario(tmp_path), jerk_limited=False)
    assert plan.clearance.collision_free
    press = plan.clearance.segments[2]
    assert press.body_a != "tool" and "surface die" not in (press.body_a, press.body_b)
    # The same cell with the die raised under the wrist: the forearm/wrist meets it, refused.
    raised = CELL.format(obstacles="", segments=DOWN).replace(
        "[1.10 m, 0 m, 0.50 m], normal", "[0.80 m, 0 m, 1.35 m], normal"
    )
    with pytest.raises(ScenarioError) as err:
        fp.plan(parse_scenario(raised, source=tmp_path / "cell.yaml"), jerk_limited=False)
    message = str(err.value)
    assert "surface die" in message and "link" in message and "segments[" in message, message


def test_a_move_swept_through_an_obstacle_is_refused_or_replanned_around_it(tmp_path):
    wall = """\
obstacles:
  wall: {type: box, size: [0.1 m, 0.6 m, 1.2 m], pose: {position: [1.0 m, -0.6 m, 0.9 m], rpy: [0 deg, 0 deg, 0 deg]}}
"""
    sweep = """\
  - {type: move, name: swing, to: {joints: [-70 deg, 0 deg, 0 deg, 0 deg, 90 deg, 0 deg]}}
"""
    sc = _scenario(tmp_path, wall, sweep)
    plain = fp.plan(sc, jerk_limited=False, check_collisions=False)
    assert plain.clearance is None
    allowed = fp.plan(sc, jerk_limited=False, allow_collisions=True)
    try:
        plan = fp.plan(sc, jerk_limited=False)
    except ScenarioError as err:  # no re-planner, or it found no way around
        message = str(err)
        assert "segments[0]" in message and "segment 'swing' at t = " in message and "obstacle wall" in message
        assert "penetration" in message and "mm" in message
        assert not allowed.clearance.collision_free
        return
    assert plan.clearance.collision_free  # re-planned around the wall
    assert plan.summary()["collision"]["collision_free"]


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_shipped_scenarios_are_collision_free_with_their_clearance(path):
    plan = fp.plan(path)  # raises if not (as shipped: jerk-limited; without, press tending's stops hit the ram)
    summary = plan.summary()
    assert summary["collision"]["collision_free"]
    assert summary["collision"]["min_clearance_m"] >= plan.scenario.clearance
    assert all(s["clearance"]["min_clearance_m"] >= plan.scenario.clearance for s in summary["segments"])
    assert plan.scenario.obstacles  # the cell is modelled
