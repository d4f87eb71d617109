"""Time grasp candidate generation for the task objects and for scanned YCB meshes.

Run: ``python benchmarks/grasp_candidates.py [--runs 5] [--ycb DIR | --no-ycb]``.

Task objects: "cold" builds the object geometry inside the call; "warm" passes a prebuilt
``object_geometry`` (its voxel grid included).

YCB meshes (``--ycb``, default ``../shared/data/meshes`` when present): each object as a
one-part mesh object standing on the table, from ``collision.obj`` (the watertight
collision mesh a scene gives it), from ``textured.obj`` (the scan itself) and from the scan
subdivided once (four times the faces, the same surface). "cold" reads the mesh file and
builds everything with the disk cache off; "warm" is a call that finds its object-frame
grasps in the disk cache (a fresh temporary ``$DEMOBRIDGE_CACHE``); "hit" says it did.
"""

from __future__ import annotations

import argparse
import functools
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import trimesh

from demobridge_env.pose import Pose
from demobridge_env.scene import meshes
from demobridge_env.scene.spec import ObjectSpec, PartSpec
from retarget.grasps import GraspConfig, grasp_candidates, object_geometry
from retarget.grasps import cache as grasp_cache
from tasks import cup_stack, mug_on_plate, pour_milk

OBJECTS = (
    (mug_on_plate.MugOnPlate, "mug"),
    (cup_stack.CupStack, "cup_large"),
    (pour_milk.PourMilk, "carton"),
)
YCB_NAMES = ("mug", "bowl", "blue_cup", "yellow_cup", "pitcher", "plate")
DEFAULT_YCB = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "meshes"


def _median_s(call: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        call()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def task_objects(runs: int) -> None:
    print(f"{'object':<10} {'grasps':>6} {'cold median s':>14} {'warm median s':>14}")
    for task_cls, name in OBJECTS:
        scene = task_cls().scene()
        obj = scene.object(name)
        kwargs = {"table_z": scene.table.height_m, "seed": 0}
        grasps = grasp_candidates(obj, obj.T_world_object, **kwargs)  # loads the gripper
        cold = _median_s(functools.partial(grasp_candidates, obj, obj.T_world_object, **kwargs),
                         runs)  # fmt: skip
        geometry = object_geometry(obj)
        warm = _median_s(functools.partial(grasp_candidates, obj, obj.T_world_object,
                                           geometry=geometry, **kwargs), runs)  # fmt: skip
        print(f"{name:<10} {len(grasps):>6} {cold:>14.3f} {warm:>14.3f}")


def _ycb_meshes(folder: Path, scratch: Path) -> Iterator[tuple[str, str, Path]]:
    for name in YCB_NAMES:
        if not (folder / name).is_dir():
            continue
        scan = folder / name / "textured.obj"
        dense = scratch / f"{name}_x4.obj"
        mesh = meshes.load_mesh(scan)
        vertices, faces = trimesh.remesh.subdivide(mesh.vertices, mesh.faces)
        trimesh.Trimesh(vertices, faces, process=False).export(dense)
        yield name, "collision", folder / name / "collision.obj"
        yield name, "scan", scan
        yield name, "scan x4", dense


def ycb_objects(folder: Path, runs: int) -> None:
    print(f"\nYCB meshes in {folder}")
    header = ("object", "mesh", "vertices", "faces", "grasps", "cold median s",
              "warm median s", "hit")  # fmt: skip
    print("{:<11} {:<10} {:>8} {:>7} {:>6} {:>14} {:>14} {:>4}".format(*header))
    cfg = GraspConfig()
    with tempfile.TemporaryDirectory() as scratch:
        os.environ[meshes.CACHE_ENV_VAR] = scratch  # a cold disk cache for this run only
        for name, label, path in _ycb_meshes(folder, Path(scratch)):
            mesh = meshes.load_mesh(path)
            obj = ObjectSpec(
                name=name,
                parts=(PartSpec(kind="mesh", mesh=path),),
                T_world_object=Pose(np.array([0.5, 0.0, -mesh.bounds[0, 2]])),
                mass_kg=0.2,
            )

            def cold_call(obj: ObjectSpec = obj) -> list[object]:
                meshes._load_cached.cache_clear()  # read the file again, as a new process would
                return list(grasp_candidates(obj, obj.T_world_object,
                                             config=replace(cfg, cache=False)))  # fmt: skip

            cold = _median_s(cold_call, runs)
            grasps = grasp_candidates(obj, obj.T_world_object, config=cfg)  # fills the cache
            key = grasp_cache.cache_key(obj, cfg, 0)
            hit = key is not None and grasp_cache.read(key) is not None
            warm = _median_s(lambda obj=obj: grasp_candidates(obj, obj.T_world_object), runs)
            print(f"{name:<11} {label:<10} {len(mesh.vertices):>8} {len(mesh.faces):>7} "
                  f"{len(grasps):>6} {cold:>14.3f} {warm:>14.3f} {'yes' if hit else 'no':>4}",
                  flush=True)  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--ycb", type=Path, default=DEFAULT_YCB,
                        help="folder of YCB object folders (default: %(default)s)")  # fmt: skip
    parser.add_argument("--no-ycb", action="store_true", help="task objects only")
    args = parser.parse_args()
    task_objects(args.runs)
    if not args.no_ycb:
        if args.ycb.is_dir():
            ycb_objects(args.ycb, args.runs)
        else:
            print(f"\nno YCB meshes at {args.ycb}; skipped")


if __name__ == "__main__":
    main()
