"""The trajectory QP's fixed sparsity: variable and row layout, and value scatter maps.

Variables are ``x = (dQ, s)``: the joint step of every knot ``(T*7)`` and one slack per
collision row ``(T*M)``. Rows, in order: collision ``(T*M)``, joint step bounds ``(T*7)``,
slack bounds ``(T*M)``, velocity ``((T-1)*7)``, acceleration ``((T-2)*7)``. The pattern never
changes, so OSQP is set up once and only its values are updated.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray


def _positions(mat: sp.csc_matrix, rows: NDArray, cols: NDArray) -> NDArray[np.intp]:
    """Index into ``mat.data`` of each (row, col) entry, which must be in the pattern."""
    marker = mat.copy()
    marker.data = np.arange(1, mat.nnz + 1, dtype=np.float64)
    pos = np.asarray(marker[rows, cols]).reshape(-1).astype(np.intp) - 1
    if np.any(pos < 0):
        raise RuntimeError("entry outside the QP sparsity pattern")
    return pos


class QpLayout:
    def __init__(self, knots: int, pairs_per_knot: int, dof: int = 7) -> None:
        T, M, n = knots, pairs_per_knot, dof
        self.T, self.M, self.n = T, M, n
        self.nq, self.ns = T * n, T * M
        self.nx = self.nq + self.ns

        D1 = sp.diags([-1.0, 1.0], [0, 1], shape=(T - 1, T))
        D2 = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(T - 2, T))
        eye = sp.identity(n)
        self.D1 = sp.kron(D1, eye, format="csr")  # (T-1)*n x T*n
        self.D2 = sp.kron(D2, eye, format="csr")
        self.vel_gram = (self.D1.T @ self.D1).tocsc()
        self.acc_gram = (self.D2.T @ self.D2).tocsc()

        # P: smoothness band plus a dense n x n block per knot (tracking Gauss-Newton).
        blocks = sp.kron(sp.identity(T), np.ones((n, n)), format="csc")
        band = abs(self.vel_gram) + abs(self.acc_gram) + blocks
        P_q = sp.triu(band, format="csc")
        self.P_pattern = sp.block_diag([P_q, sp.csc_matrix((self.ns, self.ns))], format="csc")
        self.P_pattern.sort_indices()
        self.P_pattern.data[:] = 0.0
        vg, ag = sp.triu(self.vel_gram).tocoo(), sp.triu(self.acc_gram).tocoo()
        self.P_vel_pos = _positions(self.P_pattern, vg.row, vg.col)
        self.P_vel_val = vg.data
        self.P_acc_pos = _positions(self.P_pattern, ag.row, ag.col)
        self.P_acc_val = ag.data
        iu, ju = np.triu_indices(n)
        self.block_iu, self.block_ju = iu, ju
        knot_off = (np.arange(T) * n)[:, None]
        self.P_block_pos = _positions(
            self.P_pattern, (knot_off + iu).reshape(-1), (knot_off + ju).reshape(-1)
        ).reshape(T, len(iu))

        # A, assembled in COO order; ``A_perm`` maps COO order to CSC data order.
        rows, cols, vals = [], [], []
        r0 = 0
        # Collision rows: grad . dq_t + s >= delta - d
        t_of_row = np.repeat(np.arange(T), M)
        crow = np.repeat(np.arange(T * M), n)
        ccol = (t_of_row[:, None] * n + np.arange(n)).reshape(-1)
        rows += [crow, np.arange(T * M)]
        cols += [ccol, self.nq + np.arange(T * M)]
        vals += [np.zeros(T * M * n), np.ones(T * M)]
        self.n_coll_grad = T * M * n
        r0 += T * M
        self.rows_coll = slice(0, r0)
        rows.append(r0 + np.arange(self.nq))
        cols.append(np.arange(self.nq))
        vals.append(np.ones(self.nq))
        self.rows_box = slice(r0, r0 + self.nq)
        r0 += self.nq
        rows.append(r0 + np.arange(self.ns))
        cols.append(self.nq + np.arange(self.ns))
        vals.append(np.ones(self.ns))
        self.rows_slack = slice(r0, r0 + self.ns)
        r0 += self.ns
        smooth_rows = []
        for D in (self.D1, self.D2):
            coo = D.tocoo()
            rows.append(r0 + coo.row)
            cols.append(coo.col)
            vals.append(coo.data)
            smooth_rows.append(slice(r0, r0 + D.shape[0]))
            r0 += D.shape[0]
        self.rows_vel, self.rows_acc = smooth_rows
        self.n_rows = r0
        coo_rows, coo_cols = np.concatenate(rows), np.concatenate(cols)
        self.A_values = np.concatenate(vals)
        order = sp.coo_matrix(
            (np.arange(1, len(coo_rows) + 1, dtype=np.float64), (coo_rows, coo_cols)),
            shape=(self.n_rows, self.nx),
        ).tocsc()
        order.sort_indices()
        self.A_perm = order.data.astype(np.intp) - 1  # csc position k holds COO entry A_perm[k]
        self.A_pattern = order.copy()
        self.A_pattern.data = self.A_values[self.A_perm]

    def P_data(
        self, w_vel: float, w_acc: float, blocks: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """P's values for smoothness weights and per-knot ``(T, n, n)`` tracking blocks."""
        data = np.zeros(self.P_pattern.nnz)
        np.add.at(data, self.P_vel_pos, 2 * w_vel * self.P_vel_val)
        np.add.at(data, self.P_acc_pos, 2 * w_acc * self.P_acc_val)
        data[self.P_block_pos] += blocks[:, self.block_iu, self.block_ju]
        return data

    def A_data(self, collision_grad: NDArray[np.float64]) -> NDArray[np.float64]:
        """A's values with the collision gradients ``(T, M, n)`` filled in."""
        values = self.A_values.copy()
        values[: self.n_coll_grad] = collision_grad.reshape(-1)
        return values[self.A_perm]
