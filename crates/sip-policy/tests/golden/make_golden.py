"""Independent reference for the VPG loss gradient of sip-policy (tests/train.rs::golden_*).

Written directly in numpy matrix form, separately from the Rust code: forward
Z1 = S W1^T + b1, A1 = relu(Z1), O = A1 W2^T + b2; mu = O0 * ms;
sigma = softplus(O1) * ss + floor; L = -sum w log N(a; mu, sigma) - eps sum ln(sigma sqrt(2 pi e)).
Gradients by the chain rule in matrix form.

Run `python3 make_golden.py` and paste its output into tests/train.rs (GOLDEN_*). The numbers in
the Rust test were produced this way with numpy 2.x, float64.
"""
import numpy as np

W1 = np.array([[0.5, -1.2, 0.3, 0.8], [-0.7, 2.0, -0.4, 0.1], [0.9, 0.6, 1.1, -1.5]])
b1 = np.array([0.1, -0.2, 0.05])
W2 = np.array([[1.3, -0.8, 0.6], [-0.4, 0.7, 0.2]])
b2 = np.array([0.02, -0.3])
obs_scale = np.array([2.0, 1.0, 0.5, 1.0])
ms, ss, floor, eps = 10.0, 10.0, 1e-3, 0.05
S_raw = np.array([[0.01, 0.02, -0.03, 0.04], [0.1, -0.05, 0.2, 0.3], [-0.2, 0.1, 0.05, -0.4], [0.3, 0.15, -0.1, 0.6]])
a = np.array([0.5, -2.0, 3.0, -1.0])
w = np.array([1.2, 0.4, -0.3, -1.3])

S = S_raw * obs_scale
Z1 = S @ W1.T + b1
A1 = np.maximum(Z1, 0.0)
O = A1 @ W2.T + b2
mu = O[:, 0] * ms
sp = np.logaddexp(0.0, O[:, 1])
sigma = sp * ss + floor
logp = -0.5 * ((a - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)
H = np.log(sigma * np.sqrt(2 * np.pi * np.e))
L = -(w * logp).sum() - eps * H.sum()

dL_dmu = -w * (a - mu) / sigma**2
dL_dsigma = -w * ((a - mu) ** 2 / sigma**3 - 1 / sigma) - eps / sigma
dO = np.stack([dL_dmu * ms, dL_dsigma * ss / (1 + np.exp(-O[:, 1]))], axis=1)
gW2 = dO.T @ A1
gb2 = dO.sum(axis=0)
dZ1 = (dO @ W2) * (Z1 > 0)
gW1 = dZ1.T @ S
gb1 = dZ1.sum(axis=0)

np.set_printoptions(precision=17)
print("loss", repr(float(L)))
print("gW1", ", ".join(repr(float(x)) for x in gW1.ravel()))
print("gb1", ", ".join(repr(float(x)) for x in gb1))
print("gW2", ", ".join(repr(float(x)) for x in gW2.ravel()))
print("gb2", ", ".join(repr(float(x)) for x in gb2))
