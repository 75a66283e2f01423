"""`sip export` checked from Python: the MATLAB v5 file with SciPy, the ONNX model with the
`onnx` checker and onnxruntime, both against the Rust inference."""

import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import scipy.io

import sip_py
from conftest import ROOT

FIXTURE = ROOT / "tests" / "fixtures" / "policy_h16.json"
DEEP = ROOT / "tests" / "fixtures" / "policy_deep.json"
#: A hand-made 6-8-2 network on the double pendulum's layout (`dip_state`).
DIP = ROOT / "tests" / "fixtures" / "policy_dip.json"
#: A hand-made 8-12-8-2 network (tanh, relu) on the double swing-up's layout (`dip_sin_cos`).
DIP_SWING = ROOT / "tests" / "fixtures" / "policy_dip_swingup.json"


@pytest.fixture(scope="module", params=["fixture", "trained", "deep", "dip", "dip_swing"])
def weights(request, tmp_path_factory):
    if request.param == "fixture":
        return FIXTURE
    if request.param == "deep":
        return DEEP
    if request.param == "dip":
        return DIP
    if request.param == "dip_swing":
        return DIP_SWING
    path = tmp_path_factory.mktemp("trained") / "policy.json"
    sip_py.train(seed=0)["policy"].save(path)
    return path


def export(sip_cli, weights, fmt, out):
    res = sip_cli("export", "--weights", str(weights), "--format", fmt, "--out", str(out))
    assert res.returncode == 0, res.stderr


def observations(n=1000):
    rng = np.random.default_rng(42)
    return np.column_stack(
        [rng.uniform(-0.4, 0.4, n), rng.uniform(-0.25, 0.25, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)]
    ).astype(np.float32)


def test_mat_file_reads_back_with_equal_arrays(sip_cli, weights, tmp_path):
    export(sip_cli, weights, "matlab", tmp_path)
    mat = scipy.io.loadmat(tmp_path / "sip_policy.mat")
    w = json.loads(weights.read_text())
    if w["version"] == 2:
        for i, layer in enumerate(w["layers"], 1):
            assert np.array_equal(mat[f"W{i}"], np.array(layer["W"]))
            assert np.array_equal(mat[f"b{i}"].ravel(), np.array(layer["b"]))
        assert mat["layers"].item() == len(w["layers"])
        assert np.array_equal(mat["obs_scale"].ravel(), np.array(w["obs_scale"]))
        return
    h = len(w["b1"])
    assert mat["W1"].shape == (h, 4) and np.array_equal(mat["W1"], np.array(w["W1"]))
    assert np.array_equal(mat["b1"].ravel(), np.array(w["b1"]))
    assert mat["W2"].shape == (2, h) and np.array_equal(mat["W2"], np.array(w["W2"]))
    assert np.array_equal(mat["b2"].ravel(), np.array(w["b2"]))
    s = w
    assert np.array_equal(mat["obs_scale"].ravel(), np.array(s["obs_scale"]))
    for k in ["mean_scale", "std_scale", "std_floor"]:
        assert mat[k].item() == s[k]
    # A version-1 file is the two-layer network of version 2: one exporter for both.
    assert mat["layers"].item() == 2


def test_onnx_model_passes_the_checker_and_matches_rust(sip_cli, weights, tmp_path):
    export(sip_cli, weights, "onnx", tmp_path)
    path = tmp_path / "sip_policy.onnx"
    model = onnx.load(path)
    onnx.checker.check_model(model, full_check=True)
    ops = [n.op_type for n in model.graph.node]
    if weights == DEEP:
        assert ops[:7] == ["Slice", "Slice", "Slice", "Sin", "Cos", "Concat", "Mul"], ops
        assert ops.count("Tanh") == 1 and ops.count("Relu") == 1 and ops.count("Gemm") == 3
    elif weights == DIP_SWING:
        assert ops[:10] == ["Slice"] * 4 + ["Sin", "Cos", "Sin", "Cos", "Concat", "Mul"], ops
        assert ops.count("Tanh") == 1 and ops.count("Relu") == 1 and ops.count("Gemm") == 3
    else:
        assert ops[:4] == ["Mul", "Gemm", "Relu", "Gemm"]
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    obs = observations()
    if weights in (DIP, DIP_SWING):
        # The double pendulum's six states: a second link's angle and rate beside the first.
        obs = np.column_stack([obs[:, :2], -0.5 * obs[:, 1], obs[:, 2:], 0.7 * obs[:, 3]]).astype(np.float32)
    if weights == DIP_SWING:
        obs[:, 1:3] *= 40.0  # both links over several turns
    if weights == DEEP:
        obs[:, 1] *= 30.0  # the whole circle, several turns
    mean, std = sess.run(["mean", "std"], {"obs": obs})
    assert mean.shape == (1000, 1) and std.shape == (1000, 1)
    rm, rs = sip_py.Policy.load(weights).distribution(obs)
    np.testing.assert_allclose(mean[:, 0], rm, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(std[:, 0], rs, rtol=1e-5, atol=1e-5)
    # Any batch size: the batch dimension is symbolic.
    one, _ = sess.run(["mean", "std"], {"obs": obs[:1]})
    assert one.shape == (1, 1)
