"""Action kinds (setpoint, residual, strict MultiDiscrete), history observations, env order checks."""

from __future__ import annotations

import collections
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from baselines import ControllerContext, Measurements, make_controller
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.task.history import History
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
from ramp_env.task.draws import sub_env_seeds
from ramp_env.envs.vector_env import RampMeteringVectorEnv

SEEDS = [11, 12]


def _controller_greens(name, cycles):
    """Greens of a baseline controller stepping a vector env with its exact greens (no action rounding)."""
    venv = RampMeteringVectorEnv(len(SEEDS), observation="rich")
    _, info = venv.reset(seed=SEEDS)
    ctrl = make_controller(name, ControllerContext.from_env(venv))
    ctrl.reset(len(SEEDS))
    out = []
    for _ in range(cycles):
        g = ctrl.greens(Measurements.from_info(info, ctrl.ctx))
        _, _, _, _, info = venv.step_greens(g)
        out.append(info["green_s"].copy())
    return np.array(out)


def _env_greens(action, cycles):
    venv = RampMeteringVectorEnv(len(SEEDS), action=action)
    venv.reset(seed=SEEDS)
    out = []
    for _ in range(cycles):
        _, _, _, _, info = venv.step(np.zeros((len(SEEDS), 3), np.float32))
        out.append(info["green_s"].copy())
    return np.array(out)


def test_setpoint_action_at_critical_reproduces_alinea_critical_bit_for_bit():
    greens = _env_greens({"type": "setpoint", "low_fraction": 0.5, "high_fraction": 1.5}, 200)  # action 0 = critical
    np.testing.assert_array_equal(greens, _controller_greens("alinea-critical", 200))
    assert (greens < 29.0).any()  # it did meter


def test_residual_action_of_zero_is_the_papers_alinea():
    greens = _env_greens("residual", 200)
    np.testing.assert_array_equal(greens, _controller_greens("alinea", 200))


def test_residual_correction_and_setpoint_range_move_the_greens():
    env = RampMeteringEnv(action={"type": "residual", "max_correction_s": 4.0})
    env.reset(seed=3)
    _, _, _, _, base = env.step(np.zeros(3, np.float32))
    env.reset(seed=3)
    _, _, _, _, lower = env.step(np.full(3, -1.0, np.float32))
    np.testing.assert_allclose(lower["green_s"], np.maximum(base["green_s"] - 4.0, 15.0))
    sp = RampMeteringEnv(action="setpoint").task.action_type
    crit = sp.task.ramp_critical_pct
    np.testing.assert_allclose(sp.setpoint_pct(np.array([[-1.0, 1.0, 5.0]])), [[0.6 * crit[0], 1.1 * crit[1], 1.1 * crit[2]]])


@pytest.mark.parametrize("action", ["setpoint", "residual", {"type": "residual", "base": "alinea-critical"}])
@pytest.mark.parametrize("history", [1, 3])
def test_new_kinds_pass_both_env_checkers(action, history):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(gym.make("ramp_env/RampMetering-v2", action=action, history_cycles=history).unwrapped)
        sb3_check_env(gym.make("ramp_env/RampMetering-v2", action=action, history_cycles=history))


def test_faces_agree_with_a_stateful_action_and_history_across_the_autoreset():
    n, steps, seed = 2, 365, 5
    opts = {"action": "residual", "history_cycles": 3, "observation": "rich"}
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    singles = [RampMeteringEnv(**opts) for _ in range(n)]
    obs_s = [e.reset(seed=s)[0] for e, s in zip(singles, sub_env_seeds(seed, n))]
    native = RampMeteringVectorEnv(n, **opts)
    obs_n, _ = native.reset(seed=seed)
    sb3 = RampMeteringVecEnv(n, **opts)
    sb3.seed(seed)
    obs_b = sb3.reset()
    np.testing.assert_array_equal(np.stack(obs_s), obs_n)
    np.testing.assert_array_equal(obs_n, obs_b)
    for t in range(360):
        out_s = [e.step(a) for e, a in zip(singles, acts[t])]
        obs_n, rew_n, *_ = native.step(acts[t])
        sb3.step_async(acts[t])
        obs_b, *_ = sb3.step_wait()
        np.testing.assert_array_equal(np.array([o[1] for o in out_s]), rew_n)
        if t < 359:
            np.testing.assert_array_equal(np.stack([o[0] for o in out_s]), obs_n)
            np.testing.assert_array_equal(obs_n, obs_b)
    assert obs_n.shape == (n, 3 * 34)


def test_multidiscrete_out_of_range_is_rejected_and_changes_nothing():
    env = RampMeteringEnv(action="discrete")
    env.reset(seed=0)
    before = env.task.sim.rho.copy()
    for bad, msg in ((np.array([0, 15, 3]), r"integers in \[0, 14\]"), (np.array([-1, 0, 0]), "integers in"),
                     (np.array([0.5, 0, 0]), "must hold integers")):
        with pytest.raises(ValueError, match=msg):
            env.step(bad)
    np.testing.assert_array_equal(before, env.task.sim.rho)
    _, _, _, _, info = env.step(np.array([0, 7, 14]))
    np.testing.assert_allclose(info["green_s"], [15.0, 22.0, 29.0])


