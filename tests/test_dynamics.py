"""Dynamics of ocframe models against independent truths: sympy.physics.mechanics, energy,
finite differences, Newton-Euler momentum balance of the handstand."""
import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from test_codegen import assert_derivatives

from ocframe.model.model import model_from_dict

G = 9.81


def tree_dict(parents, lengths, masses, coms, inertias, root_angle=0.0, root_pos=(0.0, 0.0)):
    links = []
    for i, p in enumerate(parents):
        link = {"name": f"L{i}", "length": lengths[i], "mass": masses[i], "com": coms[i], "inertia": inertias[i]}
        if p is not None:
            link |= {"parent": f"L{p}", "joint": f"j{i}"}
        links.append(link)
    return {"name": "tree", "gravity": G, "root": {"link": "L0", "position": list(root_pos), "angle": root_angle},
            "links": links}


def mechanics_reference(parents, lengths, masses, coms, inertias, root_angle, root_pos):
    """Mass matrix and forcing from sympy.physics.mechanics.LagrangesMethod, built from the data alone."""
    import sympy.physics.mechanics as me

    n = len(parents) - 1
    q = me.dynamicsymbols(f"q1:{n + 1}")
    N = me.ReferenceFrame("N")
    O = me.Point("O")
    O.set_vel(N, 0)
    frames, origins, bodies = {}, {}, []
    frames[0] = N.orientnew("F0", "Axis", (root_angle, N.z))
    origins[0] = O.locatenew("P0", root_pos[0] * N.x + root_pos[1] * N.y)
    origins[0].set_vel(N, 0)
    for i in range(1, len(parents)):
        p = parents[i]
        frames[i] = frames[p].orientnew(f"F{i}", "Axis", (q[i - 1], frames[p].z))
        frames[i].set_ang_vel(N, frames[i].ang_vel_in(N))
        origins[i] = origins[p].locatenew(f"P{i}", lengths[p] * frames[p].x)
        origins[i].v2pt_theory(origins[p], N, frames[p])
        C = origins[i].locatenew(f"C{i}", coms[i] * frames[i].x)
        C.v2pt_theory(origins[i], N, frames[i])
        body = me.RigidBody(f"B{i}", C, frames[i], masses[i], (me.inertia(frames[i], 0, 0, inertias[i]), C))
        body.potential_energy = masses[i] * G * C.pos_from(O).dot(N.y)
        bodies.append(body)
    L = me.Lagrangian(N, *bodies)
    lm = me.LagrangesMethod(L, q, frame=N)
    lm.form_lagranges_equations()
    qd = [qi.diff() for qi in q]
    qs, qds = sp.symbols(f"a0:{n}"), sp.symbols(f"b0:{n}")
    sub = dict(zip(qd, qds)) | dict(zip(q, qs))
    M = sp.lambdify([qs], lm.mass_matrix.subs(sub), "numpy")
    f = sp.lambdify([qs, qds], lm.forcing.subs(sub), "numpy")
    return M, f


TREES = {
    "pendulum": [None, 0],
    "chain3": [None, 0, 1],
    "chain4": [None, 0, 1, 2],
    "branched5": [None, 0, 1, 1, 3],  # two children of link 1
    "star": [None, 0, 0, 1],  # two children of the root
}


@pytest.mark.parametrize("case", sorted(TREES))
def test_matches_sympy_mechanics(case):
    parents = TREES[case]
    rng = np.random.default_rng(len(parents) + len(case))
    k = len(parents)
    lengths = rng.uniform(0.3, 1.2, k).round(3).tolist()
    masses = rng.uniform(0.5, 5.0, k).round(3).tolist()
    coms = [round(float(rng.uniform(0, 1)) * l, 3) for l in lengths]
    inertias = rng.uniform(0.0, 0.3, k).round(3).tolist()
    root_angle, root_pos = 0.3, (0.1, -0.2)
    m = model_from_dict(tree_dict(parents, lengths, masses, coms, inertias, root_angle, root_pos))
    Mref, fref = mechanics_reference(parents, lengths, masses, coms, inertias, root_angle, root_pos)
    for _ in range(5):
        q, qd, qdd = rng.normal(size=(3, k - 1))
        M = m.mass_matrix(q)
        assert np.abs(M - np.array(Mref(q), float)).max() < 1e-10
        # Lagrange: M qdd = forcing (with tau = 0), so tau(q, qd, qdd) = M qdd - forcing.
        tau_ref = np.array(Mref(q), float) @ qdd - np.array(fref(q, qd), float).ravel()
        assert np.abs(m.inverse_dynamics(q, qd, qdd) - tau_ref).max() < 1e-10
    # and the SymPy layer agrees with itself: tau = M qdd + bias
    subs = dict(zip(m.q, q)) | dict(zip(m.qd, qd)) | dict(zip(m.qdd, qdd))
    tau_sym = np.array(m.sym_inverse_dynamics().evalf(subs=subs), float).ravel()
    lhs = (np.array(m.sym_mass_matrix().evalf(subs=subs), float) @ qdd
           + np.array(m.sym_bias().evalf(subs=subs), float).ravel())
    assert tau_sym == pytest.approx(lhs, abs=1e-10)


