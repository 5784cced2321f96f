"""The `calendar` task: the day's type (and an event's start) is the day's, drawn after its demand;
what each type does to the demand; config validation; the observation's calendar entries, known
from the start of the day, and nothing of the future in them; the calendar-aware controllers."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import ramp_env  # noqa: F401  (registers the ids)
from baselines.base import Measurements
from baselines.schedules import CalendarSchedule
from conftest import assert_schedule_at_defaults_is_its_base, run_tampered, study_quoted
from ramp_env.road.day_types import DAY_TYPES, CalendarModel, calendar_model_from_dict
from ramp_env.plants.simulator import Simulator
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario
from ramp_env.road.sizing import event_load
from ramp_env.suite import get_task

NET = paper_network()
SCEN = load_scenario("calendar")
NOMINAL = load_scenario("nominal")
CYCLE_S = 40.0


def _days(seeds, scenario=SCEN):
    sim = Simulator(NET, scenario, n=len(seeds))
    sim.reset([np.random.default_rng(s) for s in seeds])
    return sim


def test_the_day_type_is_drawn_after_the_demand_and_changes_it_as_its_type_says():
    seeds = list(range(100, 140))
    cal, nom = _days(seeds), _days(seeds, NOMINAL)
    kinds = {d.day_type for d in cal.calendar_days}
    assert kinds == set(DAY_TYPES)
    t_mid = SCEN.cycle_start_h(CYCLE_S) + CYCLE_S / 7200.0
    model = SCEN.calendar
    for i, day in enumerate(cal.calendar_days):
        base = nom.demand_days[i]  # the same seed's demand: the calendar draws after it
        if day.day_type == "workday":
            np.testing.assert_array_equal(cal.demand_days[i], base)
        elif day.day_type == "holiday":
            np.testing.assert_allclose(cal.demand_days[i], 0.85 * base)
        else:
            assert model.event_start_window_h[0] <= day.event_start_h <= model.event_start_window_h[1]
            extra = cal.demand_days[i] - base
            on = (t_mid >= day.event_start_h - 1.0) & (t_mid < day.event_start_h)
            np.testing.assert_allclose(extra[on, 0], 0.7 * 1400.0)  # veh/h over the hour before the start
            np.testing.assert_allclose(extra[on, 1], 0.3 * 1400.0)
            np.testing.assert_array_equal(extra[~on], 0.0)
            np.testing.assert_array_equal(extra[:, 2:], 0.0)


def test_the_day_type_is_the_days_whatever_the_draw():
    env = gym.make(get_task("calendar").env_id)
    infos = [env.reset(seed=107, options={"draw": d})[1] for d in (0, 1, 2)]
    for info in infos[1:]:
        np.testing.assert_array_equal(info["day_type"], infos[0]["day_type"])
        assert info["event_start_h"] == infos[0]["event_start_h"]
    _, plain = env.reset(seed=107, options={"nominal_day": True})
    assert not plain["day_type"].any() and plain["event_start_h"] == 0.0


@pytest.mark.parametrize("change, message", [
    ({"day_types": {"workday": 0.5, "weekend": 0.5}}, "day_types"),
    ({"day_types": {"workday": 0.5, "event": 0.4}}, "sum to 1"),
    ({"holiday_scale": 0.0}, "holiday_scale"),
    ({"event_vehicles": -1.0}, "event_vehicles"),
    ({"event_start_window_h": [9.0, 8.0]}, "event_start_window_h"),
    ({"event_streams": {"origin": 0.5}}, "event_streams"),
    ({"fireworks": True}, "unknown key"),
])
def test_config_validation_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        calendar_model_from_dict(change)


def test_the_model_must_fit_the_network_and_the_horizon():
    with pytest.raises(ValueError, match="unknown stream"):
        NOMINAL.with_overrides(calendar={"event_streams": {"R9": 1.0}}).check(NET)
    with pytest.raises(ValueError, match="horizon"):
        NOMINAL.with_overrides(calendar={"event_start_window_h": [6.2, 7.0]}).check(NET)
    draws = [CalendarModel().draw(np.random.default_rng(s)) for s in range(400)]
    assert draws == [CalendarModel().draw(np.random.default_rng(s)) for s in range(400)]  # the generator's, nothing else
    shares = {t: sum(d.day_type == t for d in draws) / 400 for t in DAY_TYPES}
    assert shares == pytest.approx({"workday": 0.5, "holiday": 0.2, "event": 0.3}, abs=0.06)
    assert all((d.event_start_h is None) == (d.day_type != "event") for d in draws)


def test_observation_at_cycle_k_depends_on_nothing_after_cycle_k():
    """The demand after cycle k changed (the event's traffic doubled): every observation and info
    entry up to the one read after cycle k is the same, bit for bit; the calendar entries are the
    published day, the same from the first observation on."""
    seed = next(s for s in range(100, 200) if _days([s]).calendar_days[0].day_type == "event")
    env = gym.make(get_task("calendar").env_id)
    a, infos_a = run_tampered(env, seed, 200)
    day = env.unwrapped.task.sim.calendar_days[0]
    k = int((day.event_start_h - 1.0 - 6.0) * 90) + 3  # a few cycles into the event's arrivals

    def more_traffic_later(task):
        task.sim.demand_days[0, k + 1:, :2] += 500.0

    b, infos_b = run_tampered(gym.make(get_task("calendar").env_id), seed, 200, more_traffic_later)
    np.testing.assert_array_equal(a[:k + 2], b[:k + 2])
    for x, y in zip(infos_a[:k + 2], infos_b[:k + 2]):
        for key in x:
            np.testing.assert_array_equal(np.asarray(x[key], dtype=object), np.asarray(y[key], dtype=object), err_msg=key)
    assert not np.array_equal(a[k + 2:], b[k + 2:])
    layout = env.unwrapped.task.observation_layout()
    np.testing.assert_array_equal(a[:, layout.index("day type event")], 1.0)
    np.testing.assert_allclose(a[:, layout.index("event start (fraction of the horizon; 0: no event)")],
                               (day.event_start_h - 6.0) / 4.0, rtol=1e-6)


def test_calendar_schedule_reads_the_day_and_the_clock_only():
    s = CalendarSchedule(holiday_setpoint_scale=1.2, event_setpoint_scale=0.9, lead_min=60.0)
    one_hot = np.eye(3)[[0, 1, 2, 2, 2]]
    m = Measurements(*(np.zeros((5, 3)),) * 6, time_h=np.array([7.0, 7.0, 7.9, 8.2, 9.1]), day_type=one_hot,
                     event_start_h=np.array([0.0, 0.0, 9.0, 9.0, 9.0]))
    ctx = SimpleNamespace(n_ramps=3)
    np.testing.assert_allclose(s.scale(m, ctx), np.repeat([[1.0], [1.2], [1.0], [0.9], [1.0]], 3, axis=1))
    with pytest.raises(ValueError, match="day_type"):
        s.scale(Measurements(*(np.zeros((1, 3)),) * 6), ctx)
    with pytest.raises(ValueError, match="event_setpoint_scale"):
        CalendarSchedule(event_setpoint_scale=5.0)


def test_calendar_controller_at_its_defaults_is_the_tuned_controller():
    assert_schedule_at_defaults_is_its_base("calendar", "hero-calendar-tuned", CalendarSchedule())  # every scale 1


def test_calendar_task_in_the_suite_and_its_sizing_arithmetic():
    assert get_task("calendar").options == {"scenario": "calendar"}
    without, with_event = event_load(NET, SCEN, "S4", 9.5)
    assert (round(without, 2), round(with_event, 2)) == (0.81, 1.05)  # data/scenario_calendar.toml, rule 3


def test_the_calendar_page_quotes_its_tuning_files():
    from pathlib import Path

    from baselines.tuned import load_tuned

    page = (Path(__file__).resolve().parents[1] / "docs" / "tasks_calendar.md").read_text()
    for policy, label in (("hero-calendar", "HERO"), ("alinea-calendar", "ALINEA")):
        d = load_tuned(policy, "calendar")
        assert f"{label} {d['objective_default_vehh']:.1f} → {d['objective_tuned_vehh']:.1f}" in page.replace("\n", " "), policy


def test_the_calendar_page_quotes_the_protocol_study():
    row, _ = study_quoted("calendar", "tasks_calendar.md")
    assert row["causal_room_pct_ci95"][0] < 0 < row["causal_room_pct_ci95"][1]  # "none that this protocol can show"
