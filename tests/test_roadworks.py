"""The `roadworks` task: the published lane closure is the day's and its overrun the day's luck, the
work zone's capacity (HCM 2010) in the plant, config validation, the observation's roadworks entries
(and that nothing of the future leaks into them), the roadworks-aware controllers, and the sizing."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest

import ramp_env  # noqa: F401  (registers the ids)
from baselines.base import Measurements
from baselines.schedules import RoadworksSchedule
from conftest import assert_schedule_at_defaults_is_its_base, ci_text, run_tampered, study_quoted, task_day, task_env
from ramp_env.plants.simulator import Simulator
from ramp_env.road.network import paper_network
from ramp_env.road.roadworks import HCM2010_SHORT_TERM_WORK_ZONE_PCPHPL, Closure, RoadworksModel, roadworks_model_from_dict
from ramp_env.road.scenarios import load_scenario, scenario_from_dict
from ramp_env.road.sizing import closure_queue
from ramp_env.suite import get_task

NET = paper_network()
SCEN = load_scenario("roadworks")
CYCLE_S = 40.0


def test_published_closure_is_the_days_and_the_overrun_its_luck():
    env1, info1 = task_day("roadworks", 104, 1)
    env2, info2 = task_day("roadworks", 104, 2)
    np.testing.assert_array_equal(info1["work_zone_plan"], info2["work_zone_plan"])  # the day's, whatever the draw
    c1, c2 = (e.unwrapped.task.sim.closures[0] for e in (env1, env2))
    assert c1.segment == c2.segment and c1.end_h != c2.end_h
    model = SCEN.roadworks
    segments = set()
    for seed in range(100, 130):
        env, info = task_day("roadworks", seed, 0)
        plan, closure = info["work_zone_plan"], env.unwrapped.task.sim.closures[0]
        assert model.pickup_window_h[0] <= plan[1] <= model.pickup_window_h[1]
        assert plan[1] <= closure.end_h <= plan[1] + model.max_overrun_min / 60.0  # never lifted early
        assert closure.start_h == SCEN.start_h and NET.segment_index(closure.segment) == plan[0]
        assert plan[2] == pytest.approx(1.0 - model.capacity_fraction(NET, closure.segment))
        segments.add(closure.segment)
    assert len(segments) >= 5


def test_work_zone_capacity_is_hcm_2010s_short_term_base_per_open_lane():
    model = RoadworksModel()
    assert model.work_zone_capacity_vehphpl == HCM2010_SHORT_TERM_WORK_ZONE_PCPHPL == 1600.0
    for seg in NET.segments:
        left = model.capacity_fraction(NET, seg.name) * seg.lanes * seg.diagram.capacity_vehph_per_lane
        assert left == pytest.approx((seg.lanes - 1) * 1600.0)
    busy = RoadworksModel(work_intensity_pcphpl=-160.0)  # HCM's heaviest work activity
    assert busy.capacity_fraction(NET, "S4") == pytest.approx(2 * 1440.0 / (3 * NET.segments[3].diagram.capacity_vehph_per_lane))


def test_the_closure_takes_its_segments_lanes_until_it_is_lifted():
    sim = Simulator(NET, SCEN)
    sim.reset([np.random.default_rng(7)])
    closure = sim.closures[0]
    t0 = SCEN.cycle_start_h(CYCLE_S)
    on = closure.active(t0)
    assert on[0] and not on[-1]
    cells = NET.cell_segment == NET.segment_index(closure.segment)
    base = SCEN.lanes_schedule(NET, CYCLE_S)
    np.testing.assert_allclose(sim.lanes_schedules[0][np.ix_(on, cells)], closure.capacity_fraction * base[np.ix_(on, cells)])
    np.testing.assert_array_equal(sim.lanes_schedules[0][:, ~cells], base[:, ~cells])
    np.testing.assert_array_equal(sim.lanes_schedules[0][~on], base[~on])


def test_nominal_day_and_scenarios_without_roadworks_have_no_closure():
    env = task_env("roadworks")
    _, info = env.reset(seed=3, options={"nominal_day": True})
    assert env.unwrapped.task.sim.closures == [None] and not info["work_zone_plan"].any() and info["work_zone_loss"] == 0
    plain = gym.make("ramp_env/RampMetering-v2")
    _, info = plain.reset(seed=3)
    assert "work_zone_plan" not in info and plain.unwrapped.task.roadworks is None
    assert not any("closure" in name for name in plain.unwrapped.task.observation_layout())


def test_vehicles_conserved_under_a_closure():
    sim = Simulator(NET, SCEN, n=4)
    sim.reset([np.random.default_rng(s) for s in range(4)])
    v0 = sim.vehicles().copy()
    for _ in range(sim.n_cycles):
        sim.step(np.full((4, 3), 20.0))
    np.testing.assert_allclose(sim.vehicles(), v0 + sim.counters[:, 0] - sim.counters[:, 1], rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("change, message", [
    ({"pickup_window_h": [7.0, 6.5]}, "pickup_window_h"),
    ({"lanes_closed": 0}, "lanes_closed"),
    ({"work_intensity_pcphpl": 400.0}, "work_intensity_pcphpl"),
    ({"overrun_mean_min": -1.0}, "overrun_mean_min"),
    ({"crews": 2}, "unknown key"),
])
def test_config_validation_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        roadworks_model_from_dict(change)


def test_model_must_fit_the_network_and_horizon_and_loads_from_a_scenario_toml():
    with pytest.raises(ValueError, match="horizon"):
        SCEN.with_overrides(roadworks={"pickup_window_h": [9.5, 10.5]}).check(NET)
    with pytest.raises(ValueError, match="unknown segment 'S9'"):
        SCEN.with_overrides(roadworks={"segments": ["S9"]}).check(NET)
    with pytest.raises(ValueError, match="leaves no lane open"):
        SCEN.with_overrides(roadworks={"lanes_closed": 3, "segments": ["S4"]}).check(NET)
    data = {"name": "works", "start_h": 6.0, "end_h": 10.0,
            "demand": {"times_h": [6.0, 10.0], "origin": [3000, 3000], "R1": [500, 500], "R2": [500, 500], "R3": [500, 500]},
            "roadworks": {"segments": ["S4"], "pickup_window_h": [6.5, 7.5]}}
    assert scenario_from_dict(data).roadworks == RoadworksModel(segments=("S4",), pickup_window_h=(6.5, 7.5))


def test_observation_at_cycle_k_depends_on_nothing_after_cycle_k():
    """The future after the published pick-up changed (the overrun 30 min longer): every observation
    and info entry up to the one read after the cycle the closure would have been lifted in is the
    same, bit for bit; then the site report shows the closure still in place."""
    seed, env = 106, task_env("roadworks")
    env.reset(seed=seed, options={"draw": 1})
    closure = env.unwrapped.task.sim.closures[0]
    t0 = SCEN.cycle_start_h(CYCLE_S)
    lifted = int(np.flatnonzero(~closure.active(t0))[0])  # the first cycle without it

    def later(task):  # the same day and draw, lifted 30 min later: a change from cycle `lifted` on only
        sim = task.sim
        sim.closures[0] = Closure(closure.segment, closure.start_h, closure.end_h + 0.5, closure.kind, closure.capacity_fraction)
        sim.lanes_schedules[0] = SCEN.lanes_schedule(NET, CYCLE_S, sim.closures[0])
        task.roadworks.reset(np.array([0]), sim)

    a, infos_a = run_tampered(task_env("roadworks"), seed, lifted + 3)
    b, infos_b = run_tampered(task_env("roadworks"), seed, lifted + 3, later)
    np.testing.assert_array_equal(a[:lifted + 1], b[:lifted + 1])  # observation k is read after cycle k - 1
    for x, y in zip(infos_a[:lifted + 1], infos_b[:lifted + 1]):
        for key in x:
            np.testing.assert_array_equal(np.asarray(x[key], dtype=object), np.asarray(y[key], dtype=object), err_msg=key)
    layout = env.unwrapped.task.observation_layout()
    now = layout.index("lane closure capacity loss (last cycle)")
    loss = 1.0 - closure.capacity_fraction
    np.testing.assert_allclose(a[:lifted + 1, now], loss, rtol=1e-6)  # in place from the start, read each cycle
    assert a[lifted + 1, now] == 0 and b[lifted + 1, now] == pytest.approx(loss, rel=1e-6)
    assert infos_a[lifted + 1]["work_zone_loss"] == 0 and infos_b[lifted + 1]["work_zone_loss"] == pytest.approx(loss)
    plan = infos_a[0]["work_zone_plan"]  # the published closure, the same from the first observation on
    np.testing.assert_allclose(a[:, layout.index("published lane closure pick-up (fraction of the horizon)")],
                               (plan[1] - 6.0) / 4.0, rtol=1e-6)
    np.testing.assert_allclose(a[:, layout.index("published lane closure segment (index / (segments - 1))")], plan[0] / 6.0,
                               rtol=1e-6)


def test_roadworks_schedule_reads_the_published_closure_and_the_site_only():
    s = RoadworksSchedule(closure_setpoint_scale=0.8, hold_min=30.0)
    plan = np.array([[3.0, 6.5, 0.45], [3.0, 6.5, 0.45], [3.0, 6.5, 0.45], [0.0, 6.5, 0.5], [0.0, 0.0, 0.0]])
    m = Measurements(*(np.zeros((5, 3)),) * 6, time_h=np.array([6.2, 6.9, 7.1, 6.9, 6.2]),
                     work_zone_plan=plan, work_zone_loss=np.array([0.45, 0.0, 0.0, 0.5, 0.0]))
    ctx = SimpleNamespace(n_ramps=3, segment=np.array([0, 3, 6]))  # R1 on S1, R2 on S4, R3 on S7
    np.testing.assert_allclose(s.scale(m, ctx), [[0.8, 0.8, 1.0],   # in place: the ramps at or upstream of S4
                                                 [0.8, 0.8, 1.0],   # lifted, within the hold
                                                 [1.0, 1.0, 1.0],   # after the hold
                                                 [0.8, 1.0, 1.0],   # on S1: R1 only
                                                 [1.0, 1.0, 1.0]])  # no closure
    with pytest.raises(ValueError, match="work_zone_plan"):
        s.scale(Measurements(*(np.zeros((1, 3)),) * 6), ctx)
    with pytest.raises(ValueError, match="hold_min"):
        RoadworksSchedule(hold_min=-5.0)


def test_roadworks_controller_at_its_defaults_is_the_tuned_controller():
    assert_schedule_at_defaults_is_its_base("roadworks", "hero-roadworks-tuned", RoadworksSchedule())  # scale 1


def test_roadworks_task_in_the_suite_and_its_sizing_arithmetic():
    task = get_task("roadworks")
    # do no harm: the rule of score 1 on its references (room's CI below 2 %), as score 2's frozen protocol has it
    assert task.options == {"scenario": "roadworks"} and task.do_no_harm
    model = SCEN.roadworks
    queues = {s: closure_queue(NET, SCEN, Closure(s, 6.0, 7.0, "", model.capacity_fraction(NET, s)))
              for s in ("S4", "S5", "S6")}
    assert queues["S4"][0] == pytest.approx(1123, abs=1) and queues["S4"][1] == pytest.approx(145, abs=1)
    assert min(q for q, _ in queues.values()) == pytest.approx(1048, abs=1)  # data/scenario_roadworks.toml, rule 4
    middle = closure_queue(NET, SCEN, Closure("S4", 6.0, 6.625, "", model.capacity_fraction(NET, "S4")))[0]
    assert middle == pytest.approx(522, abs=1)


def test_the_roadworks_page_quotes_its_tuning_files_and_the_capacity_left():
    from pathlib import Path

    from baselines.tuned import load_tuned

    page = (Path(__file__).resolve().parents[1] / "docs" / "tasks_roadworks.md").read_text()
    for policy in ("hero-roadworks", "alinea-roadworks"):
        d = load_tuned(policy, "roadworks")
        assert f"{d['objective_default_vehh']:.1f} → {d['objective_tuned_vehh']:.1f}" in page, policy
    hero = load_tuned("hero-roadworks", "roadworks")
    assert f"worth {100 * (1 - hero['objective_tuned_vehh'] / hero['objective_default_vehh']):.2f} % of TTS to HERO" in page
    for seg in NET.segments:
        row = (f"| {seg.name} | {seg.lanes} | {seg.diagram.capacity_vehph_per_lane:.0f} | "
               f"{SCEN.roadworks.capacity_fraction(NET, seg.name):.3f} |")
        assert row in page, row


def test_mpc_plans_with_the_published_closure_and_holds_an_overrun():
    from conftest import mpc_plans_until

    from ramp_env.task.config import EnvConfig
    from ramp_env.task.metering import MeteringTask

    task = MeteringTask(EnvConfig(scenario="roadworks"), 1)
    task.reset(np.array([0]), [np.random.default_rng(5)])  # S2, published 06:31, lifted 19 min late
    plan, closure = task.published_closures[0], task.sim.closures[0]
    t0 = SCEN.cycle_start_h(CYCLE_S)
    due, lifted = int(np.flatnonzero(t0 >= plan.end_h)[0]), int(np.flatnonzero(~closure.active(t0))[0])
    assert lifted - due >= 8
    published = SCEN.lanes_schedule(NET, CYCLE_S, plan)
    seen = mpc_plans_until(task, lifted + 4, "lanes_schedules")
    for k, lanes in seen:
        if k <= due or k > lifted:  # the permit's closure: lifted on time (never the actual overrun)
            np.testing.assert_array_equal(lanes[k:], published[k:])
        else:  # past the published pick-up, still in place: the lanes now, held
            np.testing.assert_array_equal(lanes[k:], np.broadcast_to(lanes[k], lanes[k:].shape))
            assert (lanes[k] < published[-1]).any()
    assert {k <= due for k, _ in seen} == {True, False} and any(due < k <= lifted for k, _ in seen)


def test_the_roadworks_page_quotes_the_protocol_study_and_says_there_is_no_room():
    row, page = study_quoted("roadworks", "tasks_roadworks.md")
    lo, hi = row["causal_room_pct_ci95"]
    assert lo < 0 < hi and f"+{ci_text(row['causal_room_pct'], row['causal_room_pct_ci95'])}" in page
    assert "**none**" in page and row["scored_as"] == "do-no-harm" and "**do-no-harm**" in page
    tts = row["mean_tts"]
    assert f"`hero-roadworks-tuned` {tts['hero-roadworks-tuned']:.1f}" in page and f"{tts['hero-tuned']:.1f}" in page
    assert f"the plan's {tts['stochastic-plan']:.1f}" in page


def test_mpc_plans_an_on_time_pick_up_as_published():
    from conftest import mpc_plans_until

    from ramp_env.task.config import EnvConfig
    from ramp_env.task.metering import MeteringTask

    task = MeteringTask(EnvConfig(scenario="roadworks"), 1)
    task.reset(np.array([0]), [np.random.default_rng(5)])
    plan = task.published_closures[0]
    sim = task.sim  # lifted on time: no overrun
    sim.closures[0] = Closure(plan.segment, plan.start_h, plan.end_h, plan.kind, plan.capacity_fraction)
    sim.lanes_schedules[0] = SCEN.lanes_schedule(NET, CYCLE_S, sim.closures[0])
    task.roadworks.reset(np.array([0]), sim)
    published = SCEN.lanes_schedule(NET, CYCLE_S, plan)
    due = int(np.flatnonzero(SCEN.cycle_start_h(CYCLE_S) >= plan.end_h)[0])
    seen = mpc_plans_until(task, due + 8, "lanes_schedules")
    for k, lanes in seen:
        np.testing.assert_array_equal(lanes[k:], published[k:], err_msg=f"cycle {k}")
    assert any(k > due for k, _ in seen)


def test_a_scenario_override_keeps_the_tasks_readings():
    env = task_env("roadworks")
    with pytest.raises(ValueError, match="keep the scenario's roadworks"):
        env.reset(seed=3, options={"scenario": {"roadworks": None}})
    plain = gym.make("ramp_env/RampMetering-v2")
    with pytest.raises(ValueError, match="keep the scenario's roadworks"):
        plain.reset(seed=3, options={"scenario": {"roadworks": {}}})
    rain = task_env("rain")
    with pytest.raises(ValueError, match="precipitation"):
        rain.reset(seed=3, options={"scenario": {"weather": {"precipitation": "snow", "intensities": {"light": 1.0}}}})
