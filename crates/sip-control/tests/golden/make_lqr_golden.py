"""Independent LQR reference values for sip-control's tests, computed once with SciPy.

The linear model is *not* taken from the Rust code: the paper's Eq. (EOM) is written out here
again from the paper and linearised at the upright equilibrium by complex-step differentiation
(exact to rounding). The Riccati equations are solved by SciPy (`solve_continuous_are`,
`solve_discrete_are`, Schur-vector methods), the zero-order-hold model by `cont2discrete`.

Run:  python make_lqr_golden.py > lqr.json      (numpy + scipy)
"""
import cmath
import json

import numpy as np
import scipy
import scipy.linalg as la
from scipy.signal import cont2discrete

# The paper, appendix table (weighted cart, long pendulum).
P = dict(Bp=0.0024, Beq=5.4, g=9.8, Jm=3.90e-7, Kg=3.71, Kt=0.00767, Km=0.00767,
         lp=0.3302, M=0.94, Mp=0.230, Rm=2.6, r=6.35e-3)


def eom(s, v, p=P):
    """Seed Eq. (EOM): returns (x_ddot, alpha_ddot); works on complex numbers."""
    x, a, xd, ad = s
    Bp, Beq, g, Jm, Kg, Kt, Km = p["Bp"], p["Beq"], p["g"], p["Jm"], p["Kg"], p["Kt"], p["Km"]
    lp, M, Mp, Rm, r = p["lp"], p["M"], p["Mp"], p["Rm"], p["r"]
    sa, ca = cmath.sin(a), cmath.cos(a)
    D = 4 * M * r**2 + Mp * r**2 + 4 * Jm * Kg**2 + 3 * Mp * r**2 * sa**2
    xdd = (-3 * r**2 * Bp * ca * ad / lp - 4 * Mp * lp * r**2 * sa * ad**2
           - 4 * (Rm * r**2 * Beq + Kg**2 * Kt * Km) / Rm * xd
           + 3 * Mp * r**2 * g * ca * sa + 4 * r * Kg * Kt * v / Rm) / D
    add = (-3 * (M * r**2 + Mp * r**2 + Jm * Kg**2) * Bp * ad / (Mp * lp**2)
           - 3 * Mp * r**2 * ca * sa * ad**2
           - 3 * (Rm * r**2 * Beq + Kg**2 * Kt * Km) * ca * xd / (Rm * lp)
           + 3 * (M * r**2 + Mp * r**2 + Jm * Kg**2) * g * sa / lp
           + 3 * r * Kg * Kt * ca * v / (Rm * lp)) / D
    return xdd, add


def linearise():
    h = 1e-30
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    for j in range(4):
        s = [0j] * 4
        s[j] = 1j * h
        xdd, add = eom(s, 0j)
        A[2, j], A[3, j] = xdd.imag / h, add.imag / h
    xdd, add = eom([0j] * 4, 1j * h)
    B = np.array([[0.0], [0.0], [xdd.imag / h], [add.imag / h]])
    return A, B


def main():
    A, B = linearise()
    dt = 0.02
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(4), np.zeros((4, 1))), dt, method="zoh")
    cases = []
    for name, q, r in [("quanser", [0.75, 4.0, 0.0, 0.0], 3e-4), ("quanser_manual", [35.0, 350.0, 0.1, 0.1], 0.02)]:
        Q, R = np.diag(q), np.array([[r]])
        X = la.solve_continuous_are(A, B, Q, R)
        K = np.linalg.solve(R, B.T @ X)
        Xd = la.solve_discrete_are(Ad, Bd, Q, R)
        Kd = np.linalg.solve(R + Bd.T @ Xd @ Bd, Bd.T @ Xd @ Ad)
        cases.append(dict(name=name, q=q, r=r, k_continuous=K.ravel().tolist(), k_discrete=Kd.ravel().tolist(),
                          eig_continuous=sorted(np.linalg.eigvals(A - B @ K).real.tolist()),
                          eig_discrete_abs=sorted(np.abs(np.linalg.eigvals(Ad - Bd @ Kd)).tolist())))
    out = dict(tool=f"numpy {np.__version__}, scipy {scipy.__version__}", dt=dt, A=A.tolist(), B=B.ravel().tolist(),
               Ad=Ad.tolist(), Bd=Bd.ravel().tolist(), cases=cases)
    print(json.dumps(out, indent=None))


if __name__ == "__main__":
    main()
