"""The double pendulum's Gymnasium environments: `DipEnv`, `DipVectorEnv`, `QuanserDIP-v0`."""

import copy
import json
import pathlib
import pickle

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import sip_py
from sip_py import ConfigError, DipEnv, DipVectorEnv, EpisodeOverError, _native
from sip_py.double import DIP_PARAM_NAMES

RIG = dict(quantize=True, velocity_filter=50.0, sensor_noise=[1e-4, 1e-3, 1e-3, 0, 0, 0], action_delay=1,
           play=0.3, random_taps={"rate_hz": 0.5, "max_delta_alpha_dot": 0.3},
           randomize={"lp": (0.8, 1.2), "km_kt": (0.9, 1.1), "m2": (0.8, 1.2), "l2": (0.8, 1.2)},
           randomize_play=(0.0, 0.5))


def test_the_environment_passes_gymnasiums_checker_and_is_registered():
    check_env(DipEnv(), skip_render_check=True)
    env = gymnasium.make(sip_py.DIP_ENV_ID)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6,) and env.observation_space.contains(obs)
    assert env.spec.max_episode_steps == 500
    # Without a command both links fall from the reset box (terminated, not truncated).
    for k in range(500):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(1))
        if terminated or truncated:
            break
    assert terminated and not truncated and reward == 0.0 and k < 200
    vec = gymnasium.make_vec(sip_py.DIP_ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(vec.unwrapped, DipVectorEnv) and vec.unwrapped.config["max_steps"] == 500


def test_the_swing_up_starts_hanging_frees_the_angles_and_is_registered():
    check_env(DipEnv(task="swingup"), skip_render_check=True)
    env = gymnasium.make(sip_py.DIP_SWING_UP_ENV_ID)
    assert env.spec.max_episode_steps == 750
    obs, _ = env.reset(seed=3)
    assert np.all(np.abs(obs[1:3] - np.pi) <= 0.05) and env.observation_space.contains(obs)
    # Left alone it hangs on the track for the whole episode: truncated at 15 s, not terminated,
    # earning about nothing (the mean of both links' (1 + cos alpha) / 2).
    total = 0.0
    for k in range(750):
        obs, reward, terminated, truncated, _ = env.step(np.zeros(1))
        total += reward
        if terminated or truncated:
            break
    assert truncated and not terminated and k == 749 and total < 1.0
    # Two whole turns of each link are still the episode (no angle limit), and the same
    # reward as upright.
    raw = DipEnv(task="swingup")
    raw.reset(seed=0, options={"state": [0.0, 4 * np.pi, -4 * np.pi, 0.0, 0.0, 0.0]})
    _, reward, terminated, _, _ = raw.step(np.zeros(1))
    assert not terminated and reward == pytest.approx(1.0, abs=1e-6)
    assert raw.config["task"] == "swingup" and raw.config["max_steps"] == 750
    with pytest.raises(ConfigError, match="task"):
        DipEnv(task="spin")


def test_the_same_seed_gives_the_same_bits_and_a_pickled_copy_continues_them():
    a, b = DipEnv(**RIG), DipEnv(**RIG)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    assert oa.tobytes() == ob.tobytes()
    # The discrete LQR keeps the episodes going long enough to compare many steps.
    k = _native.dip_lqr([10, 100, 100, 1, 1, 1], 0.1, 0.02)
    for _ in range(20):
        ra, rb = a.step(np.array([-k @ oa])), b.step(np.array([-k @ ob]))
        assert ra[0].tobytes() == rb[0].tobytes() and not ra[2]
        oa, ob = ra[0], rb[0]
    c, d = pickle.loads(pickle.dumps(a)), copy.deepcopy(a)
    obs = [oa, oa, oa]
    for _ in range(20):
        r = [e.step(np.array([-k @ o])) for e, o in zip((a, c, d), obs)]
        assert r[0][0].tobytes() == r[1][0].tobytes() == r[2][0].tobytes() and not r[0][2]
        obs = [x[0] for x in r]
    # A tampered pickle is refused, not run.
    blob = a.native.__reduce__()[1][0].replace('"action_delay":1', '"action_delay":99')
    with pytest.raises(ValueError, match="unpickle"):
        _native.NativeDipEnv._restore(blob)


def test_each_episode_draws_its_plant_within_the_ranges():
    env = DipEnv(randomize={"m2": (0.5, 1.5), "lp": (0.9, 1.1)})
    nominal = json.loads(_native.dip_default_params())
    drawn = []
    for seed in range(10):
        _, info = env.reset(seed=seed)
        p = info["params"]
        assert 0.5 * nominal["upper"]["m2"] <= p["upper"]["m2"] <= 1.5 * nominal["upper"]["m2"]
        assert 0.9 * nominal["ip02"]["lp"] <= p["ip02"]["lp"] <= 1.1 * nominal["ip02"]["lp"]
        assert p["upper"]["l2"] == nominal["upper"]["l2"] and p["ip02"]["m"] == nominal["ip02"]["m"]
        drawn.append(p["upper"]["m2"])
    assert len(set(drawn)) == 10
    assert "params" not in DipEnv().reset(seed=0)[1]


def test_the_three_encoders_are_what_the_observation_reports():
    env = DipEnv(quantize=True)
    obs, info = env.reset(seed=2)
    count = 2 * np.pi / 4096
    s = info["state"]
    # The joint's encoder reads alpha2 - alpha1 in whole counts.
    assert abs((obs[2] - obs[1]) / count - round((obs[2] - obs[1]) / count)) < 1e-6
    assert np.all(np.abs(obs[:3] - s[:3]) <= [22.7485e-6 / 2 + 1e-12, count / 2 + 1e-12, count + 1e-12])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
@pytest.mark.parametrize("rig", [False, True])
def test_the_vector_env_is_sync_vector_env_of_single_envs_bit_for_bit(rig, mode):
    n, seed = 4, 11
    kw = dict(RIG, max_steps=40) if rig else dict(max_steps=40)
    vec = DipVectorEnv(n, autoreset_mode=mode, **kw)
    ref = SyncVectorEnv([lambda: DipEnv(**kw) for _ in range(n)], autoreset_mode=mode)
    assert vec.metadata["autoreset_mode"] == mode
    assert DipVectorEnv(2).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP, "Gymnasium 1.x's default"
    # The drawn plants are in `DipEnv`'s reset info only (`params`), not the vector env's.
    keys = lambda info: sorted(k for k in info if k not in ("params", "_params"))  # noqa: E731
    o1, i1 = vec.reset(seed=seed)
    o2, i2 = ref.reset(seed=seed)
    assert o1.tobytes() == o2.tobytes() and keys(i1) == keys(i2)
    rng = np.random.default_rng(3)
    ended = 0
    for _ in range(150):
        a = rng.uniform(-6, 6, size=(n, 1))
        (obs1, r1, te1, tr1, info1), (obs2, r2, te2, tr2, info2) = vec.step(a), ref.step(a)
        for x, y in [(obs1, obs2), (r1, r2), (te1, te2), (tr1, tr2)]:
            assert x.tobytes() == y.tobytes()
        assert keys(info1) == keys(info2)
        assert (info1["_voltage"] == info2["_voltage"]).all()
        assert info1["voltage"][info1["_voltage"]].tobytes() == info2["voltage"][info2["_voltage"]].tobytes()
        if rig:
            assert info1["state"].tobytes() == info2["state"].tobytes()
        if "final_obs" in info1:
            for f1, f2 in zip(info1["final_obs"], info2["final_obs"]):
                assert (f1 is None and f2 is None) or f1.tobytes() == f2.tobytes()
            assert info1["final_info"]["voltage"].tobytes() == info2["final_info"]["voltage"].tobytes()
            if rig:
                assert info1["final_info"]["state"].tobytes() == info2["final_info"]["state"].tobytes()
        done = te2 | tr2
        ended += int(done.sum())
        if mode is AutoresetMode.DISABLED and done.any():
            with pytest.raises(sip_py.EpisodeOverError, match="reset_mask"):
                vec.step(a)
            o1, i1 = vec.reset(options={"reset_mask": done})
            o2, i2 = ref.reset(options={"reset_mask": done})
            assert o1.tobytes() == o2.tobytes() and keys(i1) == keys(i2)
    assert ended > n


def test_the_vector_env_starts_lanes_where_it_is_told_and_pickles_whole():
    vec = DipVectorEnv(3, **RIG)
    vec.reset(seed=5)
    s = np.array([0.01, 0.02, -0.03, 0.0, 0.1, 0.0])
    vec.reset(options={"state": s, "reset_mask": np.array([False, True, False])})
    assert vec.states[1].tobytes() == s.tobytes()
    single = DipEnv(**RIG)
    single.reset(seed=6)
    single.reset(options={"state": s})
    assert vec.states[1].tobytes() == single.state.tobytes()
    before = vec.states.copy()
    with pytest.raises(ValueError, match=r"\(6,\)"):
        vec.reset(options={"state": np.zeros(4)})
    assert vec.states.tobytes() == before.tobytes(), "a bad option resets nothing"
    for _ in range(5):
        vec.step(np.full((3, 1), 1.5))
    twin = pickle.loads(pickle.dumps(vec))
    a = np.array([[2.0], [-1.0], [0.5]])
    for _ in range(20):
        r1, r2 = vec.step(a), twin.step(a)
        assert all(x.tobytes() == y.tobytes() for x, y in zip(r1[:4], r2[:4]))


def test_the_lqr_of_sip_balances_both_links_through_the_python_env():
    # The gain of `sip eval --double --controller lqr` (Q = diag(10, 100, 100, 1, 1, 1), R = 0.1,
    # discrete at 50 Hz) holds the nominal plant for 10 s from the reset box.
    k = _native.dip_lqr([10, 100, 100, 1, 1, 1], 0.1, 0.02)
    env = DipEnv()
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        for _ in range(500):
            obs, _, terminated, truncated, _ = env.step(np.array([-k @ obs]))
            assert not terminated
        assert truncated


def test_a_joint_held_by_its_coulomb_friction_keeps_its_bend():
    # Dry friction on all three bearings through the binding: a joint friction of 1 N m stops
    # the reset's small relative rate within a step and then holds the bend exactly while the
    # cart drives the links; without it the links swing apart.
    assert "tc2" in DIP_PARAM_NAMES
    for tc2, held in ((1.0, True), (0.0, False)):
        env = DipEnv(params={"tc2": tc2, "fc": 0.3, "tc": 0.001})
        obs, _ = env.reset(seed=3)
        bends = []
        for k in range(200):
            obs, _, terminated, _, _ = env.step(np.array([2.0 * np.sin(0.3 * k)]))
            bends.append(obs[2] - obs[1])
            if terminated:
                break
        spread = max(bends[1:]) - min(bends[1:])
        assert (spread < 1e-12) == held, (tc2, spread)


def test_bad_input_is_refused_by_name():
    with pytest.raises(ConfigError, match="unknown parameter `lp2`"):
        DipEnv(params={"lp2": 1.0})
    with pytest.raises(ConfigError, match="tc2"):
        DipEnv(params={"tc2": -0.5})
    with pytest.raises(ConfigError, match="fs"):
        DipEnv(params={"fc": 1.0, "fs": 0.5})
    with pytest.raises(TypeError, match="quantise"):
        DipEnv(quantise=True)
    with pytest.raises(ConfigError, match="m2"):
        DipEnv(params={"m2": -1.0})
    with pytest.raises(ConfigError, match="6 entries"):
        DipEnv(reset_low=[0.0] * 4)
    with pytest.raises(ConfigError, match="reset"):
        DipEnv(reset_high=[0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="randomize: unknown parameter `joint_at`"):
        DipEnv(randomize={"joint_at": (0.9, 1.1)})
    with pytest.raises(ConfigError, match="randomization"):
        DipEnv(randomize={"m2": (1.2, 0.8)})
    with pytest.raises(ConfigError, match="render_mode"):
        DipEnv(render_mode="ansi")
    with pytest.raises(ConfigError, match="finite"):
        DipEnv(x_limit=float("nan"))
    env = DipEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.array([np.nan]))
    with pytest.raises(ValueError, match=r"\(6,\)"):
        env.reset(options={"state": [0.0] * 4})
    while True:
        *_, terminated, truncated, _ = env.step(np.array([10.0]))
        if terminated or truncated:
            break
    with pytest.raises(EpisodeOverError):
        env.step(np.zeros(1))
    vec = DipVectorEnv(3)
    vec.reset(seed=0)
    for a, exc in [(np.zeros((2, 1)), ValueError), (np.full((3, 1), np.inf), ValueError),
                   (np.array([["a"]] * 3), TypeError)]:
        with pytest.raises(exc):
            vec.step(a)
    with pytest.raises(ConfigError, match="num_envs"):
        DipVectorEnv(0)
    with pytest.raises(ConfigError, match="between 1 and"):
        DipVectorEnv(2**21)


def test_a_double_pendulum_policy_reads_six_states_and_refuses_four():
    root = pathlib.Path(__file__).resolve().parents[3]
    policy = sip_py.Policy.load(root / "tests" / "fixtures" / "policy_dip.json")
    obs = np.zeros((3, 6))
    assert policy.mean_action(obs).shape == (3,)
    assert np.isfinite(policy.mean_action(np.zeros(6)))
    with pytest.raises(ValueError, match=r"\(6,\)"):
        policy.mean_action(np.zeros(4))


def test_a_frame_draws_both_links_where_they_are():
    env = DipEnv(render_mode="rgb_array")
    env.reset(seed=0)
    upright = env.render()
    assert upright.shape == (400, 600, 3) and upright.dtype == np.uint8
    # Both links leaning: the frame changes, and a pole-coloured pixel lies where the upper
    # link's tip is drawn (left of the cart for positive angles, as the single pendulum's).
    env.reset(options={"state": [0.0, 0.15, 0.2, 0.0, 0.0, 0.0]})
    leaning = env.render()
    assert not np.array_equal(upright, leaning)
    pole = np.all(leaning == [202, 152, 101], axis=-1)
    ys, xs = np.nonzero(pole)
    assert xs.min() < 300 - 40, "the links lean left of the cart's centre"
    assert DipEnv().render() is None
    with pytest.raises(ValueError, match="render size"):
        env.native.render_rgb(8, 8)


def test_the_vector_env_draws_each_lane_as_the_single_env_draws_it():
    vec = DipVectorEnv(3, render_mode="rgb_array")
    singles = [DipEnv(render_mode="rgb_array") for _ in range(3)]
    vec.reset(seed=7)
    for i, env in enumerate(singles):
        env.reset(seed=7 + i)
    actions = np.array([[3.0], [-2.0], [0.5]])
    for step in range(3):
        frames = vec.render()
        assert len(frames) == 3
        for i, env in enumerate(singles):
            assert np.array_equal(frames[i], env.render()), (step, i)
        vec.step(actions)
        for i, env in enumerate(singles):
            env.step(actions[i])
    assert not np.array_equal(frames[0], frames[1]), "the lanes differ"
    assert DipVectorEnv(2).render() is None
    with pytest.raises(ConfigError, match="render_mode"):
        DipVectorEnv(2, render_mode="human")
    with pytest.raises(ValueError, match="lane"):
        vec.native.render_rgb(3)
    made = gymnasium.make_vec("sip_py/QuanserDIP-v0", num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    made.reset(seed=0)
    assert made.render()[0].shape == (400, 600, 3)


def _balanced(policy, env, seeds):
    """Episodes of `env` (one per seed) that `policy`'s mean action keeps up to the time limit."""
    balanced = 0
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            action, _ = policy.predict(obs)
            obs, _, terminated, truncated, _ = env.step(action)
        balanced += truncated and not terminated
    return balanced


def test_train_the_double_pendulum_returns_a_six_state_policy_that_balances_the_python_env():
    # `pendulum="double"` alone takes the double pendulum's preset, as `train --double` does.
    out = sip_py.train(pendulum="double", seed=3)
    assert out["success"] and out["algo"] == "ars" and out["config"]["pendulum"] == "double"
    pol = out["policy"]
    assert pol.widths[0] == 6 and pol.task == "balance"
    # Held out: fresh episodes of the Python environment (seeds training never used), the
    # policy's mean action by the deployed inference.
    assert _balanced(pol, DipEnv(max_steps=500), range(1000, 1010)) == 10
    # The double swing-up takes the swing-up's preset (PPO) and the double swing-up's layout; a
    # short run (far below what it needs) is a run of the same loop.
    short = sip_py.train(pendulum="double", task="swingup", max_trials=32, eval_episodes=1, seed=1)
    assert short["algo"] == "ppo" and short["task"] == "swingup" and not short["success"]
    assert short["policy"].widths[0] == 8 and short["policy"].task == "swingup"
    with pytest.raises(ConfigError, match="ppo"):
        sip_py.train(pendulum="double", task="swingup", algo="ars")
    # A single-pendulum observation is refused by the double pendulum's policy.
    with pytest.raises(ValueError):
        pol.predict(np.zeros(4))


def test_train_takes_a_double_pendulums_plant_file_and_upper_table(tmp_path):
    # A lab's double pendulum: `[upper]` in its plant file (as `train --double --plant`), or the
    # `upper` setting, is the training's joint and upper link; the Python env of that plant
    # (`params=`) is balanced by the policy on held-out seeds.
    plant = tmp_path / "plant.toml"
    plant.write_text('format = "sip-plant"\nversion = 1\n[upper]\nm2 = 0.15\nl2 = 0.2\n')
    out = sip_py.train(pendulum="double", seed=3, plant=str(plant))
    assert out["success"] and out["config"]["upper"]["m2"] == 0.15 and out["config"]["upper"]["l2"] == 0.2
    same = sip_py.train(pendulum="double", seed=3, upper={"m2": 0.15, "l2": 0.2})
    assert same["policy"].to_json() == out["policy"].to_json()
    assert _balanced(out["policy"], DipEnv(max_steps=500, params={"m2": 0.15, "l2": 0.2}), range(2000, 2010)) == 10
    with pytest.raises(ConfigError, match="belongs to the double pendulum"):
        sip_py.train(plant=str(plant), max_trials=5)
    with pytest.raises(ConfigError, match="upper.l2"):
        sip_py.train(pendulum="double", upper={"l2": 0.0})


def test_the_learned_double_swing_up_swings_the_python_env_up_under_the_rigs_measurement_and_delay():
    # The committed policy of `sip train --double --task swingup --seed 1`, run by the deployed
    # inference on the Python environment with the rig's three quantised, noisy encoders, the
    # 50 rad/s filter and one sample of delay; success judged here, independently of `sip eval`:
    # on the track, and both links within 10 deg of upright (wrapped) for the last 3 s.
    pol = sip_py.Policy.load(pathlib.Path(__file__).parents[3] / "tests" / "fixtures" / "policy_dip_swingup_learned.json")
    assert pol.widths[0] == 8 and pol.task == "swingup"
    env = DipEnv(task="swingup", quantize=True, velocity_filter=50.0, sensor_noise=[5e-4, 2e-3, 2e-3, 0, 0, 0],
                 action_delay=1)
    up = 0
    for seed in range(2000, 2010):
        obs, _ = env.reset(seed=seed)
        far, k, terminated, truncated = 0, 0, False, False
        while not (terminated or truncated):
            obs, _, terminated, truncated, info = env.step(np.array([pol.mean_action(obs)]))
            k += 1
            a = (np.asarray(info["state"])[1:3] + np.pi) % (2 * np.pi) - np.pi
            if np.max(np.abs(a)) > np.radians(10.0):
                far = k
        up += truncated and not terminated and far <= 750 - 150
    # `sip eval --double --task swingup --scenario sensing`: 88-92 % of 200 starts (two seeds).
    assert up >= 8, up
