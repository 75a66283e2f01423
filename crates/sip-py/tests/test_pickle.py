"""Pickling and copying: environments, vector environments and policies continue bit for bit
after a round trip through pickle, cloudpickle (how SubprocVecEnv and Ray send them) and
copy.deepcopy; a state from another format version is refused clearly. And the float32 option."""

import copy
import pickle

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import sip_py
from sip_py import SipEnv, SipVectorEnv


def _run(env, actions):
    out = []
    for a in actions:
        o, r, term, trunc, info = env.step(a)
        out.append((o.tobytes(), r, term, trunc, info.get("voltage")))
        if term or trunc:
            out.append(env.reset()[0].tobytes())
    return out


@pytest.mark.parametrize("kw", [{}, sip_py.rig_conditions(), {"task": "swingup", "max_steps": 100}])
def test_a_pickled_env_continues_bit_for_bit(kw):
    env = SipEnv(**kw)
    env.reset(seed=3)
    for _ in range(4):
        env.step(np.array([1.0]))
    actions = [np.array([v]) for v in np.random.default_rng(0).uniform(-5, 5, 400)]
    copies = [pickle.loads(pickle.dumps(env)), cloudpickle.loads(cloudpickle.dumps(env)), copy.deepcopy(env)]
    ref = _run(env, actions)
    for c in copies:
        assert _run(c, actions) == ref
    assert any(isinstance(x, bytes) for x in ref), "an episode ended and reset from the copied generator"


def test_a_wrapped_gym_make_env_pickles_with_its_wrappers():
    env = gym.make("sip_py/QuanserSIP-v0")
    env.reset(seed=5)
    env.step(np.array([1.0]))
    c = cloudpickle.loads(cloudpickle.dumps(env))
    for _ in range(50):
        a = np.array([0.5])
        r1, r2 = env.step(a), c.step(a)
        assert r1[0].tobytes() == r2[0].tobytes() and r1[1:4] == r2[1:4]
        if r1[2] or r1[3]:
            break


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_a_pickled_vector_env_continues_bit_for_bit(mode):
    v = SipVectorEnv(8, autoreset_mode=mode, **sip_py.rig_conditions(), max_steps=40)
    v.reset(seed=1)
    for _ in range(30):
        v.step(np.full((8, 1), 0.5))
    c = pickle.loads(pickle.dumps(v))
    d = copy.deepcopy(v)
    assert c.metadata["autoreset_mode"] == mode
    rng = np.random.default_rng(2)
    for _ in range(200):
        a = rng.uniform(-5, 5, (8, 1))
        r1, r2, r3 = v.step(a), c.step(a), d.step(a)
        for x, y, z in zip(r1[:4], r2[:4], r3[:4]):
            assert x.tobytes() == y.tobytes() == z.tobytes()


def test_a_pickled_policy_infers_the_same():
    p = sip_py.train(preset="nominal", seed=0, max_trials=5)["policy"]
    q = pickle.loads(pickle.dumps(p))
    obs = np.random.default_rng(0).normal(size=(32, 4)) * 0.1
    assert np.array_equal(p.mean_action(obs), q.mean_action(obs))
    assert q.to_json() == p.to_json()
    assert copy.deepcopy(p).to_json() == p.to_json()


def test_a_state_of_another_version_or_garbage_is_refused_clearly():
    env = SipEnv()
    fn, (blob,) = env.native.__reduce__()
    with pytest.raises(ValueError, match="version 99"):
        fn(blob.replace('"version":1', '"version":99', 1))
    with pytest.raises(ValueError, match="not a sip_py.NativeEnv state"):
        fn(blob.replace('"sip_py.NativeEnv"', '"sip_py.NativeVectorEnv"', 1))
    with pytest.raises(ValueError, match="cannot unpickle"):
        fn("{not json")
    vfn, (vblob,) = SipVectorEnv(3).native.__reduce__()
    with pytest.raises(ValueError, match="cannot unpickle"):
        vfn(vblob.replace('"x":[', '"x":[0.0,', 1))  # one lane more in x than elsewhere