def test_history_matches_a_naive_deque_per_slot():
    rng = np.random.default_rng(1)
    n, k, w = 3, 4, 5
    hist = History(n, k, w)
    first = rng.normal(size=(n, w))
    hist.reset(np.arange(n), first)
    naive = [collections.deque([first[i]] * k, maxlen=k) for i in range(n)]
    for step in range(12):
        rows = rng.normal(size=(n, w))
        active = rng.uniform(size=n) < 0.7
        hist.push(rows, active)
        for i in np.flatnonzero(active):
            naive[i].append(rows[i])
        if step == 6:  # slot 1 starts over
            hist.reset(np.array([1]), rows[1:2])
            naive[1] = collections.deque([rows[1]] * k, maxlen=k)
        for i in range(n):
            np.testing.assert_array_equal(hist.flat()[i], np.concatenate(list(naive[i])))


def test_history_observation_names_and_newest_row():
    env = RampMeteringEnv(history_cycles=2)
    obs, _ = env.reset(seed=0)
    layout = env.task.observation_layout()
    assert len(layout) == obs.size == 28 and layout[0] == "occupancy/100 S1 [t-1]" and layout[14] == "occupancy/100 S1 [t]"
    np.testing.assert_array_equal(obs[:14], obs[14:])  # at reset every row is the first one
    obs, *_ = env.step(np.zeros(3, np.float32))
    plain = RampMeteringEnv()
    plain.reset(seed=0)
    np.testing.assert_array_equal(obs[14:], plain.step(np.zeros(3, np.float32))[0])
    with pytest.raises(ValueError, match="history_cycles"):
        RampMeteringEnv(history_cycles=0)


def test_step_before_reset_raises_on_every_face():
    with pytest.raises(ResetNeeded):
        RampMeteringEnv().step(np.zeros(3, np.float32))
    with pytest.raises(ResetNeeded):
        RampMeteringVectorEnv(2).step(np.zeros((2, 3), np.float32))
    with pytest.raises(ResetNeeded):
        gym.make("ramp_env/RampMetering-v2").step(np.zeros(3, np.float32))


def test_unknown_action_parameters_are_named():
    with pytest.raises(ValueError, match=r"action 'setpoint': unknown parameter\(s\) \['gain'\]; valid: \['low_fraction'"):
        RampMeteringEnv(action={"type": "setpoint", "gain": 2.0})
    with pytest.raises(ValueError, match="residual: unknown base 'pid'"):
        RampMeteringEnv(action={"type": "residual", "base": "pid"})
    ctx = ControllerContext.from_env(RampMeteringEnv(action="setpoint"))
    with pytest.raises(ValueError, match="does not set greens directly"):
        ctx.action_from_green(np.full((1, 3), 20.0))


def test_reward_baseline_subtracts_the_same_day_without_metering_on_every_face():
    """-0.1 (TTS - TTS of the same day without metering): the episode return is the paired
    difference; the subtracted term does not depend on the actions."""
    a, b = RampMeteringEnv(reward_baseline="no-metering"), RampMeteringEnv(metering=False)
    a.reset(seed=4)
    b.reset(seed=4)
    ret = 0.0
    acts = np.random.default_rng(2).uniform(-1, 1, (360, 3)).astype(np.float32)
    for act in acts:
        _, r, _, _, info = a.step(act)
        _, _, _, _, dark = b.step(act)
        ret += r
    assert ret == pytest.approx(-0.1 * (info["kpis"]["tts_vehh"] - dark["kpis"]["tts_vehh"]), rel=1e-9)
    venv = RampMeteringVectorEnv(2, reward_baseline="no-metering")
    venv.reset(seed=[4, 5])
    total = np.zeros(2)
    for k in range(361):  # across the autoreset
        _, r, term, _, info = venv.step(np.zeros((2, 3), np.float32))
        total += r
        if k == 359:
            assert term.all()
            tts = info["kpis"]["tts_vehh"]
    single = RampMeteringEnv(reward_baseline="no-metering")
    single.reset(seed=5)
    single_ret = sum(single.step(np.zeros(3, np.float32))[1] for _ in range(360))
    assert single_ret == pytest.approx(total[1], rel=1e-12) and tts[1] > 0
    with pytest.raises(ValueError, match="reward_baseline: unknown value 'alinea'"):
        RampMeteringEnv(reward_baseline="alinea")


def test_observation_records_render_the_names_and_carry_feature_subject_and_lag():
    from ramp_env.task.observations import ELAPSED, RAMP_FLOW, ObservationEntry

    env = RampMeteringEnv(observation="rich", history_cycles=2)
    records = env.task.observation_records()
    assert [e.name for e in records] == env.task.observation_layout()
    ramps = env.task.network.ramp_names
    assert records[-1] == ObservationEntry(RAMP_FLOW, "ramp", ramps[-1], 0)
    assert records[-1].name == f"ramp flow/saturation {ramps[-1]} [t]"
    assert ObservationEntry(ELAPSED, "time", None, 1).name == "elapsed fraction of the horizon [t-1]"
    assert [e.lag for e in records] == [1] * 34 + [0] * 34
    assert {e.subject for e in records if e.kind == "segment"} == set(env.task.network.segment_names)
