"""Whole-trajectory SQP: each iteration is one sparse QP solved by OSQP.

Costs: Gauss-Newton tracking of per-knot TCP targets (the terminal pose weighted heavily) and
velocity/acceleration smoothness. Constraints: linearised collision ``d + J dq + s >= delta``
with an exact L1 penalty on the slack ``s``, joint limits, velocity and acceleration limits,
a trust region, and the fixed start. The QP's pattern is fixed (see ``qp_layout``), so OSQP
is set up once per optimiser and only updated afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
from numpy.typing import NDArray

from demobridge_env.robot import panda_constants as pc
from retarget.planner.collision.distance import ActiveSet, Clearances, CollisionModel
from retarget.planner.config import PlannerConfig
from retarget.planner.qp_layout import QpLayout
from retarget.planner.se3 import pose_error

INF = np.inf
MAX_SLACK_WEIGHT = 1e7
OSQP_RHO = 0.1
# No data scaling: OSQP's scaling is recomputed statefully on update, which made repeated
# identical requests give different plans.
OSQP_SETTINGS = dict(
    verbose=False,
    scaling=0,
    eps_abs=1e-3,
    eps_rel=1e-3,
    max_iter=100,
    polishing=False,
    warm_starting=True,
    adaptive_rho=True,
    rho=OSQP_RHO,
)


@dataclass(frozen=True)
class TrackingTargets:
    """Per-knot TCP targets and weights (zero weight: no tracking at that knot)."""

    T_world_tcp: NDArray[np.float64]  # (T, 4, 4)
    w_position: NDArray[np.float64]  # (T,)
    w_orientation: NDArray[np.float64]  # (T,)


@dataclass(frozen=True)
class TrajoptResult:
    q: NDArray[np.float64]  # (T, 7)
    iterations: int
    converged: bool
    max_violation_m: float
    merit: float


@dataclass
class _Linearisation:
    Q: NDArray[np.float64]
    error: NDArray[np.float64]  # (T, 6)
    jac: NDArray[np.float64]  # (T, 6, 7)
    active: ActiveSet
    merit: float
    violation: float


class TrajectoryOptimizer:
    def __init__(
        self,
        collision: CollisionModel,
        config: PlannerConfig,
        joint_limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> None:
        """``joint_limits`` (lower, upper) default to Franka's."""
        self.collision = collision
        self.config = config
        self.layout = QpLayout(config.knots, config.active_pairs_per_knot)
        self._solver: osqp.OSQP | None = None
        lo, hi = joint_limits or (pc.Q_MIN, pc.Q_MAX)
        self.q_min, self.q_max = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)

    # ------------------------------------------------------------------ model pieces
    def _linearise(
        self, Q: NDArray, targets: TrackingTargets, clear: Clearances, w_slack: float
    ) -> _Linearisation:
        T_tcp, jac = self.collision.robot.tcp(Q)
        error = pose_error(targets.T_world_tcp, T_tcp)
        # The compiled active set needs no sphere state: it does its own kinematics.
        state = None if self.collision.compiled else self.collision.robot.evaluate(Q)
        active = self.collision.active_set(
            state, clear, self.config.active_pairs_per_knot, self.config.activation_margin_m, Q
        )
        shortfall = np.maximum(active.delta - active.distance, 0.0) * active.active
        merit = self._smooth_cost(Q) + self._track_cost(error, targets)
        merit += w_slack * float(shortfall.sum())
        return _Linearisation(Q, error, jac, active, merit, float(shortfall.max(initial=0.0)))

    def _smooth_cost(self, Q: NDArray) -> float:
        w = self.config.weights
        vel, acc = np.diff(Q, axis=0), np.diff(Q, n=2, axis=0)
        return float(w.velocity * np.sum(vel**2) + w.acceleration * np.sum(acc**2))

    @staticmethod
    def _track_cost(error: NDArray, targets: TrackingTargets) -> float:
        pos = np.sum(error[:, :3] ** 2, axis=1)
        rot = np.sum(error[:, 3:] ** 2, axis=1)
        return float(targets.w_position @ pos + targets.w_orientation @ rot)

    def _qp_data(
        self, lin: _Linearisation, targets: TrackingTargets, w_slack: float, dt: float
    ) -> tuple[NDArray, ...]:
        L, cfg = self.layout, self.config
        w = cfg.weights
        T = L.T
        W = np.concatenate(
            [
                np.repeat(targets.w_position[:, None], 3, 1),
                np.repeat(targets.w_orientation[:, None], 3, 1),
            ],
            axis=1,
        )  # (T, 6)
        JtW = np.swapaxes(lin.jac, 1, 2) * W[:, None, :]  # (T, 7, 6)
        blocks = 2 * JtW @ lin.jac + 2 * w.posture * np.eye(7)
        grad_track = -2 * np.einsum("tij,tj->ti", JtW, lin.error)
        Qv = lin.Q.reshape(-1)
        grad_smooth = 2 * (w.velocity * (L.vel_gram @ Qv) + w.acceleration * (L.acc_gram @ Qv))
        q_vec = np.concatenate([grad_smooth + grad_track.reshape(-1), np.full(L.ns, w_slack)])
        P = L.P_data(w.velocity, w.acceleration, blocks)
        A = L.A_data(lin.active.gradient)

        lo, hi = np.empty(L.n_rows), np.empty(L.n_rows)
        act = lin.active
        lo[L.rows_coll] = np.where(act.active, act.delta - act.distance, -INF).reshape(-1)
        hi[L.rows_coll] = INF
        lo[L.rows_slack], hi[L.rows_slack] = 0.0, INF
        vmax = pc.DQ_MAX * cfg.timing.velocity_scale * dt
        amax = pc.DDQ_MAX * cfg.timing.acceleration_scale * dt**2
        dv = np.diff(lin.Q, axis=0).reshape(-1)
        da = np.diff(lin.Q, n=2, axis=0).reshape(-1)
        vlim = np.tile(vmax, T - 1)
        alim = np.tile(amax, T - 2)
        # Never tighter than where we are: the zero step stays feasible.
        lo[L.rows_vel] = np.minimum(-vlim - dv, 0.0)
        hi[L.rows_vel] = np.maximum(vlim - dv, 0.0)
        lo[L.rows_acc] = np.minimum(-alim - da, 0.0)
        hi[L.rows_acc] = np.maximum(alim - da, 0.0)
        return P, q_vec, A, lo, hi

    def _box_bounds(
        self, Q: NDArray, radius: float, fix_end: bool = False
    ) -> tuple[NDArray, NDArray]:
        lo = np.minimum(np.maximum(self.q_min - Q, -radius), 0.0)
        hi = np.maximum(np.minimum(self.q_max - Q, radius), 0.0)
        lo[0] = hi[0] = 0.0  # the start is fixed
        if fix_end:  # a joint goal: the last knot stays on it
            lo[-1] = hi[-1] = 0.0
        return lo.reshape(-1), hi.reshape(-1)

    def _solve(self, P: NDArray, q: NDArray, A: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
        L = self.layout
        if self._solver is None:
            self._solver = osqp.OSQP()
            P_mat, A_mat = L.P_pattern.copy(), L.A_pattern.copy()
            P_mat.data, A_mat.data = P, A
            self._solver.setup(P_mat, q, A_mat, lo, hi, **OSQP_SETTINGS)
        else:
            self._solver.update(q=q, l=lo, u=hi, Px=P, Ax=A)
        res = self._solver.solve(raise_error=False)
        x = res.x
        if x is None or not np.all(np.isfinite(x)):
            return np.zeros(L.nx)
        return x

    # ------------------------------------------------------------------ main loop
    def optimize(
        self,
        Q_seed: NDArray[np.float64],
        targets: TrackingTargets,
        clear: Clearances,
        dt: float,
        fix_end: bool = False,
        max_iterations: int | None = None,
    ) -> TrajoptResult:
        """Refine ``Q_seed``; with ``fix_end`` the last knot keeps its seed value. Without
        tracking targets before the last knot, ``sqp.goal_only_cost_tolerance`` applies."""
        cfg = self.config.sqp
        goal_only = not np.any(targets.w_position[:-1]) and not np.any(targets.w_orientation[:-1])
        cost_tolerance = cfg.goal_only_cost_tolerance if goal_only else cfg.cost_tolerance
        L = self.layout
        if Q_seed.shape != (L.T, 7):
            raise ValueError(f"seed must have shape ({L.T}, 7), got {Q_seed.shape}")
        w_slack = self.config.weights.slack
        radius = cfg.trust_region_rad
        if self._solver is not None:  # the same request must give the same plan
            self._solver.update_settings(rho=OSQP_RHO)
            self._solver.warm_start(x=np.zeros(L.nx), y=np.zeros(L.n_rows))
        lin = self._linearise(Q_seed.copy(), targets, clear, w_slack)
        converged = False
        it = 0
        while it < (max_iterations or cfg.max_iterations):
            it += 1
            P, q_vec, A, lo, hi = self._qp_data(lin, targets, w_slack, dt)
            lo[L.rows_box], hi[L.rows_box] = self._box_bounds(lin.Q, radius, fix_end)
            x = self._solve(P, q_vec, A, lo, hi)
            dQ = x[: L.nq].reshape(L.T, 7)
            step = float(np.abs(dQ).max())
            predicted = -(0.5 * x @ _sym_mult(L, P, x) + q_vec @ x)
            trial = self._linearise(lin.Q + dQ, targets, clear, w_slack)
            actual = lin.merit - trial.merit
            ratio = actual / predicted if predicted > 1e-12 else (1.0 if actual >= 0 else -1.0)
            if ratio > 0.1 and actual >= 0:
                improved = actual
                lin = trial
                if ratio > 0.75 and step > 0.9 * radius:
                    radius = min(2 * radius, cfg.trust_region_rad * 4)
                elif ratio < 0.25:
                    radius *= 0.5
            else:
                improved = 0.0
                radius *= 0.5
            small_step = step < cfg.step_tolerance_rad or radius < cfg.min_trust_region_rad
            flat = improved <= cost_tolerance * max(lin.merit, 1e-9)
            if small_step or (improved > 0 and flat):
                if lin.violation <= cfg.violation_tolerance_m or w_slack >= MAX_SLACK_WEIGHT:
                    converged = lin.violation <= cfg.violation_tolerance_m
                    break
                w_slack *= 10.0  # exact penalty: raise the price of violation and go on
                radius = max(radius, cfg.trust_region_rad / 4)
                lin = self._linearise(lin.Q, targets, clear, w_slack)
        Q = lin.Q.copy()
        Q[0] = Q_seed[0]  # fixed knots stay exactly put (OSQP meets bounds to its tolerance)
        if fix_end:
            Q[-1] = Q_seed[-1]
        return TrajoptResult(Q, it, converged, lin.violation, lin.merit)


def _sym_mult(L: QpLayout, P_data: NDArray, x: NDArray) -> NDArray:
    """``P x`` for the symmetric P whose upper triangle has values ``P_data``."""
    P = L.P_pattern.copy()
    P.data = P_data
    return P @ x + P.T @ x - P.diagonal() * x
