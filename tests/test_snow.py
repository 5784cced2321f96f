"""The `snow` task: the rain task's weather model with snow's classes (HCM 2010 Exhibit 10-15's snow
rows, Agarwal et al.'s speed loss), its info keys and observation entries named for snow, nothing of
the future in them, the weather-responsive controllers on it, and rain's model unchanged by it."""

from __future__ import annotations

import numpy as np
import pytest

import ramp_env  # noqa: F401  (registers the ids)
from agents.protocol.references import canonical
from baselines.schedules import WeatherSchedule
from conftest import assert_schedule_at_defaults_is_its_base, run_tampered, task_env
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario
from ramp_env.road.sizing import rain_queue
from ramp_env.suite import get_task
from ramp_env.road.weather import (HCM2010_EXHIBIT_10_15_SNOW, SNOW_FREE_SPEED_REDUCTION, Rain, WeatherModel,
                              weather_model_from_dict)

NET = paper_network()
SCEN = load_scenario("snow")
CYCLE_S = 40.0


def _env():
    return task_env("snow")


def test_snow_model_takes_hcms_snow_rows_and_agarwals_speed_loss():
    m = SCEN.weather
    assert m.precipitation == "snow" and m.capacity_reduction == dict(HCM2010_EXHIBIT_10_15_SNOW)
    assert HCM2010_EXHIBIT_10_15_SNOW == {"light": 0.0429, "moderate": 0.0866, "heavy": 0.1104, "very-heavy": 0.2243}
    assert m.speed_reduction("very-heavy") == pytest.approx(0.13)  # Agarwal et al. (2005): 11-15 % in heavy snow
    for kind, loss in HCM2010_EXHIBIT_10_15_SNOW.items():  # the lighter classes in proportion (the stated assumption)
        assert SNOW_FREE_SPEED_REDUCTION[kind] == pytest.approx(0.13 * loss / 0.2243)
    assert sum(m.intensities.values()) == pytest.approx(1.0)


def test_rain_model_is_unchanged_by_the_precipitation_field():
    rain = load_scenario("rain").weather
    assert rain.precipitation == "rain" and rain.free_speed_reduction == 0.05
    assert "precipitation" not in canonical(rain)  # omitted at its default: rain's fingerprints stay
    assert "precipitation" in canonical(SCEN.weather)


@pytest.mark.parametrize("change, message", [
    ({"precipitation": "hail"}, "unknown 'hail'"),
    ({"precipitation": "snow", "intensities": {"medium": 1.0}}, "unknown or no intensity class"),
    ({"precipitation": "snow", "intensities": {"light": 1.0}, "free_speed_reduction": {"light": 0.9}},
     "free_speed_reduction.light"),
])
def test_config_validation_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        weather_model_from_dict(change)


def test_forecast_is_the_days_and_the_info_and_observation_speak_of_snow():
    env = _env()
    _, info1 = env.reset(seed=104, options={"draw": 1})
    layout = env.unwrapped.task.observation_layout()
    assert "rain_forecast" not in info1 and "snow capacity loss/0.25 (last cycle)" in layout
    _, info2 = _env().reset(seed=104, options={"draw": 2})
    np.testing.assert_array_equal(info1["snow_forecast"], info2["snow_forecast"])
    for seed in range(100, 115):
        f = _env().reset(seed=seed)[1]["snow_forecast"]
        assert 6.5 <= f[0] <= 8.5 and f[2] in HCM2010_EXHIBIT_10_15_SNOW.values()


