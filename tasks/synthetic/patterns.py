"""Seeded synthetic demos of the hand patterns that real tracks show, with their ground truth.

``pattern_demo(pattern, seed)`` scripts a human hand in a scene of its own (the common table,
the robot at the origin, mugs and cups from ``tasks.objects`` within the robot's reach):

- ``touchdowns``: one continuous hold with 2-4 set-downs on the table while held (some lift
  in place, some move on), then a placement elsewhere on the table;
- ``two_objects``: pick and place the mug, then pick and place the cup;
- ``regrasp``: pick and place the mug, let go and back off, grasp it again, place it again;
- ``out_of_reach``: a drink: the mug raised 0.9-0.95 m, tilted 95-105 deg towards the
  person and held, then set down on the table (the excursion is beyond the arm's reach);
- ``tilt130``: a pour: the cup tipped 120-130 deg over the mug's rim, then set down;
- ``hand_rests``: a pick and place whose hand rests on the object 1.5-3 s before it moves and
  after it stops;
- ``fps15`` / ``fps60`` / ``fps120`` / ``fps240``: a pick and place at that rate; for one seed
  the motion is the same at every rate (the other patterns run at 30 fps).

Every seed draws the hand size, the speed, the object poses and place spots, the grasp style
(side or top) and its approach yaw, and how long the closed hand rests on the object before
it moves and after it stops (0.6-1.3 s). With probability ``EXIT_PROBABILITY`` the hand then
leaves the view, about 1.3 m from the objects, and ``hand_valid`` is False from the first frame
it is ``VIEW_RADIUS_M`` from the table's centre. Place spots are upright on the table, inside
the robot's reach (``tasks.synthetic.layout``) and clear of the other objects.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from demobridge_env.demo import Demo
from demobridge_env.errors import DemoBridgeError
from demobridge_env.pose import Pose
from demobridge_env.scene.spec import SceneSpec
from tasks.synthetic import layout
from tasks.synthetic.demos import GraspStyle, grasp_wrist_pose, rest_wrist_pose
from tasks.synthetic.hand import HandModel
from tasks.synthetic.layout import CUP, MUG, ObjectKind, free_spot
from tasks.synthetic.motion import (
    HeldMove,
    PhaseDurations,
    PickPlaceScript,
    TrueHold,
    lifted,
    pick_sequence,
    place_moves,
    tilt_about,
)
from tasks.synthetic.noise import NoiseModel, apply_noise

PATTERNS = (
    "touchdowns", "two_objects", "regrasp", "out_of_reach", "fps120",
    "hand_rests", "tilt130", "fps15", "fps60", "fps240",
)  # fmt: skip
_RATES = {"fps15": 15.0, "fps60": 60.0, "fps120": 120.0, "fps240": 240.0}
EXIT_PROBABILITY = 0.8
VIEW_RADIUS_M = 1.0  # the hand is out of view this far from the table's centre
VIEW_CENTRE = np.array([0.5, 0.0, 0.0])
NOISE_SEED_TAG = 2


@dataclass(frozen=True)
class PatternDemo:
    pattern: str
    seed: int
    fps: float
    scene: SceneSpec  # the objects at the demo's initial poses
    demo: Demo  # as a single-view tracker sees it (the default ``NoiseModel``)
    clean: Demo
    holds: tuple[TrueHold, ...]  # in time order
    goal_poses: dict[str, Pose]  # where each moved object was left (upright on the table)


class _Scripter:
    """Builds the holds of one demo in order, keeping track of where every object stands."""

    def __init__(self, rng: np.random.Generator, kinds: dict[str, ObjectKind]) -> None:
        self.rng, self.kinds = rng, kinds
        self.hand = HandModel(scale=float(rng.uniform(0.92, 1.08)))
        self.scale = float(rng.uniform(0.85, 1.2))
        self.rest = rest_wrist_pose(np.array([0.85, -0.25, 0.22]) + rng.uniform(-0.04, 0.04, 3))
        self.poses: dict[str, Pose] = {}
        for name in kinds:  # mugs turned so that the handle is off the approach side
            yaw = np.pi / 2 + rng.uniform(-np.pi / 6, np.pi / 6) if kinds[name] is MUG else 0.0
            self.poses[name] = free_spot(rng, name, kinds, self.poses, float(yaw))
        self.initial = dict(self.poses)
        self.scripts: list[PickPlaceScript] = []

    def spot(self, name: str, min_move_m: float = 0.12) -> Pose:
        yaw = layout.yaw_of(self.poses[name])
        return free_spot(self.rng, name, self.kinds, self.poses, yaw, min_move_m)

    def carry(self, name: str, start: Pose, target: Pose) -> tuple[HeldMove, ...]:
        lift, arc = self.rng.uniform(0.10, 0.16), self.rng.uniform(0.03, 0.08)
        return place_moves(start, target, lift, arc, self.scale, above_m=0.10)

    def hold(
        self, name: str, moves: tuple[HeldMove, ...], rests_s: tuple[float, float],
        start: Pose | None = None,
    ) -> None:  # fmt: skip
        """One hold of ``name`` from ``start`` (default: where it stands); the closed hand
        rests on it for ``rests_s`` (before, after) seconds."""
        kind, rng = self.kinds[name], self.rng
        start = self.poses[name] if start is None else start
        yaw = np.pi + rng.uniform(-np.deg2rad(40.0), np.deg2rad(40.0))
        style: GraspStyle = "side" if rng.random() < 0.5 else "top"
        grasp = grasp_wrist_pose(self.hand, start, kind.height_m, kind.width_m, style,
                                 np.array([np.cos(yaw), np.sin(yaw)]))  # fmt: skip
        durations = PhaseDurations(return_s=1.4 / self.scale).scaled(self.scale)
        durations = PhaseDurations(
            **{**vars(durations), "close_s": rests_s[0], "release_s": rests_s[1]}
        )
        others = {n: p for n, p in self.poses.items() if n != name}
        self.scripts.append(
            PickPlaceScript(name, start, self.rest, grasp, kind.width_m, moves, durations,
                            static_objects=others)
        )  # fmt: skip
        self.poses[name] = moves[-1].T_world_object_end

    def rests(self, low_s: float = 0.6, high_s: float = 1.3) -> tuple[float, float]:
        return float(self.rng.uniform(low_s, high_s)), float(self.rng.uniform(low_s, high_s))


def _pick_place(s: _Scripter, rests: tuple[float, float] | None = None) -> None:
    start = s.poses["mug"]
    s.hold("mug", s.carry("mug", start, s.spot("mug")), rests or s.rests())


def _touchdowns(s: _Scripter) -> None:
    start = pose = s.poses["mug"]
    moves: list[HeldMove] = []
    for _ in range(int(s.rng.integers(2, 5))):
        if s.rng.random() < 0.4:  # lift in place and set it down again
            up = lifted(pose, s.rng.uniform(0.06, 0.15))
            moves += [HeldMove(0.6 * s.scale, up), HeldMove(0.7 * s.scale, pose)]
        else:
            target = s.spot("mug", 0.08)
            moves += s.carry("mug", pose, target)
            s.poses["mug"] = pose = target
        moves.append(HeldMove(float(s.rng.uniform(0.5, 1.8)), pose, resting=True))
    moves += s.carry("mug", pose, s.spot("mug"))
    s.hold("mug", tuple(moves), s.rests(), start)


def _two_objects(s: _Scripter) -> None:
    for name in ("mug", "cup"):
        s.hold(name, s.carry(name, s.poses[name], s.spot(name)), s.rests())


def _regrasp(s: _Scripter) -> None:
    _pick_place(s)
    _pick_place(s)


def _tip(
    s: _Scripter, start: Pose, lift_m: float, up: Pose, tilted: Pose,
    pivot: tuple[float, float, float], hold_s: float, target: Pose,
) -> tuple[HeldMove, ...]:  # fmt: skip
    """Lift, carry to ``up`` (upright), tip to ``tilted`` about ``pivot`` (object frame),
    stay there ``hold_s``, tip back, and set down on ``target``."""
    return (
        HeldMove(0.6 * s.scale, lifted(start, lift_m)),
        HeldMove(1.5 * s.scale, up, 0.04),
        HeldMove(1.0 * s.scale, tilted, 0.0, pivot),
        HeldMove(hold_s, tilted, 0.0, pivot),
        HeldMove(1.0 * s.scale, up, 0.0, pivot),
        HeldMove(1.6 * s.scale, lifted(target, 0.10), 0.03),
        HeldMove(0.7 * s.scale, target),
    )


def _drink(s: _Scripter) -> None:
    start, rng = s.poses["mug"], s.rng
    mouth_xyz = [rng.uniform(0.78, 0.9), 0.5 * start.position[1], rng.uniform(0.78, 0.86)]
    mouth = Pose(np.array(mouth_xyz), start.quat_wxyz)
    rim = (0.0, 0.0, MUG.height_m)  # towards the person (+x), about the rim's centre
    tilted = tilt_about(mouth, rim, np.array([0.0, 1.0, 0.0]), np.deg2rad(rng.uniform(95, 105)))
    lift_m, hold_s = rng.uniform(0.08, 0.12), float(rng.uniform(1.0, 2.0))
    s.hold("mug", _tip(s, start, lift_m, mouth, tilted, rim, hold_s, s.spot("mug", 0.0)), s.rests())


def _pour(s: _Scripter) -> None:
    start, mug, rng = s.poses["cup"], s.poses["mug"].position, s.rng
    to_mug = mug[:2] - start.position[:2]
    d = np.array([*to_mug / np.linalg.norm(to_mug), 0.0])
    # Upright, the near edge of its rim over the mug's mouth and its bottom 2 cm above the
    # mug's rim; tipped about that edge, all of it stays above the edge.
    R = start.rotation_matrix()
    lip = (*(layout.CUP_RADIUS_M * (R.T @ d))[:2], CUP.height_m)
    edge = mug + np.array([0.0, 0.0, MUG.height_m + CUP.height_m + 0.02]) - 0.015 * d
    over = Pose(edge - R @ np.array(lip), start.quat_wxyz)
    axis = np.cross([0.0, 0.0, 1.0], d)
    tilted = tilt_about(over, lip, axis, np.deg2rad(rng.uniform(120.0, 130.0)))
    lift_m, hold_s = rng.uniform(0.14, 0.18), float(rng.uniform(1.0, 1.6))
    s.hold("cup", _tip(s, start, lift_m, over, tilted, lip, hold_s, s.spot("cup", 0.0)), s.rests())


def _script_s(script: PickPlaceScript) -> float:
    d = script.durations
    hand_s = d.reach_s + d.approach_s + d.close_s + d.release_s + d.retreat_s
    return hand_s + sum(m.duration_s for m in script.held_moves)


def _long(s: _Scripter, duration_s: float) -> None:
    """Holds of the mug and the cup in turn, some with touch-downs, for ``duration_s``."""
    total_s, names = 0.0, ("mug", "cup")
    while total_s < duration_s - 12.0:
        name = names[len(s.scripts) % 2]
        start = pose = s.poses[name]
        moves: list[HeldMove] = []
        for _ in range(int(s.rng.integers(0, 3))):
            target = s.spot(name, 0.08)
            moves += [*s.carry(name, pose, target), HeldMove(float(s.rng.uniform(0.5, 1.5)),
                                                              target, resting=True)]  # fmt: skip
            s.poses[name] = pose = target
        moves += s.carry(name, pose, s.spot(name))
        s.hold(name, tuple(moves), s.rests(), start)
        total_s += _script_s(s.scripts[-1])


_BUILDERS: dict[str, tuple[tuple[str, ...], Callable[[_Scripter], None]]] = {
    "touchdowns": (("mug",), _touchdowns),
    "two_objects": (("mug", "cup"), _two_objects),
    "regrasp": (("mug",), _regrasp),
    "out_of_reach": (("mug",), _drink),
    "tilt130": (("cup", "mug"), _pour),
    "hand_rests": (("mug",), lambda s: _pick_place(s, s.rests(1.5, 3.0))),
}
_KINDS = {"mug": MUG, "cup": CUP}


def _exit_pose(rng: np.random.Generator) -> Pose:
    return rest_wrist_pose(
        np.array([rng.uniform(1.45, 1.6), rng.uniform(-0.8, -0.6), rng.uniform(0.4, 0.55)])
    )


def _out_of_view(wrist_pose: np.ndarray, after: int) -> np.ndarray:
    """``(T,)`` True from the first frame after ``after`` that the wrist is ``VIEW_RADIUS_M``
    from the table's centre."""
    far = np.linalg.norm(wrist_pose[:, :3] - VIEW_CENTRE, axis=1) >= VIEW_RADIUS_M
    far[: after + 1] = False
    return np.asarray(np.cumsum(far) > 0)


