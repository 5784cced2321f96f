"""Detector faults (ramp_env.task.sensor_faults): validation, the chain's shares, held and stuck readings,
flags in the observation and info, determinism on every face, the controllers' hold."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ramp_env  # noqa: F401  (registers the ids)
from baselines.alinea import Alinea
from baselines.base import ControllerContext, Measurements
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.task.observations import FAULT
from ramp_env.envs.parallel_env import RampMeteringParallelEnv
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
from ramp_env.task.sensor_faults import DROPOUT, OK, STUCK, SensorFaults
from ramp_env.suite import get_task
from ramp_env.task.config import EnvConfig
from ramp_env.task.draws import sub_env_seeds
from ramp_env.task.metering import MeteringTask

#: Short faults, so that a few dozen cycles see onsets and recoveries.
BUSY = {"dropout_share": 0.3, "dropout_mean_min": 4.0, "stuck_share": 0.1, "stuck_mean_min": 4.0}


def _actions(n_steps: int, n: int, seed: int = 5) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (n_steps, n, 3)).astype(np.float32)


@pytest.mark.parametrize("fields, match", [
    ({"dropout_share": 1.2}, "dropout_share must be a fraction in \\[0, 1\\)"),
    ({"stuck_share": -0.1}, "stuck_share must be a fraction"),
    ({"dropout_share": 0.6, "stuck_share": 0.5}, "dropout_share \\+ stuck_share must be below 1"),
    ({"dropout_mean_min": 0.0}, "dropout_mean_min must be a duration in \\(0, 1e6\\] min"),
    ({"stuck_mean_min": float("nan")}, "stuck_mean_min must be a duration"),
    ({"stuck_value": "high"}, "stuck_value: unknown value 'high'; valid: \\['last', 'zero'\\]"),
    ({"stuck_flag_after_min": -1.0}, "stuck_flag_after_min must be None or a duration"),
    ({"onset": 0.1}, "unknown field\\(s\\) \\['onset'\\]; valid: \\['dropout_share'"),
])
def test_bad_fault_options_raise_naming_the_field(fields, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(sensor_faults=fields)


def test_bad_option_kinds_and_impossible_rates_raise():
    with pytest.raises(ValueError, match="sensor_faults must be None, True, a dict"):
        EnvConfig(sensor_faults="on")
    # 90 % dropout leaving within one cycle needs an onset probability above 1 per cycle
    with pytest.raises(ValueError, match="onset probability .* > 1 per cycle"):
        MeteringTask(EnvConfig(sensor_faults={"dropout_share": 0.9, "dropout_mean_min": 0.5}), 1)


def test_the_chain_has_the_configured_stationary_shares():
    for model in (SensorFaults(), SensorFaults(**BUSY)):
        p = model.transition_matrix(40.0)
        np.testing.assert_allclose(p.sum(axis=1), 1.0)
        pi = model.stationary()
        np.testing.assert_allclose(pi @ p, pi, atol=1e-15)
        # the mean sojourn in a fault is its configured duration (geometric, in 40 s cycles)
        np.testing.assert_allclose(1.0 / p[DROPOUT, OK] * 40.0 / 60.0, model.dropout_mean_min)
        np.testing.assert_allclose(1.0 / p[STUCK, OK] * 40.0 / 60.0, model.stuck_mean_min)


def test_long_run_share_of_faulty_station_cycles_matches_the_model():
    task = MeteringTask(EnvConfig(sensor_faults=BUSY), 32)
    task.reset(np.arange(32), [np.random.default_rng(s) for s in range(32)])
    greens = np.full((32, 3), 20.0)
    states = []
    for _ in range(task.horizon):
        task.step(greens, [])
        states.append(task.faults.state.copy())
    s = np.array(states)  # 360 x 32 x 7 = 80640 station-cycles, sojourns of 6 cycles
    assert abs(np.mean(s == DROPOUT) - 0.3) < 0.015
    assert abs(np.mean(s == STUCK) - 0.1) < 0.01
    onsets = np.mean((s[1:] == DROPOUT) & (s[:-1] == OK)) / np.mean(s[:-1] == OK)
    assert abs(onsets - task.faults.model.transition_matrix(40.0)[OK, DROPOUT]) < 0.01


def test_faults_off_changes_nothing_and_on_leaves_the_noise_stream_alone():
    def run(**options):
        env = RampMeteringEnv(sensor_noise=0.05, **options)
        obs, _ = env.reset(seed=11)
        out = [obs]
        for a in _actions(40, 1)[:, 0]:
            out.append(env.step(a)[0])
        return np.array(out), env
    plain, _ = run()
    off, env_off = run(sensor_faults=None)
    np.testing.assert_array_equal(plain, off)
    assert env_off.task.faults is None and "detector_fault" not in env_off.reset(seed=1)[1]
    # faults on with zero shares: the same noisy readings, flags appended and all zero
    idle, env_idle = run(sensor_faults={"dropout_share": 0.0, "stuck_share": 0.0})
    np.testing.assert_array_equal(idle[:, :plain.shape[1]], plain)
    assert idle.shape[1] == plain.shape[1] + 7 and not idle[:, plain.shape[1]:].any()


def test_a_dropout_holds_the_last_good_reading_and_raises_its_flag_a_stuck_one_stays_silent():
    env = RampMeteringEnv(sensor_faults=BUSY, sensor_noise=0.02)
    _, info = env.reset(seed=3)
    task = env.task
    prev, seen = info, {DROPOUT: 0, STUCK: 0}
    last_good = np.array(info["occupancy_pct"])
    for a in _actions(120, 1)[:, 0]:
        info = env.step(a)[4]
        state = task.faults.state[0]
        occ, flag = info["occupancy_pct"], info["detector_fault"]
        np.testing.assert_array_equal(flag, state == DROPOUT)  # stuck stations are not flagged by default
        for g in range(7):
            if state[g] == DROPOUT:
                assert occ[g] == last_good[g] and info["speed_kmh"][g] == task.faults.held[1, 0, g]
                seen[DROPOUT] += 1
            elif state[g] == STUCK:
                assert occ[g] == last_good[g]  # the reading before the onset, repeated
                seen[STUCK] += 1
            else:
                assert occ[g] != prev["occupancy_pct"][g] or occ[g] == 0.0  # a live, noisy reading
                last_good[g] = occ[g]
        prev = info
    assert seen[DROPOUT] > 20 and seen[STUCK] > 5
    # the privileged outputs stay the simulator's true values
    true_occ = task.privileged_outputs.occupancy_pct[0]
    assert not np.array_equal(true_occ, info["occupancy_pct"])


def test_stuck_at_zero_and_flagged_after_a_while():
    env = RampMeteringEnv(sensor_faults={**BUSY, "dropout_share": 0.0, "stuck_value": "zero",
                                         "stuck_flag_after_min": 2.0})
    env.reset(seed=4)
    run_length, flagged_any = (env.task.faults.state[0] == STUCK).astype(int), False
    for a in _actions(120, 1)[:, 0]:
        info = env.step(a)[4]
        stuck = env.task.faults.state[0] == STUCK
        run_length = np.where(stuck, run_length + 1, 0)
        assert np.all(info["occupancy_pct"][stuck] == 0.0) and np.all(info["flow_vehph"][stuck] == 0.0)
        np.testing.assert_array_equal(info["detector_fault"], run_length > 3)  # 2 min = 3 cycles after the onset
        flagged_any |= info["detector_fault"].any()
    assert flagged_any


def test_the_layout_names_the_flags_only_when_faults_are_on():
    assert len(RampMeteringEnv().task.observation_layout()) == 14
    layout = gym.make("ramp_env/RampMeteringSensorFaults-v2").unwrapped.task.observation_layout()
    assert layout[14:] == [f"{FAULT} S{g}" for g in range(1, 8)]
    env = RampMeteringEnv(sensor_faults=True, observation="rich", history_cycles=2)
    records = env.task.observation_records()
    assert len(records) == 2 * (34 + 7) and env.observation_space.shape == (82,)
    assert [e.name for e in records[-7:]] == [f"{FAULT} S{g} [t]" for g in range(1, 8)]
    obs, _ = env.reset(seed=2)
    np.testing.assert_array_equal(obs[-7:], env.task.faults.flag[0])


def test_the_suite_task_runs_the_nominal_day_with_the_default_model():
    task = get_task("sensor-faults")
    cfg = EnvConfig(**task.options)
    assert task.scenario == "nominal" and cfg.sensor_faults == SensorFaults() and cfg.sensor_noise == 0.05


def test_env_checker_passes_with_faults_on():
    check_env(gym.make("ramp_env/RampMeteringSensorFaults-v2").unwrapped, skip_render_check=True)


def test_same_seed_same_fault_history_on_every_face():
    n, seed, steps = 3, 77, 60
    options = {"sensor_faults": BUSY, "sensor_noise": 0.05}
    acts = _actions(steps, n)
    seeds = sub_env_seeds(seed, n)
    singles = [RampMeteringEnv(**options) for _ in range(n)]
    s_obs = [np.stack([e.reset(seed=s)[0] for e, s in zip(singles, seeds)])]
    native = gym.make_vec("ramp_env/RampMetering-v2", num_envs=n, vectorization_mode="vector_entry_point", **options)
    n_obs = [native.reset(seed=seed)[0]]
    sb3 = RampMeteringVecEnv(n, **options)
    sb3.seed(seed)
    b_obs = [sb3.reset()]
    par = RampMeteringParallelEnv(observation_scope="global", **options)
    p_obs = [par.reset(seed=seeds[0])[0]["R1"]]
    s_flags, n_flags, b_flags, p_flags = [], [], [], []
    for t in range(steps):
        out = [e.step(a) for e, a in zip(singles, acts[t])]
        s_obs.append(np.stack([o[0] for o in out]))
        s_flags.append(np.stack([o[4]["detector_fault"] for o in out]))
        o, _, _, _, info = native.step(acts[t])
        n_obs.append(o)
        n_flags.append(info["detector_fault"])
        sb3.step_async(acts[t])
        o, _, _, infos = sb3.step_wait()
        b_obs.append(o)
        b_flags.append(np.stack([i["detector_fault"] for i in infos]))
        o, _, _, _, infos = par.step({r: acts[t, 0, j:j + 1] for j, r in enumerate(par.possible_agents)})
        p_obs.append(o["R1"])
        p_flags.append(infos["R1"]["detector_fault"])
    np.testing.assert_array_equal(np.array(s_obs), np.array(n_obs))
    np.testing.assert_array_equal(np.array(s_obs), np.array(b_obs))
    np.testing.assert_array_equal(np.array(s_obs)[:, 0], np.array(p_obs))
    np.testing.assert_array_equal(np.array(s_flags), np.array(n_flags))
    np.testing.assert_array_equal(np.array(s_flags), np.array(b_flags))
    np.testing.assert_array_equal(np.array(s_flags)[:, 0], np.array(p_flags))
    assert np.array(s_flags).any() and not np.array(s_flags).all()
    # the next episode from the same generator (reset without a seed): a new history, reproducible
    def two_episodes(env):
        env.reset(seed=seeds[0])
        out = []
        for _ in range(2):
            out.append([env.step(a)[4]["detector_fault"] for a in acts[:30, 0]])
            env.reset()
        return np.array(out)
    a, b = two_episodes(RampMeteringEnv(**options)), two_episodes(RampMeteringEnv(**options))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a[0], a[1])


def test_alinea_holds_its_last_green_while_its_detector_is_flagged():
    env = RampMeteringEnv(sensor_faults=True, observation="rich")
    ctx = ControllerContext.from_env(env)
    ctrl = Alinea(ctx, adaptive=None)
    _, info = env.reset(seed=0)
    ctrl.reset(1)
    first = ctrl.greens(Measurements.from_info(info, ctx))
    fault = np.zeros(7, bool)
    fault[ctx.segment[1]] = True  # R2's measurement segment is out
    info = {**info, "detector_fault": fault, "occupancy_pct": np.full(7, 60.0)}  # a held, congested reading
    m = Measurements.from_info(info, ctx)
    held = ctrl.greens(m)
    assert held[0, 1] == first[0, 1]  # R2 holds its green
    assert held[0, 0] < first[0, 0] and held[0, 2] < first[0, 2]  # the others react to 60 %
    # the same flags read from the rich observation
    obs = env.task.observations()[0]
    assert Measurements.from_observation(obs, ctx).detector_fault.shape == (1, 3)
