"""The (day, draw) grid: a draw changes the day's luck and nothing else; every policy runs the same grid."""

import numpy as np
import pytest

from agents.evaluation import run_task
from agents.protocol.stochastic_plan import PLAN_DRAWS, cases, replay_on_draws
from baselines.planning import Rollout
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.envs.vector_env import RampMeteringVectorEnv


def _reset(draws, seed=7, **options):
    venv = RampMeteringVectorEnv(len(draws), **options)
    venv.reset(seed=[seed] * len(draws), options={"draw": list(draws)})
    return venv.task.sim


def test_a_draw_keeps_the_demand_and_changes_the_luck():
    sim = _reset([0, 1, 2, 1], scenario="incident")
    for i in (1, 2):
        np.testing.assert_array_equal(sim.demand_days[i], sim.demand_days[0])
    assert not np.array_equal(sim.breakdown_fraction[1], sim.breakdown_fraction[0])
    assert not np.array_equal(sim.breakdown_fraction[1], sim.breakdown_fraction[2])
    assert sim.incidents[1] != sim.incidents[2]
    np.testing.assert_array_equal(sim.breakdown_fraction[1], sim.breakdown_fraction[3])  # the same draw, the same luck
    assert sim.incidents[1] == sim.incidents[3]


def test_draw_zero_is_the_days_own_stream():
    legacy = RampMeteringVectorEnv(2, scenario="incident")
    legacy.reset(seed=[3, 4])
    sim = _reset([0], seed=3, scenario="incident")
    np.testing.assert_array_equal(sim.breakdown_fraction[0], legacy.task.sim.breakdown_fraction[0])
    np.testing.assert_array_equal(sim.demand_days[0], legacy.task.sim.demand_days[0])
    assert sim.incidents[0] == legacy.task.sim.incidents[0]


def test_a_draw_changes_sensor_noise_and_faults_but_not_the_demand_seen():
    venv = RampMeteringVectorEnv(3, sensor_noise=0.05, sensor_faults=True)
    obs, _ = venv.reset(seed=[5, 5, 5], options={"draw": [1, 2, 1]})
    for _ in range(60):
        obs, *_ = venv.step(np.ones((3, venv.task.n_ramps)))
    assert not np.array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(obs[0], obs[2])


def test_single_env_matches_the_vector_slot():
    env = RampMeteringEnv(scenario="incident")
    env.reset(seed=11, options={"draw": 3})
    sim = _reset([3], seed=11, scenario="incident")
    np.testing.assert_array_equal(env.task.sim.breakdown_fraction[0], sim.breakdown_fraction[0])
    assert env.task.sim.incidents[0] == sim.incidents[0]


@pytest.mark.parametrize("bad", [-1, 1.5, True, "2", [1, 2]])
def test_a_bad_draw_is_refused_before_anything_changes(bad):
    venv = RampMeteringVectorEnv(3)
    venv.reset(seed=[1, 2, 3])
    before = venv.task.sim.rho.copy(), venv.task.sim.demand_days.copy()
    with pytest.raises(ValueError, match="draw"):
        venv.reset(seed=[4, 5, 6], options={"draw": bad})
    np.testing.assert_array_equal(venv.task.sim.rho, before[0])
    np.testing.assert_array_equal(venv.task.sim.demand_days, before[1])


def test_a_draw_needs_a_drawn_day():
    with pytest.raises(ValueError, match="drawn day"):
        RampMeteringVectorEnv(1).reset(seed=1, options={"draw": 1, "nominal_day": True})


def test_two_policies_run_the_same_grid():
    seeds, draws = cases([120, 121], [0, 1, 2])
    runs = [run_task(name, "incident", seeds, draws=draws)[0] for name in ("no-metering", "alinea")]
    keys = [[(r["seed"], r["draw"]) for r in recs] for recs in runs]
    assert keys[0] == keys[1] == list(zip(seeds, draws))
    # common random numbers: dark signals on a case do not depend on which other cases ran beside it
    alone = run_task("no-metering", "incident", [121], draws=[2])[0][0]
    assert alone["tts"] == pytest.approx(runs[0][-1]["tts"], rel=1e-12)
    assert alone["breakdowns"] == runs[0][-1]["breakdowns"]


