"""The double pendulum's equations of motion against an independent derivation: the Lagrangian
written from the bodies' positions, differentiated by SymPy, solved numerically for the
accelerations, at 10 000 random states (issue 29: relative error at most 1e-9).

The derivation shares nothing with the Rust code but the physics: the centres of mass of the
lower rod, the joint block and the upper rod; each rod's inertia about its own centre (a uniform
rod, one third of m l^2 for a rod whose centre is l from its end); the rotor's kinetic energy
through the gearbox; the motor's force and back-EMF, the cart's, the pivot's and the joint's
viscous damping as a Rayleigh dissipation function.
"""

import json

import numpy as np
import pytest
import sympy

from sip_py import _native


def derive():
    t = sympy.symbols("t")
    x, a1, a2 = (sympy.Function(n)(t) for n in ("x", "a1", "a2"))
    names = "M Jm Kg Kt Km Rm r Beq Bp Mp lp L1 Mj M2 l2 B2 g V"
    (M, Jm, Kg, Kt, Km, Rm, r, Beq, Bp, Mp, lp, L1, Mj, M2, l2, B2, g, V) = sympy.symbols(names)
    q = [x, a1, a2]
    qd = [sympy.diff(v, t) for v in q]
    # Positions (right positive, up positive; a link at angle a from upright leans to -x).
    p1 = (x - lp * sympy.sin(a1), lp * sympy.cos(a1))
    pj = (x - L1 * sympy.sin(a1), L1 * sympy.cos(a1))
    p2 = (pj[0] - l2 * sympy.sin(a2), pj[1] + l2 * sympy.cos(a2))

    def kinetic(m, p):
        return m / 2 * (sympy.diff(p[0], t) ** 2 + sympy.diff(p[1], t) ** 2)

    rotor = Jm / 2 * (Kg * qd[0] / r) ** 2
    T = (M / 2 * qd[0] ** 2 + rotor + kinetic(Mp, p1) + Mp * lp**2 / 6 * qd[1] ** 2 + kinetic(Mj, pj)
         + kinetic(M2, p2) + M2 * l2**2 / 6 * qd[2] ** 2)
    U = g * (Mp * p1[1] + Mj * pj[1] + M2 * p2[1])
    L = T - U
    R = (Beq + Kg**2 * Kt * Km / (Rm * r**2)) / 2 * qd[0] ** 2 + Bp / 2 * qd[1] ** 2 + B2 / 2 * (qd[2] - qd[1]) ** 2
    Q = [Kg * Kt * V / (Rm * r), 0, 0]
    eqs = [sympy.diff(sympy.diff(L, qd[i]), t) - sympy.diff(L, q[i]) + sympy.diff(R, qd[i]) - Q[i] for i in range(3)]
    # Plain symbols for the numbers.
    xs = sympy.symbols("x a1 a2 xd a1d a2d xdd a1dd a2dd")
    subs = {}
    for i in range(3):
        subs[sympy.diff(q[i], t, 2)] = xs[6 + i]
    for i in range(3):
        subs[sympy.diff(q[i], t)] = xs[3 + i]
    for i in range(3):
        subs[q[i]] = xs[i]
    eqs = [sympy.expand(e.subs(subs)) for e in eqs]
    qdd = xs[6:]
    mass = sympy.Matrix([[e.coeff(a) for a in qdd] for e in eqs])
    rest = sympy.Matrix([e.subs({a: 0 for a in qdd}) for e in eqs])
    args = list(xs[:6]) + [M, Jm, Kg, Kt, Km, Rm, r, Beq, Bp, Mp, lp, L1, Mj, M2, l2, B2, g, V]
    mass_f = [[sympy.lambdify(args, mass[i, j], "numpy") for j in range(3)] for i in range(3)]
    rest_f = [sympy.lambdify(args, rest[i], "numpy") for i in range(3)]
    return mass_f, rest_f