@st.composite
def random_trees(draw):
    k = draw(st.integers(2, 5))
    parents = [None] + [draw(st.integers(0, i - 1)) for i in range(1, k)]
    fl = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731
    lengths = [draw(fl(0.2, 1.5)) for _ in range(k)]
    masses = [draw(fl(0.2, 10.0)) for _ in range(k)]
    coms = [draw(fl(0.0, 1.0)) * l for l in lengths]
    inertias = [draw(fl(0.01, 0.5)) for _ in range(k)]  # > 0: a point mass on its joint makes M singular
    seed = draw(st.integers(0, 2**31))
    return tree_dict(parents, lengths, masses, coms, inertias, root_angle=draw(fl(-3.0, 3.0))), seed


@settings(max_examples=15, deadline=None)
@given(random_trees())
def test_random_trees_mass_matrix_and_gravity(case):
    d, seed = case
    m = model_from_dict(d)
    n = m.n_dof
    rng = np.random.default_rng(seed)
    q = rng.uniform(-math.pi, math.pi, size=(4, n))
    M = m.mass_matrix(q)
    assert np.allclose(M, np.swapaxes(M, -1, -2), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # tau(q, 0, 0) = dV/dq, by central differences of the potential energy
    zero = np.zeros(n)
    h = 1e-6
    for qi in q:
        dV = [(m.energy(qi + h * e, zero)[1] - m.energy(qi - h * e, zero)[1]) / (2 * h) for e in np.eye(n)]
        assert m.inverse_dynamics(qi, zero, zero) == pytest.approx(np.array(dV), rel=1e-6, abs=1e-6)


@settings(max_examples=6, deadline=None)
@given(random_trees())
def test_random_trees_passive_motion_conserves_energy(case):
    d, seed = case
    m = model_from_dict(d)
    n = m.n_dof
    rng = np.random.default_rng(seed)
    id_fam, mm_fam = m.family("inverse_dynamics"), m.family("mass_matrix", hessian=False)

    def rhs(t, x):
        z = np.concatenate([x, np.zeros(n)])
        bias = id_fam.value(z)
        M = mm_fam.value(z).reshape(n, n)
        return np.concatenate([x[n:], np.linalg.solve(M, -bias)])

    x0 = np.concatenate([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)])
    sol = solve_ivp(rhs, (0.0, 2.0), x0, method="DOP853", rtol=1e-11, atol=1e-11)
    assert sol.success
    T, V = m.energy(sol.y[:n].T, sol.y[n:].T)
    E = T + V
    # relative to the energy scale of the motion (E itself may cross zero)
    scale = max(abs(E[0]), T.max(), np.ptp(V), 1e-3)
    assert np.abs(E - E[0]).max() <= 1e-8 * scale


Q_T = np.deg2rad([87, 0, 0, 0, 0, 30, 0, 0, 30])


def test_handstand_static_balance(handstand_model):
    m = handstand_model
    zero = np.zeros(9)
    Fx, Fy, Mz = m.root_wrench(Q_T, zero, zero)
    W = 67.588 * 9.81
    xG = m.point("com", Q_T)[0]
    assert Fy == pytest.approx(W, rel=1e-12)
    assert Fx == pytest.approx(0.0, abs=1e-12)
    assert Mz == pytest.approx(W * xG, rel=1e-12)
    assert xG == pytest.approx(0.044, abs=1e-3)
    # the two vertical contact forces of the spec are both positive in balance
    N_A0 = Mz / 0.093
    assert 0 < N_A0 < Fy