def test_a_tampered_pickle_is_refused_when_loaded_never_a_panic_in_step():
    # Issue 26.6: a delay line's position past its length made `step()` raise a Rust
    # PanicException, which `except Exception` does not catch. The restored state is checked.
    import json

    env = SipEnv(action_delay=2)
    env.reset(seed=0)
    fn, (blob,) = env.native.__reduce__()
    doc = json.loads(blob)
    lane = doc["env"][0]["lane"] if isinstance(doc["env"], list) else doc["env"]["lane"]
    lane["head"] = 99
    with pytest.raises(ValueError, match="delay line"):
        fn(json.dumps(doc))
    vfn, (vblob,) = SipVectorEnv(2, action_delay=2).native.__reduce__()
    vdoc = json.loads(vblob)
    vdoc["env"]["lanes"][1]["head"] = 7
    with pytest.raises(ValueError, match="delay line"):
        vfn(json.dumps(vdoc))
    # The double pendulum's batch: a lane's delay line, a buffer of another length, a lane of
    # another configuration.
    dfn, (dblob,) = sip_py.DipVectorEnv(2, action_delay=2).native.__reduce__()
    for tamper, needle in [
        (lambda d: d["env"]["envs"][1].__setitem__("head", 7), "delay line"),
        (lambda d: d["env"]["rewards"].append(0.0), "length"),
        (lambda d: d["env"]["envs"][1]["cfg"].__setitem__("x_limit", 0.3), "configuration"),
    ]:
        ddoc = json.loads(dblob)
        tamper(ddoc)
        with pytest.raises(ValueError, match=needle):
            dfn(json.dumps(ddoc))
    assert dfn(dblob).num_envs == 2


def test_float32_spaces_and_observations():
    env = SipEnv(dtype=np.float32)
    assert env.observation_space.dtype == np.float32 and env.action_space.dtype == np.float32
    o, _ = env.reset(seed=0)
    assert o.dtype == np.float32 and env.observation_space.contains(o)
    o2 = env.step(np.array([1.0], dtype=np.float32))[0]
    assert o2.dtype == np.float32
    ref = SipEnv()
    r0, _ = ref.reset(seed=0)
    assert np.array_equal(o, r0.astype(np.float32)), "the simulation stays float64; only the view is float32"
    v = SipVectorEnv(4, dtype=np.float32, autoreset_mode=AutoresetMode.SAME_STEP, max_steps=3)
    ov, _ = v.reset(seed=0)
    assert ov.dtype == np.float32 and v.single_observation_space.dtype == np.float32
    for _ in range(3):
        out = v.step(np.zeros((4, 1), np.float32))
    assert out[0].dtype == np.float32 and out[4]["final_obs"][0].dtype == np.float32
    with pytest.raises(sip_py.ConfigError, match="dtype"):
        SipEnv(dtype=np.int32)


def test_the_vector_env_renders_every_sub_environment():
    v = gym.make_vec("sip_py/QuanserSIP-v0", num_envs=3, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    v.reset(seed=0)
    frames = v.render()
    assert len(frames) == 3 and all(f.shape == (400, 600, 3) and f.dtype == np.uint8 for f in frames)
    single = SipEnv(render_mode="rgb_array")
    single.reset(seed=0)
    assert np.array_equal(frames[0], single.render())


def test_allocations_beyond_memory_are_refused_with_a_documented_cap():
    # Issue 26.6: `simulate` of 5e7 voltages, `SipVectorEnv(2**24)` and a 5e7-row `mean_action`
    # aborted the interpreter. Each now names its cap (the inputs are views: nothing is copied).
    with pytest.raises(sip_py.ConfigError, match="num_envs must be between 1 and 1048576"):
        SipVectorEnv(2**21)
    many = np.broadcast_to(np.zeros(1), (10_000_001,))
    with pytest.raises(ValueError, match="at most 10000000 voltages"):
        sip_py.simulate([0.0, 0.0, 0.0, 0.0], many)
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[3]
    pol = sip_py.Policy.load(root / "tests" / "fixtures" / "policy_h16.json")
    rows = np.broadcast_to(np.zeros(4), (10_000_001, 4))
    with pytest.raises(ValueError, match="at most 10000000 observations"):
        pol.mean_action(rows)
