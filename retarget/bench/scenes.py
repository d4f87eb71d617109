"""Synthetic cluttered scenes for the planner benchmark, feasible by construction.

For each (seed, index): a reachable terminal grasp pose; a target object between the
fingers there (a cuboid or a cylinder whose short side is 60 mm across the fingers and whose
long side exceeds the 80 mm opening), approximated by 100 spheres of 4 mm; a witness
trajectory built in reverse (retreat from the grasp, then collision-free motions through
waypoints sampled near the terminal pose until they cover enough space, then reversed);
and clutter spheres sampled only where they keep 5 cm from the robot's swept volume along
the witness. The ``attach`` split carries the object and also drops clutter within 5 cm of
the carried object's sweep. Everything is drawn from ``np.random.default_rng([seed, index])``,
so a scene is reproducible bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.robot import panda_constants as pc
from retarget.planner import (
    Clearances,
    CollisionAwareIk,
    CollisionModel,
    ObjectSpheres,
    PlannerConfig,
    RobotSpheres,
    Router,
    WorldPool,
    resample_path,
)

Split = Literal["base", "attach"]
SPLITS: tuple[str, ...] = ("base", "attach")
SHORT_SIDE_M = 0.06
OBJECT_SPHERES = 100
OBJECT_SPHERE_RADIUS_M = 0.004
CLUTTER_KEEP_OUT_M = 0.05
CLUTTER_CANDIDATES = 900
CLUTTER_MAX = 120
CLUTTER_RADIUS_M = (0.015, 0.035)
CLUTTER_LO = np.array([0.05, -0.65, 0.0])
CLUTTER_HI = np.array([0.85, 0.65, 0.75])
WAYPOINT_LO = np.array([0.25, -0.45, 0.15])
WAYPOINT_HI = np.array([0.7, 0.45, 0.55])
RETREAT_M = 0.10
COVERAGE_M = 0.35  # the waypoints' bounding-box diagonal must reach this
MAX_ATTEMPTS = 40
WITNESS_POINTS = 160
PALM_GAP_M = 0.02  # the object's near face sits this far past the TCP toward the palm


@dataclass(frozen=True)
class TargetObject:
    kind: Literal["box", "cylinder"]
    size: tuple[float, ...]  # MuJoCo geom size in the object frame
    T_tcp_object: Pose
    sphere_centers: NDArray[np.float64]  # (100, 3) object frame
    sphere_radius_m: float = OBJECT_SPHERE_RADIUS_M


@dataclass(frozen=True)
class BenchScene:
    split: str
    seed: int
    index: int
    T_world_goal: Pose  # terminal TCP pose
    T_world_object: Pose  # the object where the witness ends
    target: TargetObject
    witness_q: NDArray[np.float64]  # (N, 7), start to terminal
    reference: NDArray[np.float64]  # (K, 7) TCP position + wxyz quaternion along the witness
    clutter_centers: NDArray[np.float64]  # (C, 3)
    clutter_radii: NDArray[np.float64]  # (C,)

    @property
    def q_start(self) -> NDArray[np.float64]:
        return self.witness_q[0]

    def world(self) -> WorldPool:
        """The planner's world: clutter (group 0) and the object as group ``target``."""
        obj = ObjectSpheres(
            self.target.sphere_centers,
            np.full(len(self.target.sphere_centers), self.target.sphere_radius_m),
            self.T_world_object,
        )
        return WorldPool.build(
            self.clutter_centers, self.clutter_radii, table_z=0.0, objects={"target": obj}
        )


