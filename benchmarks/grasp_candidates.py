"""Time grasp candidate generation for each task object (median of a few runs).

Run: ``python benchmarks/grasp_candidates.py [--runs 5]``. "cold" builds the object geometry
inside the call; "warm" passes a prebuilt ``object_geometry`` (its voxel grid included).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from retarget.grasps import grasp_candidates, object_geometry
from tasks import cup_stack, mug_on_plate, pour_milk

OBJECTS = (
    (mug_on_plate.MugOnPlate, "mug"),
    (cup_stack.CupStack, "cup_large"),
    (pour_milk.PourMilk, "carton"),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    print(f"{'object':<10} {'grasps':>6} {'cold median s':>14} {'warm median s':>14}")
    for task_cls, name in OBJECTS:
        scene = task_cls().scene()
        obj = scene.object(name)
        kwargs = {"table_z": scene.table.height_m, "seed": 0}
        grasp_candidates(obj, obj.T_world_object, **kwargs)  # first call loads the gripper
        cold, warm = [], []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            grasps = grasp_candidates(obj, obj.T_world_object, **kwargs)
            cold.append(time.perf_counter() - t0)
        geometry = object_geometry(obj)
        grasp_candidates(obj, obj.T_world_object, geometry=geometry, **kwargs)
        for _ in range(args.runs):
            t0 = time.perf_counter()
            grasp_candidates(obj, obj.T_world_object, geometry=geometry, **kwargs)
            warm.append(time.perf_counter() - t0)
        print(f"{name:<10} {len(grasps):>6} {np.median(cold):>14.3f} {np.median(warm):>14.3f}")


if __name__ == "__main__":
    main()
