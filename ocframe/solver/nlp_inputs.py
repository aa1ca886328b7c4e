"""The helpers of :class:`~ocframe.solver.nlp.OcframeNLP` for families: how one family's inputs at
its points depend on the NLP primals (:class:`Inputs`: values, Jacobian and Hessian patterns and
values by the chain rule), and a fixed COO pattern that sums duplicates (:class:`Scatter`)."""
from __future__ import annotations

import numpy as np

from ocframe.transcription.pointwise import FamilyData


class Scatter:
    """Accumulates (row, col, value) triplets into a fixed COO pattern (duplicates summed)."""

    def __init__(self, rows, cols, shape):
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        key = rows * shape[1] + cols
        uniq, self.target = np.unique(key, return_inverse=True)
        self.rows, self.cols = uniq // shape[1], uniq % shape[1]
        self.shape = shape

    def __call__(self, values):
        return np.bincount(self.target, weights=values, minlength=len(self.rows))


class Inputs:
    """How one family's inputs at its P points depend on the NLP primals.

    Each input k is either a *selection* (at every point one free variable, coefficient 1: the
    pointwise q, tau, slacks of a collocation model) or *linear* (a linear Pyomo expression of
    variables: the spline's q(t_p) = B(t_p) c). Linear inputs are held per point as a dense map
    A_p (n_lin, L) onto that point's own columns S_p (L of them, padded), so a local basis (the
    B-splines) keeps every row and Hessian block local; the chain rule is batched products and
    only structurally nonzero entries enter the patterns. z_p = const_p + (selection, A_p x[S_p]).
    """

    def __init__(self, fd: FamilyData, resolve, n: int):
        P, nin = len(fd.inputs), fd.family.n_in
        terms = [[resolve(obj) for obj in row] for row in fd.inputs]  # (cols, coefs, const)
        self.P, self.nin = P, nin
        self.const = np.zeros((P, nin))
        sel = [k for k in range(nin)
               if all(len(terms[p][k][0]) == 1 and terms[p][k][1][0] == 1.0 and terms[p][k][2] == 0.0
                      for p in range(P))]
        while True:  # a selected variable that a linear input also uses is itself handled as linear
            lin = [k for k in range(nin) if k not in sel]
            shared = {c for p in range(P) for k in lin for c in terms[p][k][0]}
            demote = [k for k in sel if any(terms[p][k][0][0] in shared for p in range(P))]
            if not demote:
                break
            sel = [k for k in sel if k not in demote]
        self.sel = np.array(sel, np.int64)
        self.lin = np.array(lin, np.int64)
        self.selidx = np.array([[terms[p][k][0][0] for k in self.sel] for p in range(P)],
                               np.int64).reshape(P, len(self.sel))
        per_point = [sorted({c for k in lin for c in terms[p][k][0]}) for p in range(P)]
        L = max((len(c) for c in per_point), default=0)
        self.Sp = np.zeros((P, L), np.int64)
        self.A = np.zeros((P, len(self.lin), L))
        for p, cols in enumerate(per_point):
            if cols:  # padding repeats the last column with zero coefficients
                self.Sp[p] = cols + [cols[-1]] * (L - len(cols))
            where = {c: i for i, c in enumerate(cols)}
            for a, k in enumerate(self.lin):
                cs, vs, c0 = terms[p][k]
                for c, v in zip(cs, vs):
                    self.A[p, a, where[c]] += v
                self.const[p, k] = c0
        f = self.f = fd.family
        anz = (self.A != 0).astype(float)  # (P, n_lin, L)
        # Structural patterns of f (which output depends on which input; Hessian couplings).
        jpat = np.zeros((f.n_out, nin))
        jpat[f.jac_rows, f.jac_cols] = 1.0
        hpat = np.zeros((nin, nin))
        hpat[f.hess_rows, f.hess_cols] = hpat[f.hess_cols, f.hess_rows] = 1.0
        is_sel = np.isin(f.jac_cols, self.sel)
        self._jsel = np.nonzero(is_sel)[0]
        self._jsel_k = np.searchsorted(self.sel, f.jac_cols[self._jsel])
        self._lin_rows = np.unique(f.jac_rows[~is_sel]) if self.lin.size else np.zeros(0, np.int64)
        # Jacobian of the linear part: entry (p, row, l) is structural if the row depends on an
        # input that uses column S_p[l].
        self._jmask = (jpat[self._lin_rows][:, self.lin] @ anz) > 0  # (P, n_lin_rows, L)
        self._hs = np.nonzero(np.isin(f.hess_rows, self.sel) & np.isin(f.hess_cols, self.sel))[0]
        tril = np.tril(np.ones((L, L), bool))
        # A_p^T H A_p's structure as two batched products, much cheaper than a three-operand einsum
        self._hmask = ((np.swapaxes(anz, 1, 2) @ hpat[np.ix_(self.lin, self.lin)]) @ anz > 0) \
            & tril[None] if self.lin.size else np.zeros((P, 0, 0), bool)
        # Selected inputs that the Hessian couples with a linear one.
        hr, hc = f.hess_rows, f.hess_cols
        mixed = (np.isin(hr, self.sel) & np.isin(hc, self.lin)) | (np.isin(hc, self.sel) & np.isin(hr, self.lin))
        self._sel_mixed = np.array(sorted(set(np.where(np.isin(hr[mixed], self.sel), hr[mixed], hc[mixed]))),
                                   np.int64)
        self._sm = np.searchsorted(self.sel, self._sel_mixed)
        self._smask = (hpat[np.ix_(self._sel_mixed, self.lin)] @ anz) > 0 if self._sm.size else None

    def z(self, x):
        z = self.const.copy()
        if self.sel.size:
            z[:, self.sel] += x[self.selidx]
        if self.lin.size:
            z[:, self.lin] += np.einsum("pkl,pl->pk", self.A, x[self.Sp])
        return z

    # -- Jacobian of the P * n_out rows (row-major in point, row) -------------------------------
    def jac_pattern(self, row0):
        f, P = self.f, self.P
        rows = [row0 + np.arange(P)[:, None] * f.n_out + f.jac_rows[self._jsel][None, :]]
        cols = [self.selidx[:, self._jsel_k]]
        if self._lin_rows.size:
            r = row0 + np.arange(P)[:, None, None] * f.n_out + self._lin_rows[None, :, None]
            c = np.broadcast_to(self.Sp[:, None, :], self._jmask.shape)
            rows.append(np.broadcast_to(r, self._jmask.shape)[self._jmask])
            cols.append(c[self._jmask])
        return (np.concatenate([np.ravel(r) for r in rows]), np.concatenate([np.ravel(c) for c in cols]))

    def _dense_jac(self, jv):
        f = self.f
        J = np.zeros((self.P, f.n_out, f.n_in))
        J[:, f.jac_rows, f.jac_cols] = jv
        return J

    def jac_values(self, jv):
        parts = [jv[:, self._jsel].ravel()]
        if self._lin_rows.size:
            J = self._dense_jac(jv)[:, self._lin_rows][:, :, self.lin]
            parts.append((J @ self.A)[self._jmask])
        return np.concatenate(parts)

    def gradient(self, jv, w, n):
        """sum_p w_p df/dx for a scalar family (objective term)."""
        g = np.zeros(n)
        if self._jsel.size:
            np.add.at(g, self.selidx[:, self._jsel_k].ravel(), (jv[:, self._jsel] * w[:, None]).ravel())
        if self.lin.size:
            J = self._dense_jac(jv)[:, 0, self.lin] * w[:, None]
            np.add.at(g, self.Sp.ravel(), np.einsum("pk,pkl->pl", J, self.A).ravel())
        return g

    # -- Hessian (lower triangle) ---------------------------------------------------------------
    def hess_pattern(self):
        f = self.f
        rs, cs = self.selidx[:, np.searchsorted(self.sel, f.hess_rows[self._hs])], \
            self.selidx[:, np.searchsorted(self.sel, f.hess_cols[self._hs])]
        rows, cols = [np.maximum(rs, cs).ravel()], [np.minimum(rs, cs).ravel()]
        if self.lin.size:
            P, L = self.Sp.shape
            ra = np.broadcast_to(self.Sp[:, :, None], (P, L, L))[self._hmask]
            cb = np.broadcast_to(self.Sp[:, None, :], (P, L, L))[self._hmask]
            rows.append(np.maximum(ra, cb))
            cols.append(np.minimum(ra, cb))
            if self._sm.size:
                sr = np.broadcast_to(self.selidx[:, self._sm, None], self._smask.shape)[self._smask]
                sc = np.broadcast_to(self.Sp[:, None, :], self._smask.shape)[self._smask]
                rows.append(np.maximum(sr, sc))
                cols.append(np.minimum(sr, sc))
        return np.concatenate(rows), np.concatenate(cols)

    def hess_values(self, hv):
        f = self.f
        parts = [hv[:, self._hs].ravel()]
        if self.lin.size and len(f.hess_rows):
            H = np.zeros((self.P, f.n_in, f.n_in))
            H[:, f.hess_rows, f.hess_cols] = hv
            H[:, f.hess_cols, f.hess_rows] = hv
            Hll = H[:, self.lin][:, :, self.lin]
            full = np.matmul(np.swapaxes(self.A, 1, 2), Hll @ self.A)  # A_p^T H_p A_p
            parts.append(full[self._hmask])
            if self._sm.size:
                Hsl = H[:, self._sel_mixed][:, :, self.lin] @ self.A  # (P, n_mixed, L)
                parts.append(Hsl[self._smask])
        return np.concatenate(parts)
