"""The Gymnasium env, the native vector env and the SB3 VecEnv."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import ramp_env
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
from ramp_env.task.draws import sub_env_seeds
from ramp_env.envs.vector_env import RampMeteringVectorEnv

IDS = ["ramp_env/RampMetering-v2", "ramp_env/RampMeteringLaneDrop-v2"]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array", "ansi"])
def test_gymnasium_checker_passes_without_warnings(env_id, render_mode):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(gym.make(env_id, render_mode=render_mode).unwrapped)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_checker_passes_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(gym.make(env_id))


def test_make_with_module_prefix_and_options():
    env = gym.make("ramp_env:ramp_env/RampMetering-v2", capacity_drop=0.0, action="seconds", observation="rich")
    assert env.spec.max_episode_steps is None  # the env ends episodes at its scenario's horizon itself
    assert env.unwrapped.task.horizon == ramp_env.HORIZON_CYCLES
    assert env.action_space == gym.spaces.Box(15.0, 29.0, (3,), np.float32)
    assert env.observation_space.shape == (34,)
    assert len(env.unwrapped.task.observation_layout()) == 34


def test_config_dict_constructor():
    env = RampMeteringEnv({"scenario": "lane-drop", "metering": False})
    assert env.config.scenario == "lane-drop" and env.config.metering is False


def test_random_episode_stays_in_space_and_types():
    env = gym.make("ramp_env/RampMetering-v2")
    obs, info = env.reset(seed=1)
    assert obs in env.observation_space and obs.dtype == np.float32
    steps, ret = 0, 0.0
    while True:
        obs2, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs2 in env.observation_space and obs2.dtype == np.float32 and obs2 is not obs
        assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
        # NumPy scalars (np.float64 is a float), which clients such as torchrl read the dtype of
        assert all(type(info[k]) is np.float64 for k in ("vehicles", "time_h", "tts", "cost"))
        assert info["override"].dtype == bool
        assert info["vehicles"] == pytest.approx(float(env.unwrapped.task.sim.vehicles()[0]), rel=1e-12)
        obs, steps, ret = obs2, steps + 1, ret + reward
        if terminated or truncated:
            break
    assert steps == ramp_env.HORIZON_CYCLES and terminated
    kpis = info["kpis"]
    assert "episode" not in info  # left to RecordEpisodeStatistics / Monitor
    assert kpis["cycles"] == steps and kpis["tts_vehh"] > 0 and ret == pytest.approx(-0.1 * kpis["tts_vehh"])
    assert type(kpis["tts_vehh"]) is np.float64 and type(kpis["max_queue_veh"]["R2"]) is np.float64
    assert info["entered"] - info["exited"] == pytest.approx(info["vehicles"] - _initial_vehicles(env), abs=1e-6)


def _initial_vehicles(env):
    return float(env.unwrapped.task.sim.initial_vehicles[0])


def _episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    rows = [obs]
    for a in actions:
        obs, r, *_ = env.step(a)
        rows.append(np.append(obs, r))
    return rows


def test_same_seed_same_episode_different_seed_different_demand():
    env = gym.make("ramp_env/RampMetering-v2")
    acts = [env.action_space.sample() for _ in range(50)]
    a, b, c = _episode(env, 5, acts), _episode(env, 5, acts), _episode(env, 6, acts)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    d1 = env.unwrapped.task.sim.demand_days[0].copy()
    env.reset(seed=7)
    assert not np.array_equal(d1, env.unwrapped.task.sim.demand_days[0])


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.array([0.0, np.nan, 0.0]), "NaN or infinite"),
        (np.array([0.0, np.inf, 0.0]), "NaN or infinite"),
        (np.zeros(4), r"shape \(4,\); expected \(3,\)"),
        ("fast", "must be numeric"),
        ([0.0, None, 1.0], "must be numeric"),
    ],
)
def test_bad_action_raises_and_leaves_state_unchanged(action, message):
    env = RampMeteringEnv()
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    sim = env.task.sim
    before = (sim.rho.copy(), sim.queue.copy(), sim.k.copy(), env.np_random.bit_generator.state)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    after = (sim.rho, sim.queue, sim.k, env.np_random.bit_generator.state)
    for x, y in zip(before[:3], after[:3]):
        np.testing.assert_array_equal(x, y)
    assert before[3] == after[3]


def test_out_of_bounds_actions_are_clipped():
    env = RampMeteringEnv()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -5.0, 0.0]))
    np.testing.assert_allclose(info["green_s"], [29.0, 15.0, 22.0])


def test_discrete_actions_and_dark_signals():
    env = RampMeteringEnv(action="discrete")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0, 7, 14]))
    np.testing.assert_allclose(info["green_s"], [15.0, 22.0, 29.0])
    dark = RampMeteringEnv(metering=False)
    dark.reset(seed=0)
    _, _, _, _, info = dark.step(np.array([-1.0, -1.0, -1.0], np.float32))
    np.testing.assert_allclose(info["green_s"], 40.0)


def test_reset_options():
    env = RampMeteringEnv()
    env.reset(seed=1, options={"demand_seed": 42})
    d42 = env.task.sim.demand_days[0].copy()
    env.reset(seed=2, options={"demand_seed": 42})
    np.testing.assert_array_equal(d42, env.task.sim.demand_days[0])
    env.reset(options={"nominal_day": True})
    nominal = env.task.sim.scenario.demand_days(env.task.sim.network, 40.0, [None])[0]
    np.testing.assert_array_equal(nominal, env.task.sim.demand_days[0])
    env.reset(seed=0, options={"scenario": {"lane_changes": [{"segment": "S2", "lanes": 2}]}})
    assert env.task.sim.lanes_schedules[0, 0, env.task.sim.network.first_cell[1]] == 2
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['speed'\]"):
        env.reset(options={"speed": 1})


def test_renderings():
    env = RampMeteringEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(30):
        env.step(env.action_space.sample())
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3 and img.shape[0] == 360
    assert img[:30].any() and not img[30:].any()
    text = RampMeteringEnv(render_mode="ansi")
    text.reset(seed=0)
    text.step(text.action_space.sample())
    s = text.render()
    assert isinstance(s, str) and "06:00:40" in s and "R2" in s


def test_pickling_roundtrip_continues_identically():
    env = RampMeteringEnv()
    env.reset(seed=3)
    env.step(np.zeros(3, np.float32))
    clone = pickle.loads(pickle.dumps(env))
    a = env.step(np.full(3, 0.5, np.float32))
    b = clone.step(np.full(3, 0.5, np.float32))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]


@pytest.mark.slow
def test_async_vector_env_builds_from_the_registry():
    venv = gym.make_vec("ramp_env/RampMetering-v2", num_envs=2, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"})
    try:
        obs, _ = venv.reset(seed=0)
        obs, *_ = venv.step(venv.action_space.sample())
        assert obs.shape == (2, 14)
    finally:
        venv.close()


# ---------------------------------------------------------------- the three faces agree
N = 3
STEPS = ramp_env.HORIZON_CYCLES + 5  # across the episode end and the autoreset


def _actions():
    rng = np.random.default_rng(11)
    return rng.uniform(-1.2, 1.2, size=(STEPS, N, 3)).astype(np.float32)


def _row(tree: dict, k: int) -> dict:
    """Sub-env k's entries of a Gymnasium vector info (``_key`` masks left out)."""
    return {key: _row(v, k) if isinstance(v, dict) else v[k].item() for key, v in tree.items() if not key.startswith("_")}