def _rotation(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def _grasp_pose(rng: np.random.Generator) -> Pose:
    """A TCP pose approaching roughly downwards (up to 30 deg off vertical), any yaw."""
    position = rng.uniform([0.4, -0.3, 0.15], [0.65, 0.3, 0.35])
    yaw = rng.uniform(-np.pi / 2, np.pi / 2)
    R = _rotation(np.array([0.0, 0.0, 1.0]), yaw) @ np.diag([1.0, -1.0, -1.0])
    tilt_axis = np.append(rng.normal(size=2), 0.0)
    R = _rotation(tilt_axis, rng.uniform(0.0, np.deg2rad(30))) @ R
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, position
    return Pose.from_matrix(T)


def _surface_samples(rng: np.random.Generator, kind: str, size: tuple[float, ...]) -> NDArray:
    """100 sphere centres on the object's surface, pulled in by the sphere radius."""
    r = OBJECT_SPHERE_RADIUS_M
    n = OBJECT_SPHERES
    if kind == "box":
        half = np.array(size) - r
        areas = np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
        face = rng.choice(3, size=n, p=areas / areas.sum())
        pts = rng.uniform(-half, half, size=(n, 3))
        pts[np.arange(n), face] = rng.choice([-1.0, 1.0], size=n) * half[face]
        return pts
    radius, half_len = size[0] - r, size[1] - r
    side = 2 * np.pi * radius * 2 * half_len
    caps = 2 * np.pi * radius**2
    on_side = rng.uniform(size=n) < side / (side + caps)
    theta = rng.uniform(0, 2 * np.pi, n)
    rho = np.where(on_side, radius, radius * np.sqrt(rng.uniform(size=n)))
    z = np.where(
        on_side, rng.uniform(-half_len, half_len, n), rng.choice([-1.0, 1.0], n) * half_len
    )
    return np.stack([rho * np.cos(theta), rho * np.sin(theta), z], axis=1)


def _target_object(rng: np.random.Generator) -> TargetObject:
    long_side = rng.uniform(0.09, 0.13)
    if rng.uniform() < 0.5:
        depth = rng.uniform(0.06, 0.10)  # along the approach axis
        size: tuple[float, ...] = (long_side / 2, SHORT_SIDE_M / 2, depth / 2)
        T_tcp_object = Pose(np.array([0.0, 0.0, depth / 2 - PALM_GAP_M]))
        kind: Literal["box", "cylinder"] = "box"
    else:
        size = (SHORT_SIDE_M / 2, long_side / 2)  # the cylinder's axis along the TCP x axis
        quat = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])
        T_tcp_object = Pose(np.array([0.0, 0.0, SHORT_SIDE_M / 2 - PALM_GAP_M]), quat)
        kind = "cylinder"
    return TargetObject(kind, size, T_tcp_object, _surface_samples(rng, kind, size))


def _tcp_poses(robot: RobotSpheres, q: NDArray[np.float64]) -> NDArray[np.float64]:
    T, _ = robot.tcp(q)
    return np.stack([Pose.from_matrix(t).as_array() for t in T])


