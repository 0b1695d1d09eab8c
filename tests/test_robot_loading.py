"""Loading robots: built-ins, URDF and MJCF files, and clear errors for bad files."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import ur5_urdf_path

import forgepath.robots as fr


def test_builtin_smec6_has_the_documented_interface(smec6):
    assert "smec6" in fr.builtin_names()
    assert isinstance(smec6.model, pin.Model)
    assert smec6.nq == 6
    assert smec6.model.existFrame(smec6.tool_frame)
    for name in ("position_min", "position_max", "velocity_max", "acceleration_max", "torque_rated", "torque_max"):
        assert getattr(smec6.limits, name).shape == (6,)


def test_ur5_urdf_gives_the_same_interface_with_limits_from_the_file(ur5):
    assert ur5.nq == 6
    assert ur5.tool_frame == "tool0"
    np.testing.assert_allclose(ur5.limits.torque_max, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(ur5.limits.velocity_max, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    assert ur5.drives is None


def test_generated_mjcf_loads_back_through_the_mjcf_loader(tmp_path, smec6):
    """The smec6 MJCF read by Pinocchio's MJCF parser is the same arm as its URDF."""
    path = tmp_path / "smec6.xml"
    path.write_text(smec6.mjcf)
    robot = fr.load(path, tool_frame="link6")
    assert robot.nq == 6
    q = np.array([0.3, -0.4, 0.5, 0.6, -0.7, 0.8])
    d1, d2 = smec6.model.createData(), robot.model.createData()
    pin.framesForwardKinematics(smec6.model, d1, q)
    pin.framesForwardKinematics(robot.model, d2, q)
    np.testing.assert_allclose(
        d1.oMf[smec6.model.getFrameId("link6")].homogeneous,
        d2.oMf[robot.model.getFrameId("link6")].homogeneous,
        atol=1e-12,
    )
    np.testing.assert_allclose(robot.model.armature, smec6.model.armature)


@pytest.mark.parametrize(
    "name,content,reason",
    [
        ("broken.urdf", "<robot name='x'><link name='a'></robot>", "malformed XML"),
        ("nojoint.urdf", "<robot name='x'><link name='a'/></robot>", "no movable joint"),
        (
            "fixed.urdf",
            "<robot name='x'><link name='a'/><link name='b'/>"
            "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint></robot>",
            "no movable joint",
        ),
        ("notrobot.urdf", "<mujoco/>", "not a URDF"),
        ("broken.xml", "<mujoco><worldbody>", "malformed XML"),
        (
            "nojoint.xml",
            "<mujoco><worldbody><body name='b'><geom size='0.1'/></body></worldbody></mujoco>",
            "no movable joint",
        ),
        ("notmjcf.xml", "<robot name='x'/>", "not an MJCF"),
        ("arm.step", "solid", "unknown robot file type"),
    ],
)
def test_bad_robot_files_raise_robot_error_naming_file_and_reason(tmp_path, name, content, reason):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(fr.RobotError) as info:
        fr.load(path)
    assert name in str(info.value)
    assert reason in str(info.value)


def test_missing_robot_file_names_the_file_and_the_builtins(tmp_path):
    with pytest.raises(fr.RobotError, match="no such robot file.*smec6"):
        fr.load(tmp_path / "missing.urdf")


def test_bad_parameter_file_names_the_key(tmp_path):
    import yaml

    spec = yaml.safe_load((fr.loader.DATA_DIR / "smec6.yaml").read_text())
    spec["drives"]["gear_ratio"] = [80, 80]
    path = tmp_path / "arm.yaml"
    path.write_text(yaml.safe_dump(spec))
    with pytest.raises(fr.RobotError, match="arm.yaml.*drives.gear_ratio has 2 entries"):
        fr.load(path)


def test_unknown_tool_frame_is_an_error():
    with pytest.raises(fr.RobotError, match="no frame named 'nose'"):
        fr.load(ur5_urdf_path(), tool_frame="nose")
