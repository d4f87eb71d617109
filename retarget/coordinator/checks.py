"""The checks that commit a phase, on the simulator's state."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from demobridge_env.scene.compiler import TABLE_BODY_NAME
from demobridge_env.scene_view import SceneView


def moved_objects(
    view: SceneView, before: dict[str, NDArray[np.float64]], tolerance_m: float, held: str
) -> str:
    """The objects other than ``held`` that moved more than ``tolerance_m``, as text."""
    moved = []
    for name, position in before.items():
        if name == held:
            continue
        d = float(np.linalg.norm(view.object_position(name) - position))
        if d > tolerance_m:
            moved.append(f"the {name} by {d * 1e3:.0f} mm")
    return ", ".join(moved)


def unplanned_contacts(view: SceneView, held: str) -> list[str]:
    """The objects other than ``held`` that the robot or the held object is touching."""
    compiled = view.compiled
    bodies = compiled.object_body_ids
    held_body = bodies[held]
    scenery = {0, view.model.body(TABLE_BODY_NAME).id, *bodies.values()}
    b1, b2 = view.contact_bodies()
    touched = []
    for name, body in bodies.items():
        if name == held:
            continue
        partner = np.concatenate([b2[b1 == body], b1[b2 == body]])
        if np.any((partner == held_body) | ~np.isin(partner, list(scenery))):
            touched.append(name)
    return touched


def path_deviation_m(reference: NDArray[np.float64], executed: NDArray[np.float64]) -> float:
    """The largest distance from a reference point ``(N, 3)`` to the executed path ``(M, 3)``.

    Distances are to the executed polyline's segments, so a sparse execution is not penalised
    for its sampling.
    """
    if len(executed) == 1:
        return float(np.linalg.norm(reference - executed[0], axis=1).max())
    a, b = executed[:-1], executed[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(axis=1), 1e-12)
    t = np.clip(((reference[:, None, :] - a[None]) * ab[None]).sum(axis=2) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return float(np.linalg.norm(reference[:, None, :] - closest, axis=2).min(axis=1).max())


def peak_tilt_rad(quats_wxyz: NDArray[np.float64]) -> float:
    """The largest angle between an object's z axis and the vertical over ``(N, 4)`` rows."""
    x, y = quats_wxyz[:, 1], quats_wxyz[:, 2]
    z_z = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2] of each rotation
    return float(np.arccos(np.clip(z_z, -1.0, 1.0)).max())