class SceneGenerator:
    """Builds benchmark scenes; holds one collision model and router for the witnesses."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig.load()
        self.robot = RobotSpheres(Pose())

    def generate(self, seed: int, index: int, split: str = "base") -> BenchScene:
        if split not in SPLITS:
            raise DemoBridgeError(f"split must be one of {SPLITS}, got {split!r}")
        rng = np.random.default_rng([seed, index])
        for _ in range(MAX_ATTEMPTS):
            scene = self._attempt(rng, seed, index, split)
            if scene is not None:
                return scene
        raise DemoBridgeError(f"no feasible scene for seed {seed}, index {index}")

    def _attempt(
        self, rng: np.random.Generator, seed: int, index: int, split: str
    ) -> BenchScene | None:
        cfg = self.config
        target = _target_object(rng)
        T_goal = _grasp_pose(rng)
        T_object = T_goal @ target.T_tcp_object
        if (T_object.transform_points(target.sphere_centers)[:, 2] < 0.01).any():
            return None
        obj = ObjectSpheres(
            target.sphere_centers, np.full(OBJECT_SPHERES, OBJECT_SPHERE_RADIUS_M), T_object
        )
        world = WorldPool.build(None, None, table_z=0.0, objects={"target": obj})
        self.robot.detach()
        model = CollisionModel(self.robot, world)
        ik = CollisionAwareIk(model, cfg)
        free = Clearances(
            cfg.clearance_m,
            cfg.table_standoff_m,
            taper_group=1,
            taper_m=np.array([cfg.grasp_clearance_m]),
        )
        seeds = [pc.Q_HOME, *rng.uniform(pc.Q_MIN, pc.Q_MAX, (4, 7))]
        seat = ik.seat(T_goal.as_matrix(), seeds, free)
        if seat is None or seat.position_error_m > 1e-3 or seat.orientation_error_rad > 1e-2:
            return None
        # Retreat straight back along the approach axis (the reversed witness's approach).
        approach = T_goal.rotation_matrix()[:, 2]
        path = [seat.q]
        q = seat.q
        for s in np.linspace(0.0, RETREAT_M, 11)[1:]:
            T = Pose(T_goal.position - s * approach, T_goal.quat_wxyz).as_matrix()
            q = ik.solve(q, T, free, max_iterations=10).q
            path.append(q)
        router = Router(model, cfg)
        clear = Clearances(cfg.clearance_m, cfg.table_standoff_m)
        waypoints = self._waypoints(rng, T_goal)
        for T_wp in waypoints:
            wp = ik.seat(T_wp.as_matrix(), [q, pc.Q_HOME], clear)
            if wp is None or wp.position_error_m > 5e-3:
                return None
            segment = router.rrt_connect(q, wp.q, clear, seed=int(rng.integers(1 << 30)))
            if segment is None:
                return None
            path.extend(segment[1:])
            q = wp.q
        witness = resample_path(np.array(path[::-1]), WITNESS_POINTS)
        return self._finish(rng, seed, index, split, target, T_goal, T_object, witness)

    def _waypoints(self, rng: np.random.Generator, T_goal: Pose) -> list[Pose]:
        """Waypoints near the terminal pose until their spread meets the coverage criterion."""
        points = [T_goal.position - RETREAT_M * T_goal.rotation_matrix()[:, 2]]
        poses: list[Pose] = []
        while len(poses) < 5:
            step = rng.normal(size=3)
            step *= rng.uniform(0.15, 0.3) / np.linalg.norm(step)
            p = np.clip(points[-1] + step, WAYPOINT_LO, WAYPOINT_HI)
            yaw = rng.uniform(-np.pi / 4, np.pi / 4)
            R = _rotation(np.array([0.0, 0.0, 1.0]), yaw) @ T_goal.rotation_matrix()
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, p
            poses.append(Pose.from_matrix(T))
            points.append(p)
            spread = np.ptp(np.array(points), axis=0)
            if np.linalg.norm(spread) >= COVERAGE_M and len(poses) >= 2:
                break
        return poses

    def _finish(
        self,
        rng: np.random.Generator,
        seed: int,
        index: int,
        split: str,
        target: TargetObject,
        T_goal: Pose,
        T_object: Pose,
        witness: NDArray[np.float64],
    ) -> BenchScene | None:
        dense = resample_path(witness, 4 * WITNESS_POINTS)
        sweep = self.robot.evaluate(dense, with_jacobians=False)
        swept_c = sweep.centers.reshape(-1, 3)
        swept_r = np.tile(sweep.radii, len(dense))
        T_tcp, _ = self.robot.tcp(dense)
        obj_local = target.T_tcp_object.transform_points(target.sphere_centers)
        carried = np.einsum("tij,kj->tki", T_tcp[:, :3, :3], obj_local) + T_tcp[:, None, :3, 3]
        if split == "attach" and carried[..., 2].min() < OBJECT_SPHERE_RADIUS_M + 0.005:
            return None  # the carried object would scrape the table
        centers = rng.uniform(CLUTTER_LO, CLUTTER_HI, size=(CLUTTER_CANDIDATES, 3))
        radii = rng.uniform(*CLUTTER_RADIUS_M, size=CLUTTER_CANDIDATES)
        keep = _far_from(centers, radii, swept_c, swept_r)
        keep &= _far_from(
            centers,
            radii,
            T_object.transform_points(target.sphere_centers),
            np.full(OBJECT_SPHERES, OBJECT_SPHERE_RADIUS_M),
        )
        keep &= centers[:, 2] >= radii  # resting on or above the table
        idx = np.flatnonzero(keep)[:CLUTTER_MAX]
        if split == "attach":  # the base scene's clutter, less what the carried object sweeps
            carried_r = np.full(carried.shape[0] * carried.shape[1], OBJECT_SPHERE_RADIUS_M)
            idx = idx[_far_from(centers[idx], radii[idx], carried.reshape(-1, 3), carried_r)]
        reference = _tcp_poses(self.robot, witness)
        return BenchScene(
            split,
            seed,
            index,
            T_goal,
            T_object,
            target,
            witness,
            reference,
            centers[idx],
            radii[idx],
        )


def _far_from(
    centers: NDArray, radii: NDArray, other_c: NDArray, other_r: NDArray
) -> NDArray[np.bool_]:
    """Which spheres keep CLUTTER_KEEP_OUT_M of surface distance from all the others."""
    from scipy.spatial import cKDTree

    tree = cKDTree(other_c)
    reach = CLUTTER_KEEP_OUT_M + radii.max() + other_r.max()
    ok = np.ones(len(centers), dtype=bool)
    for i, near in enumerate(tree.query_ball_point(centers, reach)):
        if near:
            gap = np.linalg.norm(other_c[near] - centers[i], axis=1) - radii[i] - other_r[near]
            ok[i] = bool(gap.min() >= CLUTTER_KEEP_OUT_M)
    return ok
