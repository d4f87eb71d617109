"""Read-only queries over a compiled scene's live physics state, used by success predicates."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.scene.compiler import CompiledScene


class SceneView:
    """Object poses, velocities, contacts and the gripper, by name."""

    def __init__(self, compiled: CompiledScene, data: mujoco.MjData) -> None:
        self.compiled = compiled
        self.model = compiled.model
        self.data = data
        self._tcp_site = self.model.site(pc.TCP_SITE).id
        self._finger_bodies = np.array([self.model.body(n).id for n in pc.FINGER_BODY_NAMES])
        self._finger_qpos = np.array(
            [self.model.jnt_qposadr[self.model.joint(n).id] for n in pc.FINGER_JOINT_NAMES]
        )

    def _body_id(self, name: str) -> int:
        try:
            return self.compiled.object_body_ids[name]
        except KeyError:
            names = ", ".join(self.compiled.object_body_ids) or "(none)"
            raise DemoBridgeError(f"no object {name!r} in the scene; objects: {names}") from None

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def object_position(self, name: str) -> NDArray[np.float64]:
        """World position of the object's frame (cheaper than ``object_pose``)."""
        return self.data.xpos[self._body_id(name)].copy()

    def object_pose(self, name: str) -> Pose:
        body = self._body_id(name)
        return Pose(self.data.xpos[body].copy(), self.data.xquat[body].copy())

    def object_z_axis(self, name: str) -> NDArray[np.float64]:
        """The object's local +z axis in the world frame."""
        return self.data.xmat[self._body_id(name)].reshape(3, 3)[:, 2].copy()

    def object_speed(self, name: str) -> tuple[float, float]:
        """(linear m/s, angular rad/s) speed of the object's body origin, world frame."""
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(
            self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self._body_id(name), vel, 0
        )
        return float(np.linalg.norm(vel[3:])), float(np.linalg.norm(vel[:3]))

    def tcp_pose(self) -> Pose:
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, self.data.site_xmat[self._tcp_site])
        return Pose(self.data.site_xpos[self._tcp_site].copy(), quat)

    def gripper_opening_m(self) -> float:
        return float(np.sum(self.data.qpos[self._finger_qpos]))

    def contact_bodies(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The two bodies of every active contact, as arrays of body ids."""
        n = self.data.ncon
        geom = self.data.contact.geom[:n]
        return self.model.geom_bodyid[geom[:, 0]], self.model.geom_bodyid[geom[:, 1]]

    def in_contact(self, name_a: str, name_b: str) -> bool:
        """Whether any geom of object ``name_a`` touches any geom of object ``name_b``."""
        a, b = self._body_id(name_a), self._body_id(name_b)
        b1, b2 = self.contact_bodies()
        return bool(np.any(((b1 == a) & (b2 == b)) | ((b1 == b) & (b2 == a))))

    def fingers_touch(self, name: str) -> bool:
        """Whether either finger touches the object."""
        obj = self._body_id(name)
        b1, b2 = self.contact_bodies()
        fingers = self._finger_bodies
        return bool(
            np.any(((b1 == obj) & np.isin(b2, fingers)) | ((b2 == obj) & np.isin(b1, fingers)))
        )

    def is_grasped(self, name: str) -> bool:
        """Both fingers touch the object."""
        obj = self._body_id(name)
        b1, b2 = self.contact_bodies()
        other = np.concatenate([b2[b1 == obj], b1[b2 == obj]])
        return bool(all(np.any(other == f) for f in self._finger_bodies))
