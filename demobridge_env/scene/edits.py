"""Edits of a scene at env construction: static objects moved, extra objects added.

A task's scene is fixed by its class, and reset options can only place graspable (free)
objects. ``edit_scene`` lets an env be built with its static objects elsewhere (a plate
moved) and with objects the task does not know about (distractors)::

    edit_scene(spec, static_object_poses={"plate": [0.45, 0.2, 0.0, 1, 0, 0, 0]},
               extra_objects=[{"name": "box_1", "shape": {"type": "box", "size": [0.02] * 3},
                               "pose": {"position": [0.3, -0.2, 0.02]}, "mass_kg": 0.1}])

An extra object is an ``ObjectSpec`` or a mapping in the scene file's object layout
(``demobridge_env.scene.loader``; relative mesh paths resolve against the working directory,
so give absolute ones). The edited scene is validated as a whole, like a scene file, so a name
clash or an object sunk into the table is reported with every other problem. Plain mappings
and lists keep an env's kwargs JSON-able, so a recorded rollout can rebuild its env.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from demobridge_env.errors import InvalidSceneError
from demobridge_env.pose import Pose
from demobridge_env.scene.loader import scene_from_dict
from demobridge_env.scene.spec import ObjectSpec, SceneSpec
from demobridge_env.scene.writer import scene_to_dict

PoseLike = Pose | Sequence[float]
ExtraObject = ObjectSpec | Mapping[str, Any]


def edit_scene(
    spec: SceneSpec,
    static_object_poses: Mapping[str, PoseLike] | None = None,
    extra_objects: Sequence[ExtraObject] | None = None,
) -> SceneSpec:
    """``spec`` with its static objects at ``static_object_poses`` (name -> ``Pose`` or
    7-vector position + wxyz) and ``extra_objects`` appended; ``spec`` itself without edits.

    Raises ``InvalidSceneError`` listing every problem: an unknown or graspable name (reset
    option ``object_poses`` places graspable objects), a bad pose, or an edited scene that
    fails the scene checks."""
    if not static_object_poses and not extra_objects:
        return spec
    source = f"{spec.source} (edited)"
    poses, problems = _static_poses(spec, static_object_poses or {})
    if problems:
        raise InvalidSceneError(source, problems)
    objects = tuple(
        replace(o, T_world_object=poses[o.name]) if o.name in poses else o for o in spec.objects
    )
    data = scene_to_dict(replace(spec, objects=objects))
    for i, raw in enumerate(extra_objects or ()):
        if isinstance(raw, ObjectSpec):
            data["objects"] += scene_to_dict(replace(spec, objects=(raw,)))["objects"]
        elif isinstance(raw, Mapping):
            data["objects"].append(dict(raw))
        else:
            problems.append(
                f"extra_objects[{i}]: expected an ObjectSpec or a mapping in the scene file's "
                f"object layout, got {type(raw).__name__}"
            )
    if problems:
        raise InvalidSceneError(source, problems)
    edited = scene_from_dict(data, source)
    return replace(edited, source=spec.source)


def _static_poses(
    spec: SceneSpec, raw: Mapping[str, PoseLike]
) -> tuple[dict[str, Pose], list[str]]:
    static = [o.name for o in spec.objects if not o.graspable]
    graspable = {o.name for o in spec.objects if o.graspable}
    listed = ", ".join(static) or "(none)"
    poses: dict[str, Pose] = {}
    problems: list[str] = []
    for name, value in raw.items():
        where = f"static_object_poses[{name!r}]"
        if name in graspable:
            problems.append(
                f"{where}: {name!r} is graspable; place it with the reset option "
                f"'object_poses' (static objects: {listed})"
            )
            continue
        if name not in static:
            problems.append(f"{where}: no static object {name!r}; static objects: {listed}")
            continue
        try:
            poses[name] = value if isinstance(value, Pose) else Pose.from_array(np.asarray(value))
        except (TypeError, ValueError) as exc:
            problems.append(f"{where}: {exc}")
    return poses, problems
