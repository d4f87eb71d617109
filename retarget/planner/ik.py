"""Collision-aware differential IK on the planner's sphere model, and multi-seed seat IK.

Each step solves a small dense QP (DAQP through qpsolvers): a damped Gauss-Newton step on the
TCP pose error, subject to linearised no-penetration ``d + g dq >= delta`` for the most
critical pairs (with a heavily penalised slack so the QP is always feasible), joint limits
and a step bound.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qpsolvers
from numpy.typing import NDArray

from demobridge_env.robot import panda_constants as pc
from retarget.planner.collision.distance import Clearances, CollisionModel
from retarget.planner.config import PlannerConfig
from retarget.planner.se3 import pose_error

IK_PAIRS = 24  # collision rows per IK step
IK_MARGIN_M = 0.05
MAX_STEP_RAD = 0.25
SLACK_QUADRATIC = 1e6  # slack cost: quadratic for a well-conditioned QP, plus a linear part
SLACK_LINEAR = 1e2
DAMPING = 1e-4
LIMIT_MARGIN_RAD = 1e-3
ENOUGH_SEATS = 4  # seat_candidates stops after this many converged seats
STALL_WINDOW = 8  # IK gives up when the residual fell < 1 mm over this many steps
IGNORE_SCENE = None  # pass as ``clear`` for IK that ignores the scene


@dataclass(frozen=True)
class IkResult:
    q: NDArray[np.float64]  # (7,)
    position_error_m: float
    orientation_error_rad: float
    clearance_m: float  # smallest d - delta at q (>= 0: collision-free)
    iterations: int

    @property
    def collision_free(self) -> bool:
        return self.clearance_m >= -5e-4


class CollisionAwareIk:
    def __init__(
        self,
        collision: CollisionModel,
        config: PlannerConfig,
        joint_limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> None:
        """``joint_limits`` (lower, upper) default to Franka's."""
        self.collision = collision
        self.config = config
        lo, hi = joint_limits or (pc.Q_MIN, pc.Q_MAX)
        self.q_lo = np.asarray(lo, dtype=np.float64) + LIMIT_MARGIN_RAD
        self.q_hi = np.asarray(hi, dtype=np.float64) - LIMIT_MARGIN_RAD

    def step(
        self,
        q: NDArray[np.float64],
        T_target: NDArray[np.float64],
        clear: Clearances | None,
        w_orientation: float = 0.3,
        max_step: float = MAX_STEP_RAD,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """One QP step from ``q``; returns the new q and the pose error at the old q."""
        T_tcp, J = self.collision.robot.tcp(q[None])
        e = pose_error(T_target[None], T_tcp)[0]
        W = np.array([1.0, 1.0, 1.0, w_orientation, w_orientation, w_orientation])
        Jw = J[0] * W[:, None]
        rows: NDArray[np.intp]
        if clear is None:
            m, rows = 0, np.zeros(0, dtype=np.intp)
        else:
            state = None if self.collision.compiled else self.collision.robot.evaluate(q[None])
            act = self.collision.active_set(state, clear, IK_PAIRS, IK_MARGIN_M, q[None])
            rows = np.flatnonzero(act.active[0])
            m = len(rows)
        P = np.zeros((7 + m, 7 + m))
        P[:7, :7] = Jw.T @ Jw + DAMPING * np.eye(7)
        P[7:, 7:] = SLACK_QUADRATIC * np.eye(m)
        c = np.concatenate([-Jw.T @ (W * e), np.full(m, SLACK_LINEAR)])
        G = np.zeros((m, 7 + m))
        G[:, 7:] = -np.eye(m)
        h = np.zeros(m)
        if m:
            G[:, :7] = -act.gradient[0, rows]
            h = act.distance[0, rows] - act.delta[0, rows]
        lb = np.concatenate([np.maximum(self.q_lo - q, -max_step), np.zeros(m)])
        ub = np.concatenate([np.minimum(self.q_hi - q, max_step), np.full(m, np.inf)])
        lb[:7] = np.minimum(lb[:7], 0.0)
        ub[:7] = np.maximum(ub[:7], 0.0)
        x = qpsolvers.solve_qp(
            P, c, G if m else None, h if m else None, lb=lb, ub=ub, solver="daqp"
        )
        if x is None:
            return q.copy(), e
        return q + x[:7], e

    def solve(
        self,
        q_init: NDArray[np.float64],
        T_target: NDArray[np.float64],
        clear: Clearances | None,
        max_iterations: int | None = None,
    ) -> IkResult:
        cfg = self.config.seat_ik
        iters = max_iterations or cfg.max_iterations
        q = np.clip(q_init, self.q_lo, self.q_hi)
        it = 0
        history: list[float] = []
        while it < iters:
            it += 1
            q_new, e = self.step(q, T_target, clear)
            if (
                np.linalg.norm(e[:3]) < cfg.position_tolerance_m
                and np.linalg.norm(e[3:]) < cfg.orientation_tolerance_rad
            ):
                break
            if np.abs(q_new - q).max() < 1e-5:
                q = q_new
                break
            q = q_new
            residual = float(np.linalg.norm(e[:3]) + 0.1 * np.linalg.norm(e[3:]))
            history.append(residual)
            if len(history) > STALL_WINDOW and history[-STALL_WINDOW - 1] - residual < 1e-3:
                break  # stalled (e.g. pinned against an obstacle): another seed will do better
        T_tcp, _ = self.collision.robot.tcp(q[None])
        e = pose_error(T_target[None], T_tcp)[0]
        clearance = np.inf if clear is None else float(self.collision.clearance(q, clear)[0])
        return IkResult(
            q, float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:])), clearance, it
        )

    def seat(
        self,
        T_target: NDArray[np.float64],
        seeds: list[NDArray[np.float64]],
        clear: Clearances,
    ) -> IkResult | None:
        """The deepest collision-free seat over the seeds (smallest residual), or None.

        Stops at the first seed that converges."""
        found = self.seat_candidates(T_target, seeds, clear, stop_at_first=True)
        return found[0] if found else None

    def _converged(self, r: IkResult) -> bool:
        cfg = self.config.seat_ik
        return _converged_within(r, cfg.position_tolerance_m, cfg.orientation_tolerance_rad)

    def seat_candidates(
        self,
        T_target: NDArray[np.float64],
        seeds: list[NDArray[np.float64]],
        clear: Clearances,
        stop_at_first: bool = False,
    ) -> list[IkResult]:
        """Collision-free seats from the seeds, best (smallest residual) first; converged
        seats from different seeds are all kept, in seed order, ahead of the rest."""
        converged: list[IkResult] = []
        partial: list[IkResult] = []
        for seed in seeds:
            if len(converged) >= ENOUGH_SEATS:
                break
            result = self.solve(seed, T_target, clear)
            if not (result.collision_free and self._converged(result)):
                # A hard-constrained local IK stalls against obstacles between seed and goal:
                # reach the pose ignoring the scene, then push out of collision from there.
                free = self.solve(seed, T_target, IGNORE_SCENE)
                repaired = self.solve(free.q, T_target, clear)
                if repaired.collision_free and (
                    not result.collision_free or _residual(repaired) < _residual(result)
                ):
                    result = repaired
            if not result.collision_free:
                continue
            if self._converged(result):
                converged.append(result)
                if stop_at_first:
                    break
            else:
                partial.append(result)
        return converged + sorted(partial, key=_residual)


def _converged_within(r: IkResult, position_m: float, orientation_rad: float) -> bool:
    return r.position_error_m < position_m and r.orientation_error_rad < orientation_rad


def _residual(r: IkResult) -> float:
    return r.position_error_m + 0.1 * r.orientation_error_rad
