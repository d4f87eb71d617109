"""The collision model's value types: required clearances, candidate pairs, active sets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

TABLE_GROUP = -1  # pseudo group id of the table half-space
SELF_GROUP = -2
PAIR_WORLD_SPHERE, PAIR_BOX, PAIR_TABLE, PAIR_SELF = 0, 1, 2, 3
FAR_M = 1e3  # distance reported for padding rows


@dataclass(frozen=True)
class Clearances:
    """Required clearance per pair kind; the taper group's clearance can vary per knot."""

    obstacle_m: float
    table_m: float
    self_m: float = 0.0
    taper_group: int | tuple[int, ...] | None = None  # world group id(s), or TABLE_GROUP
    taper_m: NDArray[np.float64] | None = None  # (T,) clearance for the taper group per knot
    taper_attached_only: bool = False  # taper only the carried object's pairs (placing)

    @property
    def taper_groups(self) -> tuple[int, ...]:
        g = self.taper_group
        return () if g is None else (g,) if isinstance(g, int) else tuple(g)


@dataclass(frozen=True)
class Candidates:
    """All candidate pairs, ``C`` per knot."""

    distance: NDArray[np.float64]  # (T, C)
    delta: NDArray[np.float64]  # (T, C)
    group: NDArray[np.intp]  # (T, C) world group, TABLE_GROUP or SELF_GROUP
    other: NDArray[np.intp]  # (T, C) world sphere id, box id, -1, or the second robot sphere
    kind: NDArray[np.intp]  # (C,)
    sphere: NDArray[np.intp]  # (C,) the robot sphere (index into SphereState)


@dataclass(frozen=True)
class ActiveSet:
    distance: NDArray[np.float64]  # (T, M)
    gradient: NDArray[np.float64]  # (T, M, 7)  d distance / d q_t
    delta: NDArray[np.float64]  # (T, M)
    active: NDArray[np.bool_]  # (T, M)
    group: NDArray[np.intp]  # (T, M)


def padded_active_set(
    distance: NDArray[np.float64],
    gradient: NDArray[np.float64],
    delta: NDArray[np.float64],
    active: NDArray[np.bool_],
    group: NDArray[np.intp],
    per_knot: int,
) -> ActiveSet:
    """An active set padded with inactive far rows to ``per_knot`` rows per knot (the QP's
    fixed row count)."""
    M = distance.shape[1]
    if M < per_knot:
        pad = ((0, 0), (0, per_knot - M))
        distance = np.pad(distance, pad, constant_values=FAR_M)
        delta, active = np.pad(delta, pad), np.pad(active, pad)
        group = np.pad(group, pad, constant_values=SELF_GROUP)
        gradient = np.pad(gradient, (*pad, (0, 0)))
    return ActiveSet(distance, gradient, delta, active, group)