def reference(states, volts, p):
    mass_f, rest_f = derive()
    ip, u = p["ip02"], p["upper"]
    consts = [ip["m"], ip["jm"], ip["kg"], ip["kt"], ip["km"], ip["rm"], ip["r"], ip["beq"], ip["bp"], ip["mp"],
              ip["lp"], u["joint_at"], u["joint_mass"], u["m2"], u["l2"], u["b2"], ip["g"]]
    cols = [states[:, i] for i in range(6)]
    n = len(states)

    def entry(f):
        return np.broadcast_to(np.asarray(f(*cols, *consts, volts), dtype=float), (n,))

    m = np.stack([np.stack([entry(mass_f[i][j]) for j in range(3)], axis=-1) for i in range(3)], axis=-2)
    r = np.stack([entry(rest_f[i]) for i in range(3)], axis=-1)
    return np.linalg.solve(m, -r[..., None])[..., 0]


@pytest.mark.parametrize("perturb", [False, True])
def test_the_double_pendulum_matches_an_independent_lagrangian_derivation(perturb):
    rng = np.random.default_rng(29)
    p = json.loads(_native.dip_default_params())
    if perturb:
        # Another plant: every parameter of the links and the cart off the defaults.
        for k in ("m", "jm", "beq", "bp", "mp", "lp", "rm"):
            p["ip02"][k] *= rng.uniform(0.6, 1.4)
        for k in ("joint_at", "joint_mass", "m2", "l2", "b2"):
            p["upper"][k] *= rng.uniform(0.6, 1.4)
    n = 10_000
    states = np.column_stack([
        rng.uniform(-0.4, 0.4, n), rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(-2, 2, n), rng.uniform(-10, 10, n), rng.uniform(-15, 15, n),
    ])
    volts = rng.uniform(-10, 10, n)
    got = _native.dip_accelerations(states, volts, json.dumps(p))
    want = reference(states, volts, p)
    rel = np.linalg.norm(got - want, axis=1) / np.linalg.norm(want, axis=1)
    assert rel.max() <= 1e-9, f"worst relative error {rel.max():.3g} at {states[rel.argmax()]}"


def test_bad_states_and_parameters_are_refused():
    good = np.zeros((2, 6))
    with pytest.raises(ValueError, match="shape"):
        _native.dip_accelerations(np.zeros((2, 4)), np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        _native.dip_accelerations(np.full((2, 6), np.nan), np.zeros(2))
    p = json.loads(_native.dip_default_params())
    p["upper"]["m2"] = -1.0
    with pytest.raises(ValueError, match="m2"):
        _native.dip_accelerations(good, np.zeros(2), json.dumps(p))


def test_the_double_pendulum_lqr_matches_scipy():
    """The six-state LQR (continuous and discrete at 50 Hz) against SciPy's Riccati solvers on
    the same linearisation (python-control's `lqr`/`dlqr` call the same SciPy routines when
    slycot is absent), and the linearisation against central differences of the equations."""
    import scipy.linalg as scipy_linalg
    from scipy.signal import cont2discrete

    a, b = _native.dip_linearize()
    h = 1e-6
    for j in range(6):
        up, down = np.zeros((1, 6)), np.zeros((1, 6))
        up[0, j], down[0, j] = h, -h
        d = (_native.dip_accelerations(up, np.zeros(1)) - _native.dip_accelerations(down, np.zeros(1)))[0] / (2 * h)
        np.testing.assert_allclose(a[3:, j], d, rtol=1e-6, atol=1e-6)
    q, r = [10.0, 100.0, 100.0, 0.0, 0.0, 0.0], 0.01
    qm, rm = np.diag(q), np.array([[r]])
    bm = b.reshape(6, 1)
    x = scipy_linalg.solve_continuous_are(a, bm, qm, rm)
    want = (bm.T @ x / r).ravel()
    np.testing.assert_allclose(_native.dip_lqr(q, r), want, rtol=1e-7)
    ad, bd, *_ = cont2discrete((a, bm, np.eye(6), np.zeros((6, 1))), 0.02, method="zoh")
    xd = scipy_linalg.solve_discrete_are(ad, bd, qm, rm)
    want = np.linalg.solve(rm + bd.T @ xd @ bd, bd.T @ xd @ ad).ravel()
    np.testing.assert_allclose(_native.dip_lqr(q, r, dt=0.02), want, rtol=1e-7)
    with pytest.raises(ValueError, match="stabilising"):
        _native.dip_lqr([0.0, 100.0, 100.0, 0.0, 0.0, 0.0], r)
