"""MimicGen-style variants of one demonstration: its objects moved, the demo moved with them.

    variants = make_variants("mug_on_plate", demo, AugmentOptions(variants=10, seed=3))

Each variant draws new start poses for the objects it moves (``AugmentOptions.objects``)
inside their reachable region of the table (``region``), turned by a yaw from
``yaw_range_rad``, with no footprint closer than ``min_gap_m`` to another, to an object that
stays, or to a spot where the demo puts an object down on the table (``keepout``). It then
moves the
demonstration segment by segment with the objects (``transfer``) and keeps the placement only
when the moved hand stays within the arm's reach at the approach, the grasp, the pour and the
place (unless it was already out of reach there in the source demo). Distractors are drawn
last, clear of all of that and of the gripper's path near the grasp and the place.

A variant of a built-in task runs in ``make(env_id, **variant.env_kwargs)``: graspable objects
start where its demo shows them (the coordinator resets the env so), a moved static object is
passed as ``static_object_poses`` and distractors as ``extra_objects``. For a scene spec,
``variant.scene`` is the scene as the variant has it (save it and run ``Scene-v0`` with it
and the variant's demo, whose goal then moves with it).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from demobridge_env.demo import Demo
from demobridge_env.demo_io import check_objects, validate_demo
from demobridge_env.pose import Pose
from demobridge_env.scene.edits import edit_scene
from demobridge_env.scene.spec import ObjectSpec, SceneSpec
from demobridge_env.scene.writer import scene_to_dict
from demobridge_env.task import Task
from retarget.augment.distractors import distractor_kinds, distractor_name
from retarget.augment.footprint import object_extent
from retarget.augment.keepout import gripper_corridor, set_down_spots
from retarget.augment.options import AugmentError, AugmentOptions, PlacementError
from retarget.augment.placement import Footprint, free_spot, moved_pose
from retarget.augment.reach_check import ReachCheck
from retarget.augment.region import ReachRegion, reach_region
from retarget.augment.rigid import Rigid
from retarget.augment.scene_source import SceneLike, resolve_scene
from retarget.augment.segments import segment_holds
from retarget.augment.transfer import Transfer, apply_transfer, plan_transfer
from retarget.coordinator.demo_targets import initial_object_poses
from retarget.events.phases import extract_events
from tasks.registry import TASK_ENV_IDS, make_task

ON_TABLE_M = 0.02  # an object starting this near the table top stands on it


@dataclass(frozen=True)
class Variant:
    """One variant: its demo, where every object starts, and how to build its env."""

    index: int
    seed: int  # the variant's own random stream (from the options' seed and the index)
    demo: Demo
    object_poses: dict[str, Pose]  # start pose of every object of the variant's scene
    moved: tuple[str, ...]
    params: dict[str, Any]  # JSON-able: what was drawn and why it was kept
    env_kwargs: dict[str, Any]  # JSON-able: the extra kwargs of the variant's env
    scene: SceneSpec  # the scene as this variant has it (moved objects, distractors)


def make_variants(task_or_scene: SceneLike, demo: Demo, options: AugmentOptions) -> list[Variant]:
    """``options.variants`` variants of ``demo`` in a task (by name), scene spec or env."""
    augmenter = Augmenter(task_or_scene, demo, options)
    return [augmenter.variant(i) for i in range(options.variants)]


class Augmenter:
    """What every variant of one demonstration shares: its events, segments and regions."""

    def __init__(self, task_or_scene: SceneLike, demo: Demo, options: AugmentOptions) -> None:
        self.source = resolve_scene(task_or_scene)
        self.options = options
        self.demo = demo
        spec = self.source.spec
        validate_demo(demo)
        check_objects(demo, [o.name for o in spec.objects])
        self.events = extract_events(demo)
        self.specs = {o.name: o for o in spec.objects}
        self.extents = {o.name: object_extent(o) for o in spec.objects}
        self.segments = segment_holds(
            self.events, self.extents, approach_m=options.approach_m, settle_m=options.settle_m
        )
        self.start = self._start_poses()
        self.env_task = self._env_task() if options.match_env else None
        self.moving = self._env_moving() if self.env_task is not None else self._moving()
        self.regions = {
            n: self._region(self.extents[n]) for n in self.moving if self.env_task is None
        }
        self.reserved = set_down_spots(self.events.cleaned, self.segments, self.extents)
        self.kinds = (
            distractor_kinds(spec, options.distractor_meshes) if options.distractors else ()
        )
        self._kind_regions = {k.origin: self._region(k.extent) for k in self.kinds}
        self.reach = ReachCheck(self.events.cleaned, self.segments, spec.robot.T_world_base)

    # ------------------------------------------------------------------ one variant
    def variant(self, index: int) -> Variant:
        """Variant ``index``: the same for the same options, whatever was drawn before."""
        seed = int(np.random.SeedSequence((self.options.seed, index)).generate_state(1)[0])
        rng = np.random.default_rng(seed)
        misses: Counter[str] = Counter()
        for tries in range(1, self.options.max_tries + 1):
            drawn = self._draw(rng)
            if isinstance(drawn, str):
                misses[drawn] += 1
                continue
            new, transfer, distractors = drawn
            return self._build(index, seed, tries, new, transfer, distractors)
        why = "; ".join(f"{reason} ({n}x)" for reason, n in misses.most_common())
        regions = {n: r.describe() for n, r in self.regions.items()}
        raise PlacementError(
            f"variant {index}: no placement of {', '.join(self.moving)} in "
            f"{self.options.max_tries} tries: {why}. Regions: {regions}. Try fewer "
            "distractors, a smaller min_gap_m or reach_margin_m, or fewer objects to move"
        )

    def _draw(
        self, rng: np.random.Generator
    ) -> tuple[dict[str, Pose], Transfer, list[tuple[ObjectSpec, str]]] | str:
        gap = self.options.min_gap_m
        placed = [
            Footprint(n, self.start[n].position[:2], self.extents[n].radius_m)
            for n in self.specs
            if n not in self.moving
        ]
        new: dict[str, Pose] = {}
        env_poses = self.env_task.sample_initial_poses(rng) if self.env_task else {}
        for name in self.moving:
            if name in env_poses:  # the env's own reset distribution (match_env)
                drawn = env_poses[name]
                new[name] = Pose(
                    np.array([*drawn.position[:2], self._standing_z(name)]), drawn.quat_wxyz
                )
                placed.append(Footprint(name, drawn.position[:2], self.extents[name].radius_m))
                continue
            others = placed + [r for r in self.reserved if r.name != name]
            xy = free_spot(rng, self.regions[name], self.extents[name].radius_m, others, gap)
            if xy is None:
                return f"no free spot for {name}"
            yaw = rng.uniform(*self.options.yaw_range_rad)
            new[name] = moved_pose(self.start[name], xy, self._standing_z(name), yaw)
            placed.append(Footprint(name, xy, self.extents[name].radius_m))
        moves = {n: Rigid.between(self.start[n], new[n]) for n in self.moving}
        transfer = plan_transfer(self.events.cleaned, self.segments, moves)
        problem = self.reach.problem(transfer)
        if problem is not None:
            return problem
        placed += self.reserved + gripper_corridor(self.events.cleaned, self.segments, transfer)
        distractors = []
        taken = set(self.specs)
        for j in range(self.options.distractors):
            kind = self.kinds[int(rng.integers(len(self.kinds)))]
            region = self._kind_regions[kind.origin]
            xy = free_spot(rng, region, kind.extent.radius_m, placed, gap)
            if xy is None:
                return "no free spot for a distractor"
            name = distractor_name(taken, j)
            taken.add(name)
            z = self.source.spec.table.height_m - kind.extent.bottom_m
            pose = moved_pose(Pose(), xy, z, rng.uniform(-np.pi, np.pi))
            distractors.append((replace(kind.spec, name=name, T_world_object=pose), kind.origin))
            placed.append(Footprint(name, xy, kind.extent.radius_m))
        return new, transfer, distractors

    def _build(
        self, index: int, seed: int, tries: int, new: dict[str, Pose], transfer: Transfer,
        drawn: list[tuple[ObjectSpec, str]],
    ) -> Variant:  # fmt: skip
        demo = apply_transfer(self.demo, transfer, f"{self.demo.source}+variant{index}")
        validate_demo(demo)
        spec = self.source.spec
        # Static objects that stay are where the scene puts them; the rest where the demo has
        # them (the coordinator starts graspable objects there).
        poses = {
            n: new.get(n, self.start[n] if o.graspable else o.T_world_object)
            for n, o in self.specs.items()
        }
        static = {n: new[n] for n in self.moving if not self.specs[n].graspable}
        distractors = [d for d, _ in drawn]
        extra = [scene_to_dict(replace(spec, objects=(d,)))["objects"][0] for d in distractors]
        env_kwargs: dict[str, Any] = {}
        if static:
            env_kwargs["static_object_poses"] = {
                n: _floats(p.as_array()) for n, p in static.items()
            }
        if extra:
            env_kwargs["extra_objects"] = extra
        moved_spec = replace(
            spec,
            objects=tuple(
                replace(o, T_world_object=new[o.name]) if o.name in new and o.graspable else o
                for o in spec.objects
            ),
        )
        scene = edit_scene(moved_spec, static, distractors)
        params = {
            "index": index,
            "seed": seed,
            "tries": tries,
            "source_demo": self.demo.source,
            "objects": {n: self._describe_move(n, poses[n], new.get(n)) for n in self.specs},
            "distractors": [
                {"name": d.name, "copy_of": origin, "start": _floats(d.T_world_object.as_array())}
                for d, origin in drawn
            ],
            "holds": [s.describe() for s in self.segments],
        }
        poses.update({d.name: d.T_world_object for d in distractors})
        return Variant(index, seed, demo, poses, self.moving, params, env_kwargs, scene)

    def _describe_move(self, name: str, start: Pose, new: Pose | None) -> dict[str, Any]:
        """Where ``name`` starts in the variant and, when it was moved, by how much."""
        shift, yaw = [0.0, 0.0], 0.0
        if new is not None:
            shift = _floats(new.position[:2] - self.start[name].position[:2])
            yaw = round(_yaw_between(self.start[name], new), 6)
        return {"start": _floats(start.as_array()), "moved": new is not None,
                "shift_m": shift, "yaw_rad": yaw}  # fmt: skip

    # ------------------------------------------------------------------ shared set-up
    def _start_poses(self) -> dict[str, Pose]:
        """Where each object starts: the demo's resting estimate (as the coordinator reads
        it), or the scene's pose for an object the demo does not track."""
        first: dict[str, int] = {}
        for hold in self.events.holds:
            first.setdefault(hold.object_name, hold.grasp_frame)
        tracked = tuple(n for n in self.specs if n in self.demo.object_poses)
        start = initial_object_poses(self.events.cleaned, tracked, first)
        return {n: start.get(n, o.T_world_object) for n, o in self.specs.items()}

    def _env_task(self) -> Task:
        if self.source.task is None:
            raise AugmentError(
                "match_env draws from a built-in task's reset distribution, and "
                f"{self.source.spec.name!r} is a scene spec (its env does not randomise the "
                f"objects); use it with a task: {', '.join(TASK_ENV_IDS)}"
            )
        return make_task(self.source.task)

    def _env_moving(self) -> tuple[str, ...]:
        """The objects the task's env randomises at reset, which the demo must track."""
        assert self.env_task is not None
        names = tuple(self.env_task.sample_initial_poses(np.random.default_rng(0)))
        untracked = [n for n in names if n not in self.demo.object_poses]
        if untracked:
            raise AugmentError(
                f"match_env: the env randomises {untracked}, which the demo does not track; "
                f"tracked objects: {', '.join(self.demo.object_poses)}"
            )
        return names

    def _moving(self) -> tuple[str, ...]:
        opts = self.options
        names = list(self.specs)
        if opts.objects is not None:
            unknown = [n for n in opts.objects if n not in self.specs]
            if unknown:
                raise AugmentError(
                    f"unknown object(s) {unknown} to move; objects in scene "
                    f"{self.source.spec.name!r}: {', '.join(names)}"
                )
            chosen = list(dict.fromkeys(opts.objects))
            untracked = [
                n for n in chosen if self.specs[n].graspable and n not in self.demo.object_poses
            ]
            if untracked and self.source.task is not None:
                raise AugmentError(
                    f"cannot move {untracked} in task {self.source.task!r}: the demo does not "
                    "track them, so the coordinator would not start them where the variant "
                    f"puts them; tracked objects: {', '.join(self.demo.object_poses)}"
                )
        else:
            targets = {s.support for s in self.segments} | {s.receiver for s in self.segments}
            chosen = [
                n
                for n, o in self.specs.items()
                if (o.graspable and n in self.demo.object_poses and n not in targets)
                or (opts.move_support and n in targets)
            ]
        if not chosen:
            raise AugmentError(
                f"nothing to move in scene {self.source.spec.name!r}: no graspable object "
                f"that the demo tracks; objects: {', '.join(names)} (set options.objects)"
            )
        # The widest first: a plate is harder to fit among the others than a cup.
        return tuple(sorted(chosen, key=lambda n: -self.extents[n].radius_m))

    def _region(self, extent: Any) -> ReachRegion:
        opts = self.options
        region = reach_region(
            self.source.spec, extent, gap_m=opts.min_gap_m, margin_m=opts.reach_margin_m,
            max_azimuth_rad=opts.max_azimuth_rad,
        )  # fmt: skip
        if region.empty:
            raise PlacementError(
                f"no reachable table area for an object of radius {extent.radius_m:.3f} m: "
                f"{region.describe()}; a smaller reach_margin_m or min_gap_m may help"
            )
        return region

    def _standing_z(self, name: str) -> float:
        """The height of an object standing on the table (a track's estimate can sink a few
        mm into it), or its own for one that starts above the table (on something)."""
        on_table = self.source.spec.table.height_m - self.extents[name].bottom_m
        z = float(self.start[name].position[2])
        return on_table if abs(z - on_table) <= ON_TABLE_M else z


def _floats(values: NDArray[np.float64]) -> list[float]:
    return [float(v) for v in values]


def _yaw_between(a: Pose, b: Pose) -> float:
    R = b.rotation_matrix() @ a.rotation_matrix().T
    return float(np.arctan2(R[1, 0], R[0, 0]))