def test_single_native_vector_and_sb3_faces_agree():
    seed, acts = 2024, _actions()
    seeds = sub_env_seeds(seed, N)
    singles = [RampMeteringEnv() for _ in range(N)]
    single_obs = np.stack([e.reset(seed=s)[0] for e, s in zip(singles, seeds)])
    native = gym.make_vec("ramp_env/RampMetering-v2", num_envs=N, vectorization_mode="vector_entry_point")
    assert native.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    native_obs, _ = native.reset(seed=seed)
    sb3 = RampMeteringVecEnv(N)
    sb3.seed(seed)
    sb3_obs = sb3.reset()
    np.testing.assert_array_equal(single_obs, native_obs)
    np.testing.assert_array_equal(single_obs, sb3_obs)
    horizon = ramp_env.HORIZON_CYCLES
    for t in range(horizon):
        s_out = [e.step(a) for e, a in zip(singles, acts[t])]
        n_obs, n_rew, n_term, n_trunc, n_info = native.step(acts[t])
        sb3.step_async(acts[t])
        b_obs, b_rew, b_done, b_info = sb3.step_wait()
        s_obs = np.stack([o[0] for o in s_out])
        s_rew = np.array([o[1] for o in s_out])
        np.testing.assert_array_equal(s_rew, n_rew)
        np.testing.assert_allclose(s_rew, b_rew, rtol=1e-6)  # SB3 rewards are float32
        if t in (0, 150, horizon - 1):  # every info entry, the same on every face
            for k in range(N):
                for key, v in s_out[k][4].items():
                    if key != "kpis":
                        np.testing.assert_array_equal(n_info[key][k], v, err_msg=key)
                        np.testing.assert_array_equal(b_info[k][key], v, err_msg=key)
        if t < horizon - 1:
            np.testing.assert_array_equal(s_obs, n_obs)
            np.testing.assert_array_equal(s_obs, b_obs)
            assert not b_done.any() and not n_term.any()
        else:
            assert all(o[2] for o in s_out) and n_term.all() and b_done.all()
            np.testing.assert_array_equal(s_obs, n_obs)  # native: last observation now, reset next step
            np.testing.assert_array_equal(s_obs, np.stack([i["terminal_observation"] for i in b_info]))
            assert not any(i["TimeLimit.truncated"] for i in b_info)
            for k in range(N):
                single_ep = s_out[k][4]["kpis"]
                assert b_info[k]["kpis"] == single_ep  # every KPI, nested dicts included
                assert _row(n_info["kpis"], k) == single_ep
            assert n_info["_kpis"].all()
    # native NEXT_STEP: the next step resets and returns the first observation with reward 0
    n_obs, n_rew, n_term, n_trunc, _ = native.step(acts[horizon])
    assert not n_term.any() and not n_trunc.any() and np.all(n_rew == 0.0)
    assert np.all(n_obs[:, -1] == 0.0)  # elapsed fraction of the new episode


