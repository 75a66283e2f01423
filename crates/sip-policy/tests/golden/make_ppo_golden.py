"""Independent reference for PPO's clipped-surrogate gradient and the value loss of sip-policy
(tests/train.rs::ppo_golden_*, value_golden_*).

Written directly in numpy matrix form, separately from the Rust code. Policy: as make_golden.py
(Z1 = S W1^T + b1, A1 = relu(Z1), O = A1 W2^T + b2, mu = O0 ms, sigma = softplus(O1) ss + floor).
PPO: r = exp(logp - logp_old), L = -mean(min(r A, clip(r, 1-c, 1+c) A)) - eps mean(H); the
gradient flows through r only where the unclipped term is the minimum. Value: V = w2 . relu(W1 s
+ b1) + b2 L = mean(0.5 (V - R)^2).

Run `python3 make_ppo_golden.py` and paste its output into tests/train.rs. The numbers there
were produced this way with numpy 2.x, float64.
"""
import numpy as np

W1 = np.array([[0.5, -1.2, 0.3, 0.8], [-0.7, 2.0, -0.4, 0.1], [0.9, 0.6, 1.1, -1.5]])
b1 = np.array([0.1, -0.2, 0.05])
W2 = np.array([[1.3, -0.8, 0.6], [-0.4, 0.7, 0.2]])
b2 = np.array([0.02, -0.3])
obs_scale = np.array([2.0, 1.0, 0.5, 1.0])
ms, ss, floor = 10.0, 10.0, 1e-3
S_raw = np.array([[0.01, 0.02, -0.03, 0.04], [0.1, -0.05, 0.2, 0.3], [-0.2, 0.1, 0.05, -0.4], [0.3, 0.15, -0.1, 0.6]])
a = np.array([0.5, -2.0, 3.0, -1.0])
logp_old = np.array([-2.2, -3.9, -2.6, -2.4])
adv = np.array([1.2, -0.4, 0.9, -1.3])
clip, eps = 0.2, 0.01

S = S_raw * obs_scale
Z1 = S @ W1.T + b1
A1 = np.maximum(Z1, 0.0)
O = A1 @ W2.T + b2
mu = O[:, 0] * ms
sigma = np.logaddexp(0.0, O[:, 1]) * ss + floor
logp = -0.5 * ((a - mu) / sigma) ** 2 - np.log(sigma) - 0.5 * np.log(2 * np.pi)
H = np.log(sigma * np.sqrt(2 * np.pi * np.e))
r = np.exp(logp - logp_old)
surr = np.minimum(r * adv, np.clip(r, 1 - clip, 1 + clip) * adv)
n = len(a)
L = -surr.mean() - eps * H.mean()
active = (r * adv) <= (np.clip(r, 1 - clip, 1 + clip) * adv)
dL_dlogp = -(adv * r * active) / n
dL_dmu = dL_dlogp * (a - mu) / sigma**2
dL_dsigma = dL_dlogp * ((a - mu) ** 2 / sigma**3 - 1 / sigma) - (eps / n) / sigma
dO = np.stack([dL_dmu * ms, dL_dsigma * ss / (1 + np.exp(-O[:, 1]))], axis=1)
gW2 = dO.T @ A1
gb2 = dO.sum(axis=0)
dZ1 = (dO @ W2) * (Z1 > 0)
gW1 = dZ1.T @ S
gb1 = dZ1.sum(axis=0)
print("ppo loss", repr(float(L)), "clipped", int((~active).sum()))
print("ppo grad", ", ".join(repr(float(x)) for x in np.concatenate([gW1.ravel(), gb1, gW2.ravel(), gb2])))

V1 = np.array([[0.3, -0.5, 0.2, 0.1], [-0.6, 0.4, 0.8, -0.2]])
c1 = np.array([0.05, -0.1])
v2 = np.array([0.7, -1.1])
c2 = 0.3
R = np.array([1.0, -0.5, 2.0, 0.25])
Zv = S_raw @ V1.T + c1
Av = np.maximum(Zv, 0.0)
V = Av @ v2 + c2
Lv = np.mean(0.5 * (V - R) ** 2)
dv = (V - R) / n
gv2 = Av.T @ dv
gc2 = dv.sum()
dZ = np.outer(dv, v2) * (Zv > 0)
gV1 = dZ.T @ S_raw
gc1 = dZ.sum(axis=0)
print("value loss", repr(float(Lv)))
print("value grad", ", ".join(repr(float(x)) for x in np.concatenate([gV1.ravel(), gc1, gv2, [gc2]])))