def test_plan_draws_are_never_test_draws():
    assert min(PLAN_DRAWS) >= 1000


def test_a_sample_average_rollout_is_the_mean_of_its_draws():
    venv = RampMeteringVectorEnv(2)
    venv.reset(seed=[130, 130], options={"draw": [1, 2]})
    task = venv.task
    snaps = [task.snapshot(0), task.snapshot(1)]
    greens = np.random.default_rng(0).uniform(10.0, 30.0, (1, 3, task.sim.n_cycles, task.n_ramps))
    both = Rollout(task.network, task.scenario, task.plant_config, 1, 3, 10.0, draws=2).run(snaps, greens)
    each = [Rollout(task.network, task.scenario, task.plant_config, 1, 3, 10.0).run([s], greens) for s in snaps]
    np.testing.assert_allclose(both, (each[0] + each[1]) / 2.0, rtol=1e-12)


def test_a_plan_replays_on_every_draw_of_its_day():
    venv = RampMeteringVectorEnv(1)
    greens = np.full((2, venv.task.sim.n_cycles, venv.task.n_ramps), 20.0)
    seeds, draws = cases([140, 141], [0, 1])
    recs = run_task(replay_on_draws({"green_s": greens}, 2), "nominal", seeds, draws=draws)[0]
    fixed = run_task(replay_on_draws({"green_s": greens[:1]}, 1), "nominal", [141], draws=[1])[0]
    assert recs[3]["tts"] == pytest.approx(fixed[0]["tts"], rel=1e-12)


NOISE_AS_LUCK = {"variation": {"noise_source": "luck"}}


def _reset_noise_as_luck(draws, seed=7, scenario="rain"):
    venv = RampMeteringVectorEnv(len(draws), scenario=scenario)
    venv.reset(seed=[seed] * len(draws), options={"draw": list(draws), "scenario": NOISE_AS_LUCK})
    return venv.task.sim


def test_noise_as_luck_changes_only_the_minute_scale_noise():
    day, luck = _reset([0, 1, 2], scenario="rain"), _reset_noise_as_luck([0, 1, 2, 1])
    quiet = RampMeteringVectorEnv(1, scenario="rain")
    quiet.reset(seed=[7], options={"scenario": {"variation": {"noise_sd": 0.0}}})
    profile = quiet.task.sim.demand_days[0]
    np.testing.assert_array_equal(luck.demand_days[0], day.demand_days[0])  # draw 0: the day's own noise
    np.testing.assert_array_equal(luck.demand_days[1], luck.demand_days[3])  # the same draw, the same noise
    assert not np.array_equal(luck.demand_days[1], luck.demand_days[2])
    for i in (1, 2):  # the day's scale and shift kept: the noise is relative (5 % sd) around the same profile
        ratio = luck.demand_days[i][profile > 0] / profile[profile > 0]
        assert abs(np.mean(ratio) - 1.0) < 0.02 and 0.02 < np.std(ratio) < 0.08
    np.testing.assert_array_equal(luck.breakdown_fraction, np.concatenate([day.breakdown_fraction, day.breakdown_fraction[1:2]]))
    for i in range(3):  # the forecast is the day's, the rain that falls the luck's, both as before
        np.testing.assert_array_equal(luck.forecasts[i], day.forecasts[i])
        assert luck.rains[i] == day.rains[i]


def test_a_bad_noise_source_is_named():
    with pytest.raises(ValueError, match=r"variation.noise_source must be one of \['day', 'luck'\]"):
        RampMeteringVectorEnv(1).reset(
            seed=[1], options={"scenario": {"variation": {"noise_source": "week"}}})