def test_a_longer_custom_scenario_runs_to_its_own_horizon(tmp_path):
    from ramp_env.road.scenarios import load_scenario

    scen = load_scenario("nominal").with_overrides(name="long", end_h=11.0)  # 5 h: 450 cycles
    env = gym.make("ramp_env/RampMetering-v2", scenario=scen)
    env.reset(seed=0)
    steps = 0
    while True:
        *_, term, trunc, info = env.step(env.action_space.sample())
        steps += 1
        if term or trunc:
            break
    assert steps == 450 and term and not trunc and info["kpis"]["cycles"] == 450
    venv = gym.make_vec("ramp_env/RampMetering-v2", num_envs=2, vectorization_mode="vector_entry_point", scenario=scen)
    venv.reset(seed=0)
    for _ in range(450):
        _, _, term, trunc, info = venv.step(venv.action_space.sample())
    assert term.all() and not trunc.any() and info["kpis"]["cycles"].tolist() == [450, 450]


def test_native_vector_env_truncates_at_max_episode_steps():
    venv = RampMeteringVectorEnv(num_envs=2, max_episode_steps=3)
    venv.reset(seed=0)
    for _ in range(2):
        _, _, term, trunc, _ = venv.step(np.zeros((2, 3), np.float32))
        assert not trunc.any()
    _, _, term, trunc, info = venv.step(np.zeros((2, 3), np.float32))
    assert trunc.all() and not term.any() and info["kpis"]["cycles"].tolist() == [3, 3]


def test_vector_bad_action_leaves_state_unchanged():
    venv = RampMeteringVectorEnv(num_envs=4)
    venv.reset(seed=0)
    rho = venv.task.sim.rho.copy()
    bad = np.zeros((4, 3), np.float32)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        venv.step(bad)
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        venv.step(np.zeros((3, 3)))
    np.testing.assert_array_equal(rho, venv.task.sim.rho)


def test_sb3_vec_env_seeds_options_and_reset_infos():
    env = RampMeteringVecEnv(2)
    env.seed(5)
    env.set_options({"demand_seed": 9})
    env.reset()
    np.testing.assert_array_equal(env.task.sim.demand_days[0], env.task.sim.demand_days[1])
    assert set(env.reset_infos[0]) >= {"occupancy_pct", "queue_veh"}
    env.reset()  # options are used once
    assert not np.array_equal(env.task.sim.demand_days[0], env.task.sim.demand_days[1])
    assert env.render_mode is None and env.get_attr("render_mode") == [None, None]


def test_reward_is_minus_scaled_tts_plus_optional_penalties():
    plain, shaped = RampMeteringEnv(metering=False), RampMeteringEnv(metering=False, congestion_penalty=0.5)
    plain.reset(seed=8)
    shaped.reset(seed=8)
    crit = np.array([s.diagram.critical_occupancy_pct for s in plain.task.sim.network.segments])
    for _ in range(200):
        _, r, _, _, info = plain.step(np.zeros(3, np.float32))
        _, r2, _, _, _ = shaped.step(np.zeros(3, np.float32))
        assert r == pytest.approx(-0.1 * info["tts"])
        assert r2 == pytest.approx(r - 0.5 * np.maximum(info["occupancy_pct"] - crit, 0.0).sum())