def test_observation_at_cycle_k_depends_on_nothing_after_cycle_k():
    """As rain's: the snow moved 40 min later changes nothing read before it falls."""
    seed, env = 106, _env()
    env.reset(seed=seed, options={"draw": 1})
    snow = env.unwrapped.task.privileged_rains[0]
    t0 = SCEN.cycle_start_h(CYCLE_S)
    first = int(np.flatnonzero(snow.active(t0))[0])

    def later(task):
        sim = task.sim
        moved = Rain(snow.start_h + 2 / 3, snow.end_h + 2 / 3, snow.intensity, snow.capacity_reduction, snow.speed_reduction)
        sim.rains[0] = moved
        sim.lanes_schedules[0] = SCEN.lanes_schedule(NET, CYCLE_S, moved)
        sim.weather_speed_factor[0] = moved.speed_factors(t0)
        task.weather.reset(np.array([0]), sim)

    a, infos_a = run_tampered(_env(), seed, first + 3)
    b, _ = run_tampered(_env(), seed, first + 3, later)
    np.testing.assert_array_equal(a[:first + 1], b[:first + 1])
    gauge = env.unwrapped.task.observation_layout().index("snow capacity loss/0.25 (last cycle)")
    assert (a[:first + 1, gauge] == 0).all() and a[first + 1, gauge] == pytest.approx(snow.capacity_reduction / 0.25)
    assert infos_a[first + 1]["snow_capacity_loss"] == pytest.approx(snow.capacity_reduction)


def test_weather_controller_reads_the_snow_readings_and_at_its_defaults_is_the_tuned_controller():
    assert_schedule_at_defaults_is_its_base("snow", "hero-weather-tuned", WeatherSchedule())


def test_snow_task_in_the_suite_and_its_sizing_arithmetic():
    assert get_task("snow").options == {"scenario": "snow"} and not get_task("snow").do_no_harm
    m = SCEN.weather
    queues = [rain_queue(NET, SCEN, "S4", Rain(7.5, 8.5, k, m.capacity_reduction[k], m.speed_reduction(k)))[0]
              for k in HCM2010_EXHIBIT_10_15_SNOW]
    np.testing.assert_allclose(queues, [310, 523, 658, 1322], atol=1)  # data/scenario_snow.toml, rule 4
    assert WeatherModel(precipitation="snow", intensities={"light": 1.0}).speed_reduction("light") == pytest.approx(
        SNOW_FREE_SPEED_REDUCTION["light"])


def test_the_snow_page_quotes_its_tuning_files_and_the_protocol_study():
    from pathlib import Path

    from baselines.tuned import load_tuned
    from conftest import ci_text, study_quoted

    page = (Path(__file__).resolve().parents[1] / "docs" / "tasks_snow.md").read_text()
    for policy in ("hero-weather", "alinea-weather"):
        d = load_tuned(policy, "snow")
        assert f"{d['objective_default_vehh']:.1f} → {d['objective_tuned_vehh']:.1f}" in page, policy
    row, text = study_quoted("snow", "tasks_snow.md")
    assert f"+{ci_text(row['causal_room_pct'], row['causal_room_pct_ci95'])}" in text and row["causal_room_pct_ci95"][0] > 0
    tts = row["mean_tts"]
    assert f"`hero-weather-tuned` {tts['hero-weather-tuned']:.1f}" in text and f"the plan's {tts['stochastic-plan']:.1f}" in text
    assert row["scored_as"] == "do-no-harm" and "**do-no-harm**" in text
    for kind, loss in HCM2010_EXHIBIT_10_15_SNOW.items():
        assert f"| {kind} | " in page and f"| {100 * loss:.2f} % | {100 * SNOW_FREE_SPEED_REDUCTION[kind]:.2f} % |" in page


def test_the_tasks_page_quotes_every_information_tasks_room():
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    study = json.loads((root / "docs" / "protocol_study.json").read_text())["tasks"]
    page = (root / "docs" / "tasks.md").read_text().replace("−", "-")
    for task in ("rain", "snow", "calendar", "roadworks"):
        row = study[task]
        lo, hi = row["causal_room_pct_ci95"]
        assert f"| {row['causal_room_pct']:+.2f} [{lo:.2f}, {hi:.2f}] |" in page, task