def pattern_demo(pattern: str, seed: int, fps: float | None = None) -> PatternDemo:
    """The demo of ``pattern`` (one of ``PATTERNS``) for ``seed``; ``fps`` overrides the
    pattern's rate (the same seed gives the same motion at any rate)."""
    if pattern not in PATTERNS:
        raise DemoBridgeError(f"unknown pattern {pattern!r}; valid patterns: {', '.join(PATTERNS)}")
    names, build = _BUILDERS.get(pattern, (("mug",), _pick_place))
    tag = "pick_place" if pattern in _RATES else pattern
    rate = fps if fps is not None else _RATES.get(pattern, 30.0)
    return _demo(pattern, tag, names, build, seed, rate)


def long_demo(seed: int, fps: float = 30.0, duration_s: float = 300.0) -> PatternDemo:
    """About ``duration_s`` of holds of a mug and a cup in turn, some with touch-downs."""
    return _demo("long", "long", ("mug", "cup"), lambda s: _long(s, duration_s), seed, fps)


def _demo(
    pattern: str, tag: str, names: tuple[str, ...], build: Callable[[_Scripter], None],
    seed: int, fps: float,
) -> PatternDemo:  # fmt: skip
    if fps <= 0:
        raise DemoBridgeError(f"fps must be > 0, got {fps}")
    rng = np.random.default_rng((seed, sum(map(ord, tag))))
    s = _Scripter(rng, {n: _KINDS[n] for n in names})
    build(s)
    leaves = rng.random() < EXIT_PROBABILITY
    end, arc = (_exit_pose(rng), 0.15) if leaves else (None, None)
    tracks = pick_sequence(s.scripts, fps, s.hand, end, arc)
    n = len(tracks.t)
    scene = layout.scene(f"pattern_{pattern}", s.kinds, s.initial)
    camera = next(c for c in scene.cameras if c.name == "stereo").T_world_camera
    clean = Demo(
        t=tracks.t,
        hand_keypoints=tracks.keypoints,
        wrist_pose=tracks.wrist_pose,
        object_poses=tracks.object_poses,
        hand_valid=~_out_of_view(tracks.wrist_pose, tracks.holds[-1].release_frame),
        object_valid={name: np.ones(n, dtype=bool) for name in tracks.object_poses},
        T_world_camera=camera,
        source=f"synthetic:pattern:{pattern}:seed={seed}",
        fps=fps,
    )
    noisy = apply_noise(clean, NoiseModel(), np.random.default_rng((seed, NOISE_SEED_TAG, n)))
    moved = {h.object_name for h in tracks.holds}
    goals = {name: s.poses[name] for name in s.kinds if name in moved}
    return PatternDemo(pattern, seed, fps, scene, noisy, clean, tracks.holds, goals)
