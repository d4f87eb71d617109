"""Independent collision audit of a joint trajectory with MuJoCo's exact geometry.

The audit never looks at the planner's spheres: it builds a MuJoCo model of the Panda, the
obstacles as exact primitives, the table top, and any carried object as exact geoms fixed in
the hand, then checks dense interpolations (32 substeps per knot interval by default) with
``mj_collision``.

The robot's shape is either our MJCF's capsules and boxes or, given ``robot_meshes``,
Franka's own collision meshes (``link0..7.obj``, ``hand.obj``, ``finger.obj``, the ones the
MoveIt/robowflex ``panda.urdf`` places) on the same bodies: our body frames equal the URDF's
link frames (tests/retarget/test_audit.py checks the FK), so each mesh goes on its body as is.
MuJoCo collides a mesh by its convex hull. Nine of the ten meshes are convex to within
0.1 % of volume; link6 is not (its hull is 6 % larger), so there the audit is conservative.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import MeshLoadError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc

TABLE_HALF_THICKNESS_M = 0.02
AUDIT_SUBSTEPS = 32
PENETRATION_TOLERANCE_M = 0.002
COLLISION_GROUP = 3
# Franka's collision mesh of each body of our MJCF; the right finger's frame is the URDF's
# turned by pi about z, as is the URDF's mesh origin there, so both fingers take the mesh as is.
FRANKA_MESH_FILES: dict[str, str] = {
    **{f"link{i}": f"link{i}.obj" for i in range(pc.NUM_JOINTS + 1)},
    "hand": "hand.obj",
    **{finger: "finger.obj" for finger in pc.FINGER_BODY_NAMES},
}


@dataclass(frozen=True)
class Primitive:
    """An exact obstacle or object shape: a MuJoCo geom type, its size and world pose."""

    kind: str  # "sphere", "box", "cylinder", "capsule"
    size: tuple[float, ...]
    pose: Pose


@dataclass(frozen=True)
class AuditResult:
    max_penetration_m: float  # deepest robot/carried-object penetration into the world
    max_self_penetration_m: float  # deepest penetration between robot links
    worst_configuration: NDArray[np.float64] | None

    def collides(self, tolerance_m: float = PENETRATION_TOLERANCE_M) -> bool:
        return self.max_penetration_m > tolerance_m


def use_franka_meshes(spec: mujoco.MjSpec, mesh_dir: Path) -> None:
    """Replace the robot's collision geoms in ``spec`` by Franka's meshes from ``mesh_dir``."""
    mesh_dir = Path(mesh_dir).resolve()  # MuJoCo resolves relative paths from the MJCF
    files = sorted(set(FRANKA_MESH_FILES.values()))
    missing = [f for f in files if not (mesh_dir / f).is_file()]
    if missing:
        raise MeshLoadError(
            f"robot mesh folder {mesh_dir} lacks {missing}; it must hold Franka's collision "
            f"meshes {files} (for example ../shared/data/panda_collision)"
        )
    for file in files:
        spec.add_mesh(name=f"franka_{Path(file).stem}", file=str(mesh_dir / file))
    for body_name, file in FRANKA_MESH_FILES.items():
        body = spec.body(body_name)
        for geom in list(body.geoms):
            if geom.group == COLLISION_GROUP:
                spec.delete(geom)
        body.add_geom(
            name=f"franka_{body_name}",
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=f"franka_{Path(file).stem}",
            contype=1,
            conaffinity=1,
            group=COLLISION_GROUP,
        )


class CollisionAudit:
    def __init__(
        self,
        obstacles: list[Primitive],
        T_world_base: Pose,
        table_z: float | None = 0.0,
        carried: list[Primitive] | None = None,
        finger_opening_m: float = pc.GRIPPER_MAX_OPENING_M,
        robot_meshes: Path | None = None,
    ) -> None:
        """``carried`` primitives are posed in the TCP frame.

        ``robot_meshes`` is a folder of Franka's collision meshes (``FRANKA_MESH_FILES``) to
        audit the robot with; ``None`` keeps our MJCF's capsules and boxes.
        ``finger_opening_m`` is the distance between the finger frames (twice the finger
        joint); it may exceed the hardware's 80 mm where a benchmark's robot model does.
        """
        spec = mujoco.MjSpec.from_file(str(pc.PANDA_XML))
        for key in list(spec.keys):
            spec.delete(key)
        if robot_meshes is not None:
            use_franka_meshes(spec, robot_meshes)
        base = spec.body("link0")
        base.pos, base.quat = T_world_base.position, T_world_base.quat_wxyz
        world = spec.worldbody
        geom_type = {
            "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
            "box": mujoco.mjtGeom.mjGEOM_BOX,
            "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
            "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
        }

        def add(body: mujoco.MjsBody, prim: Primitive, pose: Pose, name: str) -> None:
            size = np.zeros(3)
            size[: len(prim.size)] = prim.size
            body.add_geom(
                name=name,
                type=geom_type[prim.kind],
                size=size,
                pos=pose.position,
                quat=pose.quat_wxyz,
                contype=1,
                conaffinity=1,
                group=COLLISION_GROUP,
            )

        for i, prim in enumerate(obstacles):
            add(world, prim, prim.pose, f"audit_obstacle_{i}")
        if table_z is not None:
            table = Primitive(
                "box",
                (3.0, 3.0, TABLE_HALF_THICKNESS_M),
                Pose(np.array([0.0, 0.0, table_z - TABLE_HALF_THICKNESS_M])),
            )
            add(world, table, table.pose, "audit_table")
        hand = spec.body("hand")
        T_hand_tcp = Pose(np.array([0.0, 0.0, pc.FLANGE_TO_TCP_M]))
        for i, prim in enumerate(carried or []):
            add(hand, prim, T_hand_tcp @ prim.pose, f"audit_carried_{i}")
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm_qpos = np.array([m.joint(n).qposadr[0] for n in pc.JOINT_NAMES])
        self._finger_qpos = np.array([m.joint(n).qposadr[0] for n in pc.FINGER_JOINT_NAMES])
        names = [m.geom(i).name for i in range(m.ngeom)]
        self._world_geom = np.array(
            [n.startswith(("audit_obstacle_", "audit_table")) for n in names]
        )
        self._carried_geom = np.array([n.startswith("audit_carried_") for n in names])
        self._robot_geom = (
            (m.geom_group == COLLISION_GROUP) & ~self._world_geom & ~self._carried_geom
        )
        self.finger_opening_m = finger_opening_m

    def check(self, q_traj: NDArray[np.float64], substeps: int = AUDIT_SUBSTEPS) -> AuditResult:
        """Audit the piecewise-linear joint path through the knots of ``q_traj (T, 7)``."""
        q = np.asarray(q_traj, dtype=np.float64)
        s = np.linspace(0.0, 1.0, substeps + 1)[:-1]
        dense = (q[:-1, None] + s[None, :, None] * np.diff(q, axis=0)[:, None]).reshape(-1, 7)
        dense = np.concatenate([dense, q[-1:]])
        worst, worst_self, worst_q = 0.0, 0.0, None
        m, d = self.model, self.data
        for config in dense:
            d.qpos[self._arm_qpos] = config
            d.qpos[self._finger_qpos] = self.finger_opening_m / 2
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            n = d.ncon
            if n == 0:
                continue
            g1, g2 = d.contact.geom[:n, 0], d.contact.geom[:n, 1]
            depth = -d.contact.dist[:n]
            moving = self._robot_geom | self._carried_geom
            world_hit = (moving[g1] & self._world_geom[g2]) | (moving[g2] & self._world_geom[g1])
            self_hit = self._robot_geom[g1] & self._robot_geom[g2]
            if np.any(world_hit) and depth[world_hit].max() > worst:
                worst = float(depth[world_hit].max())
                worst_q = config.copy()
            if np.any(self_hit):
                worst_self = max(worst_self, float(depth[self_hit].max()))
        return AuditResult(worst, worst_self, worst_q)
