"""The helpers of :class:`~ocframe.solver.nlp.OcframeNLP` for families: how one family's inputs at
its points depend on the NLP primals (:class:`Inputs`: values, Jacobian and Hessian patterns and
values by the chain rule), and a fixed COO pattern that sums duplicates (:class:`Scatter`)."""
from __future__ import annotations

from functools import cached_property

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


def _csr(data, rows, cols, shape):
    """A CSR matrix summing duplicates. scipy.sparse is imported here, not with the module, so that
    ocframe.solver.nlp can keep Pyomo from importing more of scipy before anything imports it."""
    import scipy.sparse as sps

    return sps.csr_matrix((data, (rows, cols)), shape=shape)


def _positions(mask):
    """Each True entry's index among mask's True entries (in mask[...] order), -1 elsewhere."""
    pos = np.full(mask.shape, -1, np.int64)
    pos[mask] = np.arange(int(mask.sum()))
    return pos


class Inputs:
    """How one family's inputs at its P points depend on the NLP primals.

    Each input k is either a *selection* (at every point one free variable, coefficient 1: the
    pointwise q, tau, slacks of a collocation model) or *linear* (a linear Pyomo expression of
    variables: the spline's q(t_p) = B(t_p) c). Linear inputs are held per point as a dense map
    A_p (n_lin, L) onto that point's own columns S_p (L of them, padded), so a local basis (the
    B-splines) keeps every row and Hessian block local and only structurally nonzero entries enter
    the patterns. z_p = const_p + (selection, A_p x[S_p]). The chain rule of the Jacobian and
    Hessian values is one sparse matrix each, built on first use from A_p's nonzeros (a spline's
    q(t_p) has a few of the L columns): dense batched products over all L columns of every point
    were half of the main problem's Hessian evaluations (docs/benchmarks.md).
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
            parts.append(self._jmap @ jv.ravel())
        return np.concatenate(parts)

    @cached_property
    def _acompact(self):
        """A's nonzeros per (point, linear input), padded to the most any has: their positions in
        S_p (-1 where padded) and coefficients (0 there), each (P, n_lin, R)."""
        p, k, a = np.nonzero(self.A)
        group = p * len(self.lin) + k  # nondecreasing: np.nonzero's order
        counts = np.bincount(group, minlength=self.P * len(self.lin))
        rank = np.arange(len(group)) - np.repeat(np.cumsum(counts) - counts, counts)
        shape = (self.P, len(self.lin), int(counts.max(initial=0)))
        idx, val = np.full(shape, -1, np.int64), np.zeros(shape)
        idx[p, k, rank], val[p, k, rank] = a, self.A[p, k, a]
        return idx, val

    @cached_property
    def _jmap(self):
        """Takes the family's Jacobian values (P, nnz), raveled, to (J_p A_p)[_jmask]."""
        f = self.f
        idx, val = self._acompact
        ent = np.nonzero(np.isin(f.jac_cols, self.lin))[0]
        k = np.searchsorted(self.lin, f.jac_cols[ent])
        r = np.searchsorted(self._lin_rows, f.jac_rows[ent])
        p, e, j = np.nonzero(val[:, k] != 0)
        return _csr(val[p, k[e], j], _positions(self._jmask)[p, r[e], idx[p, k[e], j]],
                    p * len(f.jac_rows) + ent[e], (int(self._jmask.sum()), self.P * len(f.jac_rows)))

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
            parts.append(self._hmap @ hv.ravel())
        return np.concatenate(parts)

    @cached_property
    def _hmap(self):
        """Takes the family's Hessian values (P, nnz), raveled, to (A_p^T H_p A_p)[_hmask], then
        (H_p[mixed, lin] A_p)[_smask]. H_p's entry between linear inputs k and l adds
        A_p[k, a] A_p[l, b] to (a, b) for the nonzeros a of row k and b of row l only."""
        f, nnz = self.f, len(self.f.hess_rows)
        hr, hc = f.hess_rows, f.hess_cols
        idx, val = self._acompact
        both = np.nonzero(np.isin(hr, self.lin) & np.isin(hc, self.lin))[0]
        kr, kc = np.searchsorted(self.lin, hr[both]), np.searchsorted(self.lin, hc[both])
        off = hr[both] != hc[both]  # the lower triangle holds H_p[k, l] for H_p[l, k] too
        ent = np.concatenate([both, both[off]])
        k1, k2 = np.concatenate([kr, kc[off]]), np.concatenate([kc, kr[off]])
        w = val[:, k1][:, :, :, None] * val[:, k2][:, :, None, :]  # (P, entry, nonzero of k1, of k2)
        p, e, j, i = np.nonzero((w != 0) & (idx[:, k1][:, :, :, None] >= idx[:, k2][:, :, None, :]))
        out = [_positions(self._hmask)[p, idx[p, k1[e], j], idx[p, k2[e], i]]]
        src, coef = [p * nnz + ent[e]], [w[p, e, j, i]]
        n_out = int(self._hmask.sum())
        if self._sm.size:
            s_row = np.isin(hr, self._sel_mixed)
            mixed = np.nonzero((s_row & np.isin(hc, self.lin)) | (np.isin(hc, self._sel_mixed) & np.isin(hr, self.lin)))[0]
            s = np.searchsorted(self._sel_mixed, np.where(s_row[mixed], hr[mixed], hc[mixed]))
            k = np.searchsorted(self.lin, np.where(s_row[mixed], hc[mixed], hr[mixed]))
            p, e, j = np.nonzero(val[:, k] != 0)
            out.append(n_out + _positions(self._smask)[p, s[e], idx[p, k[e], j]])
            src.append(p * nnz + mixed[e])
            coef.append(val[p, k[e], j])
            n_out += int(self._smask.sum())
        return _csr(np.concatenate(coef), np.concatenate(out), np.concatenate(src), (n_out, self.P * nnz))
