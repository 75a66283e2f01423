"""SipEnv and SipVectorEnv: Gymnasium conformance, determinism, equality with Rust, bad input."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sip_py
from sip_py import ConfigError, EpisodeOverError, SipEnv, SipError, SipVectorEnv

ACTION_WARNING = "symmetric and normalized space"
# check_env cannot try other render modes of an env built without gymnasium.make (no spec).
NO_SPEC_WARNING = "not having a spec"


def checker_warnings(env):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=False)
    return [str(w.message) for w in caught if NO_SPEC_WARNING not in str(w.message)]


def test_check_env_passes_with_only_the_documented_warning():
    # Volts as the action: Gymnasium recommends [-1, 1] Boxes (documented; normalized_actions=True).
    msgs = checker_warnings(SipEnv())
    assert all(ACTION_WARNING in m for m in msgs), msgs
    assert checker_warnings(SipEnv(normalized_actions=True)) == []
    assert checker_warnings(SipEnv(render_mode="rgb_array", normalized_actions=True, sensor_noise=(1e-3, 1e-3, 0, 0))) == []


def test_check_env_on_gymnasium_make():
    env = gym.make("sip_py/QuanserSIP-v0", normalized_actions=True)
    assert env.spec.max_episode_steps == 500
    assert checker_warnings(env.unwrapped) == []
    # On the wrapped env the checker only adds its advice to check the unwrapped one.
    msgs = checker_warnings(env)
    assert all("different from the unwrapped" in m for m in msgs), msgs
    env = gym.make("sip_py/QuanserSIP-v0", dt=0.01, params={"lp": 0.3})
    assert env.unwrapped.config["dt"] == 0.01 and env.unwrapped.config["params"]["lp"] == 0.3


def test_time_limit_and_termination():
    env = gym.make("sip_py/QuanserSIP-v0")
    env.reset(seed=0, options={"state": [0, 0, 0, 0]})
    # Exactly upright and at rest with 0 V: an equilibrium, survives to the 500-step limit.
    for k in range(500):
        obs, r, term, trunc, info = env.step(np.array([0.0]))
        assert not term
        assert trunc == (k == 499)
    env = SipEnv()
    env.reset(seed=0, options={"state": [0, 0.1, 0, 0]})
    for k in range(200):
        obs, r, term, trunc, _ = env.step(np.array([0.0]))
        if term:
            break
    assert term and r == 0.0 and abs(obs[1]) > math.radians(12)
    with pytest.raises(EpisodeOverError):
        env.step(np.array([0.0]))


def test_seeded_resets_and_rollouts_are_reproducible():
    def rollout(seed):
        env = SipEnv(sensor_noise=(1e-3, 1e-3, 0, 0), play=0.2)
        out = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(1)
        for _ in range(300):
            obs, _, term, trunc, _ = env.step(rng.uniform(-10, 10, size=1))
            out.append(obs)
            if term or trunc:
                out.append(env.reset()[0])
        return np.array(out)

    a, b, c = rollout(5), rollout(5), rollout(6)
    assert a.tobytes() == b.tobytes()
    assert a.tobytes() != c.tobytes()


def test_unseeded_first_reset_uses_np_random():
    env = SipEnv()
    env.reset(seed=None)
    assert env.np_random_seed is not None


def test_python_trajectory_equals_rust_cli_bit_for_bit(sip_cli, tmp_path):
    rng = np.random.default_rng(0)
    volts = rng.uniform(-12, 12, size=200)
    path = tmp_path / "v.txt"
    path.write_text("\n".join(repr(float(v)) for v in volts) + "\n")
    for integ in ["semi-implicit", "explicit", "rk4"]:
        res = sip_cli("simulate", "--initial", "0.01,0.05,-0.02,0.1", "--voltages", str(path), "--integrator", integ, "--no-termination")
        assert res.returncode == 0, res.stderr
        rows = [line.split(",") for line in res.stdout.strip().splitlines()[1:]]
        rust = np.array([[float(v) for v in r[2:6]] for r in rows])
        py = sip_py.simulate([0.01, 0.05, -0.02, 0.1], volts, integrator=integ)
        assert py.shape == (201, 4) and py.dtype == np.float64
        assert py.tobytes() == rust.tobytes(), integ


def test_env_steps_equal_the_open_loop_simulation():
    volts = -0.5 * np.ones(30)
    traj = sip_py.simulate([0.0, 0.02, 0.0, 0.0], volts, terminate=True)
    assert len(traj) == 31  # still balanced: the comparison covers every step
    env = SipEnv(max_steps=0)
    env.reset(seed=0, options={"state": [0.0, 0.02, 0.0, 0.0]})
    for k, v in enumerate(volts):
        obs, *_ = env.step(np.array([v]))
        assert obs.tobytes() == traj[k + 1].tobytes()


def test_normalized_actions_scale_to_volts():
    env = SipEnv(normalized_actions=True)
    assert env.action_space.low[0] == -1.0
    env.reset(seed=0)
    *_, info = env.step(np.array([0.5]))
    assert info["voltage"] == 5.0
    env = SipEnv()
    env.reset(seed=0)
    assert env.step(np.array([25.0]))[4]["voltage"] == 10.0


def test_info_carries_true_state_with_sensor_models():
    env = SipEnv(quantize=True, velocity_filter=50.0, sensor_noise=(1e-3, 2e-3, 0, 0))
    obs, info = env.reset(seed=1)
    assert "state" in info and not np.array_equal(obs, info["state"])
    obs, _, _, _, info = env.step(np.array([1.0]))
    assert set(info) == {"voltage", "state"}
    assert np.array_equal(info["state"], env.state)
    assert "state" not in SipEnv().reset(seed=1)[1]


def test_render_rgb_array():
    env = SipEnv(render_mode="rgb_array")
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    a = env.render()
    assert a.shape == (400, 600, 3) and a.dtype == np.uint8
    env.reset(seed=0, options={"state": [0.0, 0.15, 0.0, 0.0]})
    b = env.render()
    assert not np.array_equal(a, b)
    # Upright: the pole is a vertical bar above the cart centre (pole colour), white beside it.
    assert tuple(a[150, 300]) == (202, 152, 101)
    assert tuple(a[150, 380]) == (255, 255, 255)
    # Leaning left (positive alpha): pole colour left of centre at that height.
    assert tuple(b[150, 300]) == (255, 255, 255)
    assert (b[150, :300] == (202, 152, 101)).all(axis=1).any()
    with pytest.warns(UserWarning, match="render_mode"):
        assert SipEnv().render() is None


@pytest.mark.parametrize(
    "action, exc",
    [
        (np.array([1.0, 2.0]), ValueError),
        (np.array([[1.0]]), ValueError),
        (np.array(1.0), ValueError),
        (1.0, ValueError),
        (np.array([np.nan]), ValueError),
        (np.array([np.inf]), ValueError),
        ([float("nan")], ValueError),
        (np.array(["a"]), TypeError),
        (np.array([1 + 2j]), TypeError),
        (np.array([True]), TypeError),
        ("1.0", TypeError),
        ([True], TypeError),
        (None, TypeError),
    ],
)
def test_bad_actions(action, exc):
    env = SipEnv()
    env.reset(seed=0)
    before = env.state.copy()
    with pytest.raises(exc):
        env.step(action)
    # Nothing changed: the episode goes on.
    assert np.array_equal(env.state, before)
    env.step(np.array([0.0]))


def test_good_action_forms():
    env = SipEnv()
    env.reset(seed=0)
    for a in [np.array([1.0]), np.array([1.0], dtype=np.float32), np.array([1]), [1.0], (1,)]:
        assert env.step(a)[4]["voltage"] == 1.0


@pytest.mark.parametrize("seed, exc", [(-1, ValueError), (2**64, ValueError), (1.5, TypeError), ("3", TypeError), (True, TypeError)])
def test_bad_seeds(seed, exc):
    with pytest.raises(exc):
        SipEnv().reset(seed=seed)
    with pytest.raises(exc):
        SipVectorEnv(2).reset(seed=seed)


def test_large_seeds_are_fine():
    SipEnv().reset(seed=2**64 - 1)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"params": {"lp": -1.0}}, "lp"),
        ({"params": {"nope": 1.0}}, "nope"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "finite"),
        ({"integrator": "leapfrog"}, "leapfrog"),
        ({"reset_low": (0, 0, 0)}, "reset_low"),
        ({"tap": {"kind": "meteor"}}, "meteor"),
        ({"randomize": {"m": (2.0, 1.0)}}, "randomization"),
        ({"max_steps": -1}, "max_steps"),
        ({"sensor_noise": (-1, 0, 0, 0)}, "noise"),
    ],
)
def test_bad_config_names_the_setting(kwargs, needle):
    with pytest.raises(ConfigError, match=needle) as e:
        SipEnv(**kwargs)
    assert isinstance(e.value, SipError) and isinstance(e.value, ValueError)


def test_unknown_keyword_is_a_type_error():
    with pytest.raises(TypeError):
        SipEnv(colour="red")


def _same_info(f1: dict, f2: dict, path: str = "info") -> None:
    assert set(f1) == set(f2), (path, set(f1), set(f2))
    for k, v in f2.items():
        if k == "final_obs":
            for i in np.flatnonzero(f2["_final_obs"]):
                assert f1[k][i].tobytes() == v[i].tobytes(), (path, k, i)
        elif isinstance(v, dict):
            _same_info(f1[k], v, f"{path}[{k}]")
        else:
            assert np.array_equal(f1[k], v), (path, k)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_vector_env_equals_n_single_envs_in_every_autoreset_mode(mode):
    n, seed = 6, 11
    kw = dict(sensor_noise=(1e-3, 1e-3, 0, 0), max_steps=40)
    vec = SipVectorEnv(n, autoreset_mode=mode, **kw)
    ref = SyncVectorEnv([lambda: SipEnv(**kw) for _ in range(n)], autoreset_mode=mode)
    assert vec.metadata["autoreset_mode"] == mode
    assert SipVectorEnv(2).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP, "Gymnasium 1.x's default"
    assert vec.single_action_space == ref.single_action_space
    assert vec.action_space.shape == (n, 1) and vec.observation_space.shape == (n, 4)
    o1, i1 = vec.reset(seed=seed)
    o2, i2 = ref.reset(seed=seed)
    assert o1.tobytes() == o2.tobytes()
    _same_info(i1, i2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(200):
        a = rng.uniform(-6, 6, size=(n, 1))
        r1 = vec.step(a)
        r2 = ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.tobytes() == y.tobytes()
        _same_info(r1[4], r2[4])
        done = r2[2] | r2[3]
        ends += int(done.sum())
        if mode is AutoresetMode.DISABLED and done.any():
            if ends < 8:
                # Stepping while a sub-environment waits for its reset is refused, nothing lost.
                with pytest.raises(sip_py.EpisodeOverError, match="reset_mask"):
                    vec.step(a)
            o1, i1 = vec.reset(options={"reset_mask": done})
            o2, i2 = ref.reset(options={"reset_mask": done})
            assert o1.tobytes() == o2.tobytes()
            _same_info(i1, i2)
    assert ends > 10  # both terminations and truncations happened


def test_reset_mask_is_checked():
    v = SipVectorEnv(3, autoreset_mode=AutoresetMode.DISABLED)
    v.reset(seed=0)
    for bad, err in [([True, False, True], TypeError), (np.ones(2, bool), ValueError),
                     (np.ones(3, int), TypeError), (np.zeros(3, bool), ValueError)]:
        with pytest.raises(err):
            v.reset(options={"reset_mask": bad})
    with pytest.raises(ConfigError, match="autoreset_mode"):
        SipVectorEnv(2, autoreset_mode="sometimes")


@pytest.mark.parametrize("rig", [False, True])
def test_vector_env_with_the_rigs_imperfections_equals_single_envs(rig):
    """Per-environment plant draws, delay, play, taps and sensing in the native batch: each
    sub-environment is exactly the single env with its seed."""
    n, seed = 5, 3
    kw = dict(sip_py.rig_conditions(), max_steps=60) if rig else dict(max_steps=60)
    vec = SipVectorEnv(n, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    ref = SyncVectorEnv([lambda: SipEnv(**kw) for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    o1, _ = vec.reset(seed=seed)
    o2, _ = ref.reset(seed=seed)
    assert o1.tobytes() == o2.tobytes()
    rng = np.random.default_rng(1)
    for _ in range(150):
        a = rng.uniform(-8, 8, size=(n, 1))
        r1, r2 = vec.step(a), ref.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.tobytes() == y.tobytes()


def test_rig_conditions_are_validated_and_named():
    with pytest.raises(ConfigError, match="action_delay"):
        SipEnv(action_delay=1.5)
    with pytest.raises(ConfigError, match="random_taps"):
        SipEnv(random_taps={"rate": 1.0})
    with pytest.raises(ConfigError, match="play_volts"):
        SipEnv(randomize_play=(1.0, 0.5))
    with pytest.raises(ConfigError, match="action_delay"):
        SipEnv(action_delay=20)
    env = SipEnv(**sip_py.rig_conditions())
    env.reset(seed=0)
    assert env.config["action_delay"] == 1 and env.config["randomization"]["link_km_kt"]


def test_vector_env_bad_input():
    vec = SipVectorEnv(4)
    vec.reset(seed=0)
    for a, exc in [
        (np.zeros((3, 1)), ValueError),
        (np.zeros((4, 2)), ValueError),
        (np.full((4, 1), np.nan), ValueError),
        (np.array([["a"]] * 4), TypeError),
    ]:
        with pytest.raises(exc):
            vec.step(a)
    vec.step(np.zeros(4, dtype=np.float32))
    for n in [0, -1, 2.5, True]:
        with pytest.raises(ConfigError):
            SipVectorEnv(n)


def test_make_vec_uses_the_native_vector_env():
    envs = gym.make_vec("sip_py/QuanserSIP-v0", num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(envs, SipVectorEnv) and envs.num_envs == 3
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 4)


# Issue 13: each of these was a NaN, a silent no-op or a confusing error; now a clear one.
@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"velocity_filter": 1e308}, "Nyquist"),
        ({"velocity_filter": 200.0}, "Nyquist"),  # above pi / 0.02 = 157 rad/s
        ({"sensor_noise": (1e308, 0, 0, 0)}, "noise_std"),
        ({"params": {"r": 1e308}}, "overflow"),
        ({"dt": 5.0}, "dt"),
    ],
)
def test_settings_that_gave_nan_observations_are_refused(kwargs, needle):
    with pytest.raises(sip_py.ConfigError, match=needle):
        sip_py.SipEnv(**kwargs)


def test_reset_options_must_be_a_dict_with_known_keys():
    env = sip_py.SipEnv()
    with pytest.raises(TypeError, match="options"):
        env.reset(options="x")
    with pytest.raises(TypeError, match="options"):
        env.reset(options=[])
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"sate": [0, 0, 0, 0]})
    obs, _ = env.reset(options={"state": [0.0, 0.01, 0.0, 0.0]})
    assert obs[1] == 0.01
    venv = sip_py.SipVectorEnv(2)
    with pytest.raises(TypeError, match="options"):
        venv.reset(options="x")


def test_vector_seed_that_would_wrap_is_refused():
    venv = sip_py.SipVectorEnv(3)
    with pytest.raises(ValueError, match="2\\*\\*64"):
        venv.reset(seed=2**64 - 1)
    venv.reset(seed=2**64 - 3)  # the largest that fits: lanes get 2**64 - 3, - 2, - 1
    a, _ = venv.reset(seed=2**64 - 3)
    b, _ = venv.reset(seed=2**64 - 3)
    assert (a == b).all()


def test_sharing_a_vector_env_across_threads_is_a_clear_error():
    import threading

    venv = sip_py.SipVectorEnv(200_000)
    venv.reset(seed=0)
    errors: list[BaseException] = []
    actions = np.zeros((200_000, 1))

    def work():
        try:
            for _ in range(20):
                venv.step(actions)
        except RuntimeError as e:
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors, "four threads stepping one env at once must collide"
    assert all("another thread" in str(e) for e in errors), errors


def test_swing_up_env_starts_hanging_runs_15_s_and_draws_the_whole_circle():
    env = gym.make("sip_py/QuanserSIPSwingUp-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=3)
    assert abs(obs[1] - np.pi) <= 0.05
    assert env.observation_space.contains(obs)
    total, steps = 0.0, 0
    while True:
        obs, r, terminated, truncated, _ = env.step(np.array([0.0]))
        total += r
        steps += 1
        assert not terminated
        if truncated:
            break
    assert steps == 750 and total < 1.0  # hanging earns about nothing
    # The hanging pole is drawn whole: pole colour well below the track, nothing clipped.
    env.reset(seed=0, options={"state": [0.0, np.pi, 0.0, 0.0]})
    img = env.render()
    pole = np.all(img == (202, 152, 101), axis=-1)
    rows = np.nonzero(pole.any(axis=1))[0]
    # (From the pivot above the track down to the tip, which ends above the voltage bar.)
    assert 0.7 * 400 < rows.max() < 360, (rows.min(), rows.max())
    # The angle is not bounded in swing-up: a full turn stays inside the observation space.
    u = sip_py.SipEnv(task="swingup")
    o, _ = u.reset(options={"state": [0.0, 7.0, 0.0, 0.0]})
    assert u.observation_space.contains(o)
    with pytest.raises(sip_py.ConfigError, match="task"):
        sip_py.SipEnv(task="cartwheel")
    # The vector env takes the task too, with per-env hanging starts.
    envs = gym.make_vec("sip_py/QuanserSIPSwingUp-v0", num_envs=4, vectorization_mode="vector_entry_point")
    o, _ = envs.reset(seed=0)
    assert np.all(np.abs(o[:, 1] - np.pi) <= 0.05)
    check_env(sip_py.SipEnv(task="swingup"))


def test_the_drawn_plant_of_each_episode_is_in_the_reset_info():
    env = SipEnv(randomize={"lp": (0.8, 1.2), "mp": (0.9, 1.1)})
    nominal = sip_py.env_config()["params"]
    draws = []
    for seed in range(5):
        _, info = env.reset(seed=seed)
        p = info["params"]
        assert 0.8 * nominal["lp"] <= p["lp"] <= 1.2 * nominal["lp"]
        assert 0.9 * nominal["mp"] <= p["mp"] <= 1.1 * nominal["mp"]
        assert p["rm"] == nominal["rm"]
        draws.append(p["lp"])
    assert len(set(draws)) == 5
    assert "params" not in SipEnv().reset(seed=0)[1]


@pytest.mark.parametrize("kw", [{}, {"quantize": True, "velocity_filter": 50.0, "randomize": {"lp": (0.9, 1.1)}}])
def test_vector_reset_with_a_state_equals_sync_vector_env(kw):
    n, s0 = 4, np.array([0.05, -0.03, 0.1, 0.2])
    vec = SipVectorEnv(n, **kw)
    ref = SyncVectorEnv([lambda: SipEnv(**kw) for _ in range(n)])
    o1, _ = vec.reset(seed=2, options={"state": s0})
    o2, _ = ref.reset(seed=2, options={"state": s0})
    assert o1.tobytes() == o2.tobytes()
    assert np.array_equal(vec.states, np.tile(s0, (n, 1)))
    for _ in range(30):
        a = np.full((n, 1), 0.7)
        r1, r2 = vec.step(a), ref.step(a)
        assert r1[0].tobytes() == r2[0].tobytes()
    each = np.arange(16.0).reshape(4, 4) * 0.01
    vec.reset(seed=0, options={"state": each})
    assert np.array_equal(vec.states, each)
    with pytest.raises(ValueError, match="shape"):
        vec.reset(options={"state": np.zeros((3, 4))})
    with pytest.raises(ValueError, match="finite"):
        vec.reset(options={"state": [0.0, np.nan, 0.0, 0.0]})
