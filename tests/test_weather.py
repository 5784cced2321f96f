"""The `rain` task: the forecast is the day's and the rain the day's luck, the rain's capacity and
speed loss in the plant, config validation, the observation's weather entries (and that nothing of
the future leaks into them), the weather-responsive controllers, and the MPC's causality."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ramp_env  # noqa: F401  (registers the ids)
from baselines.base import Measurements
from baselines.schedules import WeatherSchedule
from conftest import (assert_schedule_at_defaults_is_its_base, ci_text, mpc_plans_until, run_tampered, study_quoted,
                      task_day, task_env)
from ramp_env.plants.simulator import Simulator
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario, scenario_from_dict
from ramp_env.road.sizing import rain_queue
from ramp_env.suite import get_task
from ramp_env.road.weather import HCM2010_EXHIBIT_10_15_RAIN, Rain, WeatherModel, weather_model_from_dict

NET = paper_network()
SCEN = load_scenario("rain")
CYCLE_S = 40.0


def _env(**options):
    return task_env("rain", **options)


def _day(seed: int, draw: int):
    return task_day("rain", seed, draw)


def test_forecast_is_the_days_and_the_rain_is_its_luck():
    env1, info1 = _day(104, 1)
    env2, info2 = _day(104, 2)
    np.testing.assert_array_equal(info1["rain_forecast"], info2["rain_forecast"])  # the day's, whatever the draw
    r1, r2 = env1.unwrapped.task.privileged_rains[0], env2.unwrapped.task.privileged_rains[0]
    assert (r1.start_h, r1.end_h) != (r2.start_h, r2.end_h) and r1.intensity == r2.intensity
    _, other = _day(105, 1)
    assert not np.array_equal(other["rain_forecast"], info1["rain_forecast"])
    model = SCEN.weather
    for seed in range(100, 120):
        f = _day(seed, 0)[1]["rain_forecast"]
        assert model.start_window_h[0] <= f[0] <= model.start_window_h[1] and f[1] > f[0]
        assert f[2] in HCM2010_EXHIBIT_10_15_RAIN.values()


def test_nominal_day_and_scenarios_without_weather_draw_no_rain():
    env = _env()
    _, info = env.reset(seed=3, options={"nominal_day": True})
    assert env.unwrapped.task.privileged_rains == [None] and not info["rain_forecast"].any()
    plain = gym.make("ramp_env/RampMetering-v2")
    _, info = plain.reset(seed=3)
    assert "rain_forecast" not in info and plain.unwrapped.task.weather is None
    assert not any("rain" in name for name in plain.unwrapped.task.observation_layout())


def test_rain_takes_its_capacity_share_and_free_flow_speed_while_it_falls():
    sim = Simulator(NET, SCEN)
    sim.reset([np.random.default_rng(7)])
    rain = sim.rains[0]
    t0 = SCEN.cycle_start_h(CYCLE_S)
    on = rain.active(t0)
    assert on.any() and (~on).any()
    dry = SCEN.lanes_schedule(NET, CYCLE_S)
    np.testing.assert_allclose(sim.lanes_schedules[0][on], (1.0 - rain.capacity_reduction) * dry[on])
    np.testing.assert_array_equal(sim.lanes_schedules[0][~on], dry[~on])
    np.testing.assert_allclose(sim.weather_speed_factor[0], np.where(on, 0.95, 1.0))
    # light traffic: the detectors' speeds (flow / density) drop by the rain's 5 % once it falls
    sim = Simulator(NET, SCEN.with_overrides(demand_scale=0.3))
    sim.reset([np.random.default_rng(7)])
    first = int(np.flatnonzero(on)[0])
    speeds = np.array([sim.step(np.full((1, 3), 29.0)).speed_kmh[0].copy() for _ in range(first + 10)])
    np.testing.assert_allclose(speeds[first + 9] / speeds[first - 1], 0.95, rtol=0.01)


def test_vehicles_conserved_under_rain():
    sim = Simulator(NET, SCEN, n=4)
    sim.reset([np.random.default_rng(s) for s in range(4)])
    v0 = sim.vehicles().copy()
    for _ in range(sim.n_cycles):
        sim.step(np.full((4, 3), 20.0))
    entered, exited = sim.counters[:, 0], sim.counters[:, 1]
    np.testing.assert_allclose(sim.vehicles(), v0 + entered - exited, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("change, message", [
    ({"start_window_h": [9.0, 8.0]}, "start_window_h"),
    ({"intensities": {"light": 0.5, "drizzle": 0.5}}, "intensities"),
    ({"intensities": {"light": 0.5, "heavy": 0.4}}, "sum to 1"),
    ({"capacity_reduction": {"light": 1.0, "medium": 0.07, "heavy": 0.14}}, "capacity_reduction.light"),
    ({"free_speed_reduction": 0.9}, "free_speed_reduction"),
    ({"start_error_sd_min": -1.0}, "start_error_sd_min"),
    ({"duration_median_min": 200.0}, "max_duration_min"),
    ({"cloudiness": 0.3}, "unknown key"),
])
def test_config_validation_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        weather_model_from_dict(change)


def test_model_must_fit_the_horizon_and_loads_from_a_scenario_toml():
    with pytest.raises(ValueError, match="horizon"):
        SCEN.with_overrides(weather={"start_window_h": [9.5, 10.5]}).check(NET)
    data = {"name": "wet", "start_h": 6.0, "end_h": 10.0,
            "demand": {"times_h": [6.0, 10.0], "origin": [3000, 3000], "R1": [500, 500], "R2": [500, 500], "R3": [500, 500]},
            "weather": {"start_window_h": [7.0, 7.5], "intensities": {"heavy": 1.0}}}
    scen = scenario_from_dict(data)
    assert scen.weather == WeatherModel(start_window_h=(7.0, 7.5), intensities={"heavy": 1.0})


def test_observation_at_cycle_k_depends_on_nothing_after_cycle_k():
    """The whole future after a cut changed (the rain moved later): every observation and info
    entry before the rain falls is the same, bit for bit; once it falls, the gauge shows it."""
    seed, env = 106, _env()
    env.reset(seed=seed, options={"draw": 1})
    rain = env.unwrapped.task.privileged_rains[0]
    t0 = SCEN.cycle_start_h(CYCLE_S)
    first = int(np.flatnonzero(rain.active(t0))[0])  # the first cycle it rains in

    def later(task):  # the same day and draw, the rain 40 min later: a change after cycle first - 1 only
        sim = task.sim
        moved = Rain(rain.start_h + 2 / 3, rain.end_h + 2 / 3, rain.intensity, rain.capacity_reduction,
                     rain.speed_reduction)
        sim.rains[0] = moved
        sim.lanes_schedules[0] = SCEN.lanes_schedule(NET, CYCLE_S, None, moved)
        sim.weather_speed_factor[0] = moved.speed_factors(t0)
        task.weather.reset(np.array([0]), sim)

    a, infos_a = run_tampered(_env(), seed, first + 3)
    b, infos_b = run_tampered(_env(), seed, first + 3, later)
    np.testing.assert_array_equal(a[:first + 1], b[:first + 1])  # observation k is read after cycle k - 1
    for x, y in zip(infos_a[:first + 1], infos_b[:first + 1]):
        for key in x:
            np.testing.assert_array_equal(np.asarray(x[key], dtype=object), np.asarray(y[key], dtype=object), err_msg=key)
    layout = env.unwrapped.task.observation_layout()
    gauge = layout.index("rain capacity loss/0.2 (last cycle)")
    assert (a[:first + 1, gauge] == 0).all() and a[first + 1, gauge] == pytest.approx(rain.capacity_reduction / 0.2)
    assert infos_a[first + 1]["rain_capacity_loss"] == pytest.approx(rain.capacity_reduction)
    # the forecast entries: the day's, the same from the first observation on
    f = infos_a[0]["rain_forecast"]
    np.testing.assert_allclose(a[:, layout.index("forecast rain capacity loss/0.2")], f[2] / 0.2, rtol=1e-6)
    np.testing.assert_allclose(a[:, layout.index("forecast rain start (fraction of the horizon)")], (f[0] - 6.0) / 4.0,
                               rtol=1e-6)


def test_weather_schedule_reads_the_forecast_and_the_gauge_only():
    s = WeatherSchedule(wet_setpoint_scale=0.9, lead_min=30.0)
    f = np.array([[7.5, 8.5, 0.07], [7.5, 8.5, 0.07], [7.5, 8.5, 0.0], [0.0, 0.0, 0.0]])
    m = Measurements(*(np.zeros((4, 3)),) * 6, time_h=np.array([6.9, 7.1, 7.6, 8.0]),
                     weather_capacity_loss=np.array([0.0, 0.0, 0.0, 0.02]), weather_forecast=f)
    np.testing.assert_array_equal(s.wet(m), [False, True, False, True])
    with pytest.raises(ValueError, match="rain_forecast"):
        s.wet(Measurements(*(np.zeros((1, 3)),) * 6))
    with pytest.raises(ValueError, match="lead_min"):
        WeatherSchedule(lead_min=-5.0)


def test_weather_controller_at_its_defaults_is_the_tuned_controller():
    assert_schedule_at_defaults_is_its_base("rain", "hero-weather-tuned", WeatherSchedule())  # scale 1, lead 0


def test_mpc_sees_the_rain_only_once_it_falls():
    from ramp_env.task.config import EnvConfig
    from ramp_env.task.metering import MeteringTask

    task = MeteringTask(EnvConfig(scenario="rain"), 1)
    task.reset(np.array([0]), [np.random.default_rng(4)])
    start = int(np.flatnonzero(task.privileged_rains[0].active(SCEN.cycle_start_h(CYCLE_S)))[0])
    seen = mpc_plans_until(task, start + 4, "weather_speed_factor")
    for k, factor in seen:
        np.testing.assert_array_equal(factor[k:], 1.0 if k < start else 0.95)
    assert any(k < start for k, _ in seen) and any(k >= start for k, _ in seen)


def test_rain_task_in_the_suite_and_its_sizing_arithmetic():
    task = get_task("rain")
    assert task.options == {"scenario": "rain"} and not task.do_no_harm
    heavy = Rain(7.5, 8.5, "heavy", 0.1413, 0.05)
    queue, _ = rain_queue(NET, SCEN, "S4", heavy)
    dry, _ = rain_queue(NET, SCEN, "S4", Rain(7.5, 8.5, "light", 0.0, 0.0))
    assert queue == pytest.approx(838, abs=1) and dry == pytest.approx(141, abs=1)  # data/scenario_rain.toml, rule 4


def test_the_rain_page_quotes_its_tuning_files():
    from pathlib import Path

    from baselines.tuned import load_tuned

    page = (Path(__file__).resolve().parents[1] / "docs" / "tasks_rain.md").read_text()
    for policy in ("hero-weather", "alinea-weather"):
        d = load_tuned(policy, "rain")
        assert f"{d['objective_default_vehh']:.1f} → {d['objective_tuned_vehh']:.1f}" in page, policy
    hero = load_tuned("hero-weather", "rain")
    gain = 100 * (1 - hero["objective_tuned_vehh"] / hero["objective_default_vehh"])
    assert f"worth {gain:.1f} % of TTS to HERO" in page


def test_the_rain_page_quotes_the_protocol_study():
    row, page = study_quoted("rain", "tasks_rain.md")
    assert f"+{ci_text(row['causal_room_pct'], row['causal_room_pct_ci95'])}" in page and row["causal_room_pct_ci95"][0] > 0
    tts = row["mean_tts"]
    assert f"`hero-weather-tuned` {tts['hero-weather-tuned']:.1f}" in page and f"{tts['hero-tuned']:.1f}" in page
    assert f"the plan's {tts['stochastic-plan']:.1f}" in page