def test_handstand_wrench_is_momentum_balance(handstand_model):
    """Root wrench = d(linear momentum)/dt + weight, and = d(angular momentum about O1)/dt + gravity moment."""
    m = handstand_model
    rng = np.random.default_rng(7)
    amp, om, ph = rng.uniform(0.2, 0.8, 9), rng.uniform(1, 4, 9), rng.uniform(0, 6, 9)
    q = lambda t: Q_T + amp * np.sin(om * t + ph)  # noqa: E731
    qd = lambda t: amp * om * np.cos(om * t + ph)  # noqa: E731
    qdd = lambda t: -amp * om**2 * np.sin(om * t + ph)  # noqa: E731

    def momenta(t):
        P, H, gx = np.zeros(2), 0.0, 0.0
        for link in m.links:
            pos, vel = m.point(f"com:{link.name}", q(t), qd(t))
            P += link.mass * vel
            H += link.mass * (pos[0] * vel[1] - pos[1] * vel[0])
            gx += link.mass * pos[0]
        omega = {}
        for link in m.links:  # absolute angular velocities down the tree
            omega[link.name] = 0.0 if link.parent is None else omega[link.parent] + qd(t)[m.joint_names.index(link.joint)]
            H += link.inertia * omega[link.name]
        return P, H, gx

    h = 1e-5
    for t in (0.1, 0.37, 0.8):
        (Pp, Hp, _), (Pm, Hm, _), (_, _, gx) = momenta(t + h), momenta(t - h), momenta(t)
        dP, dH = (Pp - Pm) / (2 * h), (Hp - Hm) / (2 * h)
        Fx, Fy, Mz = m.root_wrench(q(t), qd(t), qdd(t))
        scale = 67.588 * 9.81
        assert Fx == pytest.approx(dP[0], abs=1e-6 * scale)
        assert Fy == pytest.approx(dP[1] + 67.588 * 9.81, abs=1e-6 * scale)
        assert Mz == pytest.approx(dH + 9.81 * gx, abs=1e-6 * scale)
    # and the whole-body CoM family agrees with the mass-weighted links
    pos, vel, acc = m.point("com", q(0.2), qd(0.2), qdd(0.2))
    Fx, Fy, _ = m.root_wrench(q(0.2), qd(0.2), qdd(0.2))
    assert 67.588 * acc == pytest.approx([Fx, Fy - 67.588 * 9.81], abs=1e-9)


def test_inverse_dynamics_broadcasts(handstand_model):
    m = handstand_model
    rng = np.random.default_rng(3)
    q, qd, qdd = rng.normal(size=(3, 4, 5, 9))
    tau = m.inverse_dynamics(q, qd, qdd)
    assert tau.shape == (4, 5, 9)
    assert tau[2, 3] == pytest.approx(m.inverse_dynamics(q[2, 3], qd[2, 3], qdd[2, 3]))
    M = m.mass_matrix(q[0])
    assert M.shape == (5, 9, 9)
    # tau is linear in qdd with the mass matrix as coefficient
    assert tau[0] - m.inverse_dynamics(q[0], qd[0], 0 * qdd[0]) == pytest.approx(
        np.einsum("pij,pj->pi", M, qdd[0]), abs=1e-9)
    T, V = m.energy(q[0], qd[0])
    assert T == pytest.approx(0.5 * np.einsum("pi,pij,pj->p", qd[0], M, qd[0]), rel=1e-12)


@pytest.mark.parametrize("kind", ["inverse_dynamics", "root_wrench", "point:A6", "point:com", "energy"])
def test_model_family_derivatives_match_finite_differences(handstand_model, kind):
    fam = handstand_model.family(kind)
    rng = np.random.default_rng(11)
    z = np.concatenate([Q_T + rng.normal(scale=0.3, size=9), rng.normal(size=9), rng.normal(size=9)])
    assert_derivatives(fam, z)


def test_inverse_dynamics_sparsity(handstand_model):
    """No coupling between the two legs in M; tau linear in qdd (no qdd-qdd Hessian entries)."""
    fam = handstand_model.family("inverse_dynamics")
    jac = set(zip(fam.jac_rows.tolist(), fam.jac_cols.tolist()))
    hip_l, hip_u = 3, 6
    assert (hip_l, 18 + hip_u) not in jac and (hip_u, 18 + hip_l) not in jac
    assert (hip_l, 18 + 0) in jac
    assert not any(r >= 18 and c >= 18 for r, c in zip(fam.hess_rows, fam.hess_cols))
