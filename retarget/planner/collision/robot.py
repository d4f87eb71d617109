"""Robot collision spheres and the TCP, with Jacobians, by vectorised numpy FK over knots.

Every sphere is fixed in one DH frame: the base (link0), link1..link7, or link7 for the hand
and fingers (whose offsets from link7 are read once from the MuJoCo model at a chosen finger
opening). A carried object's spheres are extra spheres fixed to link7, in a fixed-capacity
slot, so the arrays keep their shape whether or not something is attached.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from demobridge_env.robot.kinematics import T_FLANGE_TCP, dh_link_frames
from demobridge_env.robot.panda import SphereTable, load_panda_model, load_sphere_table
from demobridge_env.scene.meshes import CACHE_ENV_VAR

# Links whose spheres may touch: neighbours in the chain, and everything from link5 on
# (the wrist, hand and fingers are packed too tightly for sphere self-checks to be meaningful).
_CHAIN = ("link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand")
_WRIST = {"link5", "link6", "link7", "hand", *pc.FINGER_BODY_NAMES}
SELF_PAIR_SAMPLES = 3000
SELF_PAIR_REACH_M = 0.05
_SELF_PAIR_CACHE: dict[tuple[bytes, bytes], NDArray[np.intp]] = {}


def _cached_on_disk(
    key: tuple[bytes, bytes], compute: Callable[[], NDArray[np.intp]]
) -> NDArray[np.intp]:
    """The self pairs for a sphere table, from ``$DEMOBRIDGE_CACHE/self_pairs`` (default
    ``~/.cache/demobridge``) when a previous process computed them (a few seconds for 200
    spheres). A missing, unreadable or unwritable cache only costs the computation."""
    digest = hashlib.sha256(
        b"".join(key) + repr((SELF_PAIR_SAMPLES, SELF_PAIR_REACH_M, _CHAIN)).encode()
    ).hexdigest()[:24]
    root = os.environ.get(CACHE_ENV_VAR)
    base = Path(root).expanduser() if root else Path.home() / ".cache" / "demobridge"
    path = base / "self_pairs" / f"{digest}.npy"
    try:
        pairs = np.load(path, allow_pickle=False)
        if pairs.ndim == 2 and pairs.shape[1] == 2 and pairs.dtype.kind == "i":
            return pairs.astype(np.intp)
    except (OSError, ValueError):
        pass
    pairs = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".npy", delete=False) as f:
            np.save(f, pairs)
        os.replace(f.name, path)
    except OSError:
        pass
    return pairs


def _link_index(body: str) -> int:
    """The DH frame a body is fixed to: 0 base, 1..7 link1..7 (hand and fingers: 7)."""
    if body == "link0":
        return 0
    if body.startswith("link"):
        return int(body[4:])
    return 7


@dataclass(frozen=True)
class SphereState:
    """Sphere centres and their Jacobians at a batch of configurations."""

    centers: NDArray[np.float64]  # (T, S, 3) world frame
    jacobians: NDArray[np.float64]  # (T, S, 3, 7) d centre / d q
    radii: NDArray[np.float64]  # (S,)
    index: NDArray[np.intp]  # (S,) slot of each live sphere in RobotSpheres


class RobotSpheres:
    """The Panda's sphere model plus an attachment slot of ``attach_capacity`` spheres."""

    def __init__(
        self,
        T_world_base: Pose,
        table: SphereTable | None = None,
        finger_opening_m: float = pc.GRIPPER_MAX_OPENING_M,
        attach_capacity: int = 128,
    ) -> None:
        self.table = table or load_sphere_table()
        self.T_world_base = T_world_base.as_matrix()
        self.n_robot = len(self.table)
        self.attach_capacity = attach_capacity
        self.size = self.n_robot + attach_capacity
        self.body_names = (*self.table.body_names, *(["attached"] * attach_capacity))

        self.parent = np.array(
            [_link_index(b) for b in self.table.body_names] + [7] * attach_capacity
        )
        self._opening_cache: dict[float, NDArray[np.float64]] = {}
        self.finger_opening_m = finger_opening_m
        self._robot_local = self._centers_in_parent_frames(finger_opening_m)
        self._local = np.zeros((self.size, 3))
        self._local[: self.n_robot] = self._robot_local
        self.radii = np.zeros(self.size)
        self.radii[: self.n_robot] = self.table.radii
        self.active = np.zeros(self.size, dtype=bool)
        self.active[: self.n_robot] = True
        self.version = 0  # bumped by every change of the live spheres (compiled-check caches)
        # Joint j moves sphere s iff j < parent[s] (joint j+1 drives link j+1).
        self.moves = np.arange(7)[None, :] < self.parent[:, None]  # (S, 7)
        # Robot spheres come first and are always live, so these indices hold in SphereState.
        key = (self.table.centers_local.tobytes(), self.table.radii.tobytes())
        if key not in _SELF_PAIR_CACHE:
            _SELF_PAIR_CACHE[key] = _cached_on_disk(key, self._self_collision_pairs)
        self.self_pairs = _SELF_PAIR_CACHE[key]

    def _centers_in_parent_frames(self, finger_opening_m: float) -> NDArray[np.float64]:
        """Each robot sphere's centre in its DH parent frame, from the MJCF at q = 0."""
        key = round(float(finger_opening_m), 6)
        if key not in self._opening_cache:
            self._opening_cache[key] = self._compute_local(finger_opening_m)
        return self._opening_cache[key]

    def _compute_local(self, finger_opening_m: float) -> NDArray[np.float64]:
        model = load_panda_model()
        data = mujoco.MjData(model)
        for name in pc.FINGER_JOINT_NAMES:
            data.qpos[model.joint(name).qposadr[0]] = finger_opening_m / 2
        mujoco.mj_kinematics(model, data)
        link_frame = {}
        for body in self.table.body_order:
            frame_body = body if _link_index(body) < 7 or body == "link7" else "link7"
            bid, fid = model.body(body).id, model.body(frame_body).id
            R_f, p_f = data.xmat[fid].reshape(3, 3), data.xpos[fid]
            R_b, p_b = data.xmat[bid].reshape(3, 3), data.xpos[bid]
            link_frame[body] = (R_f.T @ R_b, R_f.T @ (p_b - p_f))
        out = np.empty((self.n_robot, 3))
        for i, (body, c) in enumerate(
            zip(self.table.body_names, self.table.centers_local, strict=True)
        ):
            R, p = link_frame[body]
            out[i] = R @ c + p
        return out

    def _self_collision_pairs(self) -> NDArray[np.intp]:
        """(P, 2) robot sphere pairs on links at least two apart that can come close.

        As MoveIt's setup assistant does, pairs that never come within
        ``SELF_PAIR_REACH_M`` over many random configurations are dropped as "never in
        collision"; this keeps the per-knot candidate count small.
        """
        names = self.table.body_names
        order = {b: i for i, b in enumerate(_CHAIN)}
        pairs = []
        for a in range(self.n_robot):
            for b in range(a + 1, self.n_robot):
                na, nb = names[a], names[b]
                if na in _WRIST and nb in _WRIST:
                    continue
                if abs(order.get(na, len(_CHAIN)) - order.get(nb, len(_CHAIN))) >= 2:
                    pairs.append((a, b))
        candidates = np.array(pairs, dtype=np.intp).reshape(-1, 2)
        rng = np.random.default_rng(0)
        q = rng.uniform(pc.Q_MIN, pc.Q_MAX, size=(SELF_PAIR_SAMPLES, 7))
        closest = np.full(len(candidates), np.inf)
        reach = self.table.radii[candidates[:, 0]] + self.table.radii[candidates[:, 1]]
        for start in range(0, SELF_PAIR_SAMPLES, 100):  # chunks: bounded memory
            c = self.evaluate(q[start : start + 100], with_jacobians=False).centers
            d = np.linalg.norm(c[:, candidates[:, 0]] - c[:, candidates[:, 1]], axis=-1)
            closest = np.minimum(closest, d.min(axis=0) - reach)
        return candidates[closest < SELF_PAIR_REACH_M]

    def set_finger_opening(self, opening_m: float) -> None:
        """Move the finger spheres to a gripper opening (0..80 mm)."""
        if opening_m != self.finger_opening_m:
            self.version += 1
            self.finger_opening_m = opening_m
            self._local[: self.n_robot] = self._centers_in_parent_frames(opening_m)

    # ------------------------------------------------------------------ attachment
    def attach(self, centers_tcp: NDArray[np.float64], radii: NDArray[np.float64]) -> None:
        """Fix object spheres (centres in the TCP frame) to the hand."""
        n = len(radii)
        if n > self.attach_capacity:
            raise ValueError(
                f"{n} object spheres exceed the attachment capacity {self.attach_capacity}"
            )
        T_link7_tcp = _T_LINK7_TCP
        local = centers_tcp @ T_link7_tcp[:3, :3].T + T_link7_tcp[:3, 3]
        self.detach()
        self.version += 1
        self._local[self.n_robot : self.n_robot + n] = local
        self.radii[self.n_robot : self.n_robot + n] = radii
        self.active[self.n_robot : self.n_robot + n] = True

    def detach(self) -> None:
        self.version += 1
        self._local[self.n_robot :] = 0.0
        self.radii[self.n_robot :] = 0.0
        self.active[self.n_robot :] = False

    def live(self) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]:
        """The live spheres: slot indices, centres in their parent frames, radii."""
        idx = np.flatnonzero(self.active)
        return idx, self._local[idx], self.radii[idx]

    @property
    def attached(self) -> bool:
        return bool(self.active[self.n_robot :].any())

    # ------------------------------------------------------------------ kinematics
    def frames(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """World frames of the base, link1..7 and the flange, ``(T, 9, 4, 4)``."""
        dh = dh_link_frames(q)  # (T, 8, 4, 4) in the base frame
        T = dh.shape[0]
        out = np.empty((T, 9, 4, 4))
        out[:, 0] = self.T_world_base
        out[:, 1:] = self.T_world_base @ dh
        return out

    def evaluate(self, q: NDArray[np.float64], with_jacobians: bool = True) -> SphereState:
        """Centres (and Jacobians) of the live spheres at ``q`` of shape ``(T, 7)``.

        Empty attachment slots are left out, so ``S`` is the robot's spheres plus the carried
        object's; ``SphereState.index`` maps back to slots.
        """
        q = np.atleast_2d(q)
        live = np.flatnonzero(self.active)
        parent = self.parent[live]
        F = self.frames(q)
        parent_frames = F[:, parent]  # (T, S, 4, 4)
        centers = np.einsum("tsij,sj->tsi", parent_frames[..., :3, :3], self._local[live])
        centers += parent_frames[..., :3, 3]
        radii = self.radii[live]
        if not with_jacobians:
            return SphereState(centers, np.empty((0,)), radii, live)
        axes = F[:, 1:8, :3, 2]  # (T, 7, 3): joint j+1 rotates about link j+1's z
        origins = F[:, 1:8, :3, 3]  # (T, 7, 3)
        lever = centers[:, :, None, :] - origins[:, None, :, :]  # (T, S, 7, 3)
        cols = np.cross(np.broadcast_to(axes[:, None], lever.shape), lever)
        cols *= self.moves[live][None, :, :, None]
        return SphereState(centers, cols.transpose(0, 1, 3, 2), radii, live)

    def tcp(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World TCP frames ``(T, 4, 4)`` and Jacobians ``(T, 6, 7)`` (linear rows, angular)."""
        q = np.atleast_2d(q)
        F = self.frames(q)
        T_tcp = F[:, 8] @ T_FLANGE_TCP
        axes = F[:, 1:8, :3, 2]
        lever = T_tcp[:, None, :3, 3] - F[:, 1:8, :3, 3]
        J = np.empty((q.shape[0], 6, 7))
        J[:, :3] = np.cross(axes, lever).transpose(0, 2, 1)
        J[:, 3:] = axes.transpose(0, 2, 1)
        return T_tcp, J


# The TCP in link7's frame: the flange offset, then the hand's yaw and the TCP depth.
_T_LINK7_FLANGE = np.eye(4)
_T_LINK7_FLANGE[2, 3] = pc.DH_D[-1]
_T_LINK7_TCP = _T_LINK7_FLANGE @ T_FLANGE_TCP
