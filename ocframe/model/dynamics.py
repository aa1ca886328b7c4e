"""The SymPy dynamics of a model: positions, velocities and accelerations of the links, and
Newton-Euler's inverse dynamics, root wrench, mass matrix, momentum and energy.

``tau = M(q) q'' + C(q, q') q' + G(q)`` are Lagrange's equations.  ``sym_inverse_dynamics``
evaluates them in their projected Newton-Euler form, ``tau_i = sum_{k in subtree(i)} [ (C_k - P_i) x
m_k (a_Ck + g y) + I_k theta_k'' ]`` (the generalized force of joint i, since dC_k/dq_i = z x (C_k -
P_i)), computed by a recursion from the leaves.  That is the same function as ``M q'' + C + G``
but its expression grows like n instead of n^3, which keeps derivation and code fast.
``sym_mass_matrix`` builds ``M = sum m Jv^T Jv + I Jw^T Jw`` and ``sym_gravity`` ``G = dV/dq``
independently; the tests check that the two agree and agree with ``sympy.physics.mechanics``.
"""
from __future__ import annotations

from ocframe.model.schema import ROOT_COORDINATES


class Dynamics:
    """The SymPy layer of one model, derived once and kept."""

    def __init__(self, m):  # m: the Model
        import sympy as sp

        self.sp = sp
        joints = m.joint_names  # every coordinate of q, root coordinates first when floating
        self.q = tuple(sp.Symbol(f"q_{j}") for j in joints)
        self.qd = tuple(sp.Symbol(f"qd_{j}") for j in joints)
        self.qdd = tuple(sp.Symbol(f"qdd_{j}") for j in joints)
        F = lambda v: sp.Float(v) if v != 0 else sp.S.Zero  # noqa: E731
        g = F(m.gravity)
        idx = {j: k for k, j in enumerate(joints)}
        links = {l.name: l for l in m.links}
        children = {l.name: [] for l in m.links}
        for l in m.links:
            if l.parent is not None:
                children[l.parent].append(l.name)
        order, stack = [], [m.root_link]
        while stack:  # parents before children, whatever the file order
            n = stack.pop()
            order.append(n)
            stack.extend(reversed(children[n]))

        zero = sp.S.Zero
        th, om, al, P, V, A = {}, {}, {}, {}, {}, {}
        for n in order:
            l = links[n]
            if l.parent is None and m.floating:
                x, y, a = (idx[c] for c in ROOT_COORDINATES)
                th[n], om[n], al[n] = self.q[a], self.qd[a], self.qdd[a]
                P[n] = sp.Matrix([self.q[x], self.q[y]])
                V[n] = sp.Matrix([self.qd[x], self.qd[y]])
                A[n] = sp.Matrix([self.qdd[x], self.qdd[y]])
            elif l.parent is None:
                th[n], om[n], al[n] = F(m.root_angle), zero, zero
                P[n] = sp.Matrix([F(m.root_position[0]), F(m.root_position[1])])
                V[n] = A[n] = sp.zeros(2, 1)
            else:
                k, p = idx[l.joint], l.parent
                th[n] = th[p] + self.q[k]
                om[n] = om[p] + self.qd[k]
                al[n] = al[p] + self.qdd[k]
                d = F(links[p].length if l.at is None else l.at)
                P[n], V[n], A[n] = self._along(P[p], V[p], A[p], th[p], om[p], al[p], d)
        self.th, self.om, self.al, self.P, self.V, self.A = th, om, al, P, V, A
        self.links, self.children, self.order, self.g, self.F, self.idx = links, children, order, g, F, idx
        self.model = m
        self._tau = self._wrench = None

    def _along(self, P, V, A, th, om, al, d):
        sp = self.sp
        if d == 0:
            return P, V, A
        c, s = sp.cos(th), sp.sin(th)
        e, nrm = sp.Matrix([c, s]), sp.Matrix([-s, c])
        return P + d * e, V + d * om * nrm, A + d * (al * nrm - om ** 2 * e)

    def point_on(self, link, d):
        return self._along(self.P[link], self.V[link], self.A[link], self.th[link], self.om[link],
                           self.al[link], self.F(d))

    def com_of(self, link):
        return self.point_on(link, self.links[link].com)

    def _recursion(self):
        """Newton-Euler from the leaves: per link the subtree's force and moment about its proximal joint."""
        sp = self.sp
        cross = lambda a, b: a[0] * b[1] - a[1] * b[0]  # noqa: E731
        S, Mo = {}, {}
        for n in reversed(self.order):
            l = self.links[n]
            _, _, aC = self.com_of(n)
            Fk = self.F(l.mass) * (aC + sp.Matrix([0, self.g]))
            c, s = sp.cos(self.th[n]), sp.sin(self.th[n])
            e = sp.Matrix([c, s])
            m = cross(self.F(l.com) * e, Fk) + self.F(l.inertia) * self.al[n]
            f = Fk
            for ch in self.children[n]:
                d = self.links[ch]
                dist = self.F(l.length if d.at is None else d.at)
                m = m + Mo[ch] + cross(dist * e, S[ch])
                f = f + S[ch]
            S[n], Mo[n] = f, m
        tau = [None] * len(self.q)
        for n, l in self.links.items():
            if l.joint is not None:
                tau[self.idx[l.joint]] = Mo[n]
        root = self.model.root_link
        if self.model.floating:
            # The generalized forces of root_x, root_y, root_angle are the force on the root and
            # its moment about the root's proximal point: what the environment must supply.
            for c, v in zip(ROOT_COORDINATES, (S[root][0], S[root][1], Mo[root])):
                tau[self.idx[c]] = v
        self._tau = sp.Matrix(tau) if tau else sp.zeros(0, 1)
        self._wrench = sp.Matrix([S[root][0], S[root][1], Mo[root]])

    def inverse_dynamics(self):
        if self._tau is None:
            self._recursion()
        return self._tau

    def root_wrench(self):
        if self._wrench is None:
            self._recursion()
        return self._wrench

    def mass_matrix(self):
        sp = self.sp
        n = len(self.q)
        M = sp.zeros(n, n)
        q = sp.Matrix(self.q)
        for name, l in self.links.items():
            pos, _, _ = self.com_of(name)
            Jv = pos.jacobian(q)
            Jw = sp.Matrix([[self.th[name]]]).jacobian(q)
            M += self.F(l.mass) * (Jv.T * Jv) + self.F(l.inertia) * (Jw.T * Jw)
        return M

    def momentum(self):
        """(p_x, p_y, H): linear momentum and angular momentum about the whole-body centre of mass."""
        sp = self.sp
        M = sum(self.F(l.mass) for l in self.links.values())
        p, mc = sp.zeros(2, 1), sp.zeros(2, 1)
        Ho = sp.S.Zero  # about the origin
        for name, l in self.links.items():
            pos, vel, _ = self.com_of(name)
            m = self.F(l.mass)
            p += m * vel
            mc += m * pos
            Ho += m * (pos[0] * vel[1] - pos[1] * vel[0]) + self.F(l.inertia) * self.om[name]
        c = mc / M
        return sp.Matrix([p[0], p[1], Ho - (c[0] * p[1] - c[1] * p[0])])

    def energy(self):
        sp = self.sp
        T, U = sp.S.Zero, sp.S.Zero
        for name, l in self.links.items():
            pos, vel, _ = self.com_of(name)
            T += sp.Rational(1, 2) * (self.F(l.mass) * (vel[0] ** 2 + vel[1] ** 2) + self.F(l.inertia) * self.om[name] ** 2)
            U += self.F(l.mass) * self.g * pos[1]
        return T, U

