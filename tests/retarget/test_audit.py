"""The collision audit with Franka's own collision meshes, and their placement on our bodies."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from demobridge_env.errors import MeshLoadError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.panda import load_panda_model
from retarget.planner.audit import FRANKA_MESH_FILES, CollisionAudit, Primitive

URDF_LINK = {
    **{f"link{i}": f"panda_link{i}" for i in range(8)},
    "hand": "panda_hand",
    "left_finger": "panda_leftfinger",
    "right_finger": "panda_rightfinger",
}
MBM_FINGER_JOINT_M = 0.065  # every MBM start state, and the URDF's fixed finger offset


@pytest.fixture(scope="module")
def mesh_dir(shared_data: Path) -> Path:
    folder = shared_data / "panda_collision"
    if not (folder / "panda.urdf").is_file():
        pytest.skip(f"Franka collision meshes not found at {folder}")
    return folder


def _urdf_fk(urdf: Path) -> dict[str, tuple[str, NDArray[np.float64], str, NDArray[np.float64]]]:
    """child link -> (parent link, joint origin 4x4, joint type, axis), from the URDF."""
    joints = {}
    for joint in ET.parse(urdf).getroot().findall("joint"):
        origin = joint.find("origin")
        assert origin is not None
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler(
            "xyz", [float(v) for v in origin.get("rpy", "0 0 0").split()]
        ).as_matrix()
        T[:3, 3] = [float(v) for v in origin.get("xyz", "0 0 0").split()]
        axis = joint.find("axis")
        xyz = axis.get("xyz", "0 0 1") if axis is not None else "0 0 1"
        child, parent = joint.find("child"), joint.find("parent")
        assert child is not None and parent is not None
        joints[child.get("link", "")] = (
            parent.get("link", ""),
            T,
            joint.get("type", ""),
            np.array([float(v) for v in xyz.split()]),
        )
    return joints


def _link_pose(joints: dict, link: str, q: NDArray[np.float64]) -> NDArray[np.float64]:
    if link not in joints:
        return np.eye(4)
    parent, T, kind, axis = joints[link]
    T_world_link = _link_pose(joints, parent, q) @ T
    if kind == "revolute":
        k = int(parent[-1]) if parent.startswith("panda_link") else 0  # joint k+1 moves link k+1
        R = np.eye(4)
        R[:3, :3] = Rotation.from_rotvec(axis * q[k]).as_matrix()
        T_world_link = T_world_link @ R
    return T_world_link


def test_mjcf_body_frames_equal_the_urdf_link_frames(mesh_dir: Path) -> None:
    joints = _urdf_fk(mesh_dir / "panda.urdf")
    model = load_panda_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    # Our right finger is the URDF's turned by pi about z (its mesh origin has the same turn).
    flip = {"right_finger": np.diag([-1.0, -1.0, 1.0, 1.0])}
    for _ in range(20):
        q = rng.uniform(pc.Q_MIN, pc.Q_MAX)
        data.qpos[:7] = q
        data.qpos[7:9] = MBM_FINGER_JOINT_M  # the URDF fixes the fingers there
        mujoco.mj_kinematics(model, data)
        for body, link in URDF_LINK.items():
            T = _link_pose(joints, link, q) @ flip.get(body, np.eye(4))
            b = model.body(body).id
            np.testing.assert_allclose(data.xpos[b], T[:3, 3], atol=1e-9, err_msg=body)
            np.testing.assert_allclose(data.xmat[b].reshape(3, 3), T[:3, :3], atol=1e-9)


def _hand_side_point(q: NDArray[np.float64], mesh_dir: Path) -> tuple[NDArray, NDArray]:
    """The world point of the hand mesh farthest along the hand's -y axis, and that axis."""
    model = load_panda_model()
    data = mujoco.MjData(model)
    data.qpos[:7] = q
    mujoco.mj_kinematics(model, data)
    b = model.body("hand").id
    R = data.xmat[b].reshape(3, 3)
    vertices = trimesh.load(mesh_dir / "hand.obj", force="mesh").vertices
    tip = vertices[np.argmin(vertices[:, 1])]
    return data.xpos[b] + R @ tip, -R[:, 1]


@pytest.mark.parametrize(("gap_m", "hits"), [(-0.002, True), (0.01, False)])
def test_mesh_audit_detects_a_sphere_touching_the_hand_mesh_only(
    mesh_dir: Path, gap_m: float, hits: bool
) -> None:
    q = pc.Q_HOME
    point, outward = _hand_side_point(q, mesh_dir)
    radius = 0.03
    ball = Primitive("sphere", (radius,), Pose(point + outward * (radius + gap_m)))
    result = CollisionAudit([ball], Pose(), table_z=None, robot_meshes=mesh_dir).check(q[None])
    assert result.collides(0.0) is hits
    if hits:
        assert result.max_penetration_m == pytest.approx(-gap_m, abs=5e-4)


def test_mesh_audit_sees_the_mesh_where_the_capsule_model_is_smaller(mesh_dir: Path) -> None:
    # The hand mesh reaches 104 mm along -y, the MJCF's hand box 100 mm: a ball 2 mm into the
    # mesh is clear of the box.
    q = pc.Q_HOME
    point, outward = _hand_side_point(q, mesh_dir)
    ball = Primitive("sphere", (0.03,), Pose(point + outward * 0.028))
    assert (
        CollisionAudit([ball], Pose(), table_z=None, robot_meshes=mesh_dir)
        .check(q[None])
        .collides(0.0)
    )
    assert not CollisionAudit([ball], Pose(), table_z=None).check(q[None]).collides(0.0)


def test_mesh_audit_finger_opening_moves_the_finger_meshes(mesh_dir: Path) -> None:
    # A ball at the TCP, between the finger pads: clear at MBM's 130 mm finger spread, hit at 20 mm.
    model = load_panda_model()
    data = mujoco.MjData(model)
    data.qpos[:7] = pc.Q_HOME
    mujoco.mj_kinematics(model, data)
    tcp = data.site_xpos[model.site(pc.TCP_SITE).id]
    post = Primitive("sphere", (0.02,), Pose(tcp))
    for opening, hits in [(2 * MBM_FINGER_JOINT_M, False), (0.02, True)]:
        audit = CollisionAudit(
            [post], Pose(), table_z=None, finger_opening_m=opening, robot_meshes=mesh_dir
        )
        assert audit.check(pc.Q_HOME[None]).collides(0.0) is hits, opening


def test_mesh_audit_reports_a_missing_mesh_folder(tmp_path: Path) -> None:
    (tmp_path / "link0.obj").write_text("v 0 0 0\n")
    with pytest.raises(MeshLoadError, match=r"finger\.obj"):
        CollisionAudit([], Pose(), robot_meshes=tmp_path)


def test_franka_meshes_are_convex_but_link6(mesh_dir: Path) -> None:
    # MuJoCo collides a mesh by its convex hull; that is exact where the mesh is convex.
    for file in sorted(set(FRANKA_MESH_FILES.values())):
        mesh = trimesh.load(mesh_dir / file, force="mesh")
        mesh.merge_vertices()
        ratio = mesh.volume / mesh.convex_hull.volume
        assert ratio > (0.9 if file == "link6.obj" else 0.998), (file, ratio)
