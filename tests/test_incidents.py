"""The `incident` task: the day's incident draw, its capacity loss in both plants, conservation,
config validation, invisibility before it starts, and the MPC's causality."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import ramp_env  # noqa: F401  (registers the ids)
from conftest import mpc_plans_until
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.incidents import HCM2010_EXHIBIT_10_17, Incident, IncidentModel, incident_model_from_dict
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario, scenario_from_dict
from ramp_env.suite import get_task
from ramp_env.task.config import EnvConfig
from ramp_env.task.metering import MeteringTask

NET = paper_network()
SCEN = load_scenario("incident")


def _incident(seed: int) -> Incident:
    sim = Simulator(NET, SCEN)
    sim.reset([np.random.default_rng(seed)])
    return sim.incidents[0]


def test_draw_is_deterministic_and_differs_across_test_days():
    a, b = _incident(0), _incident(0)
    assert a == b
    c = _incident(1)
    assert (a.segment, a.start_h) != (c.segment, c.start_h)
    model = SCEN.incidents
    days = [_incident(s) for s in range(2, 12)]
    for inc in days:
        assert inc.segment in model.segments
        assert model.start_window_h[0] <= inc.start_h <= model.start_window_h[1]
        assert inc.end_h > inc.start_h
        lanes = NET.segments[NET.segment_index(inc.segment)].lanes
        assert inc.capacity_fraction == HCM2010_EXHIBIT_10_17[lanes][inc.kind]
    assert len({d.segment for d in days}) > 1


def test_nominal_day_and_scenarios_without_model_draw_no_incident():
    sim = Simulator(NET, SCEN)
    sim.reset([None])
    assert sim.incidents[0] is None
    np.testing.assert_array_equal(sim.lanes_schedules[0], SCEN.lanes_schedule(NET, sim.config.cycle_s))
    plain = Simulator(NET, load_scenario("nominal"))
    plain.reset([np.random.default_rng(3)])
    assert plain.incidents[0] is None


def test_incident_draw_comes_after_the_day_and_breakdown_draws():
    """The same seed gives the same demand day and breakdown flows with and without an incident model."""
    with_inc, without = Simulator(NET, SCEN), Simulator(NET, load_scenario("nominal"))
    with_inc.reset([np.random.default_rng(7)])
    without.reset([np.random.default_rng(7)])
    np.testing.assert_array_equal(with_inc.demand_days, without.demand_days)
    np.testing.assert_array_equal(with_inc.breakdown_fraction, without.breakdown_fraction)


@pytest.mark.parametrize("plant", ["ctm", "metanet"])
def test_capacity_reduced_in_incident_cells_only_while_active(plant):
    inc = Incident("S4", 7.0, 7.5, "one-lane-blocked", 0.49)
    model = IncidentModel(segments=("S4",), start_window_h=(7.0, 7.0), duration_median_min=30.0, duration_log_sd=0.0,
                          types={"one-lane-blocked": 1.0})
    scen = SCEN.with_overrides(incidents=model)
    sim = Simulator(NET, scen, SimConfig(plant=plant))
    sim.reset([np.random.default_rng(0)])
    assert sim.incidents[0] == inc
    lanes, base = sim.lanes_schedules[0], scen.lanes_schedule(NET, sim.config.cycle_s)
    t0 = scen.cycle_start_h(sim.config.cycle_s)
    on, cells = inc.active(t0), NET.cell_segment == NET.segment_index("S4")
    assert on.sum() == 45  # 30 min of 40 s cycles
    np.testing.assert_allclose(lanes[np.ix_(on, cells)], 0.49 * base[np.ix_(on, cells)])
    np.testing.assert_array_equal(lanes[~on], base[~on])
    np.testing.assert_array_equal(lanes[:, ~cells], base[:, ~cells])
    # the plant honours it: the incident cells carry at most the capacity left while it is on
    cap = NET.segments[NET.segment_index("S4")].diagram.capacity_vehph_per_lane * 3 * 0.49
    first = int(np.flatnonzero(cells)[0])
    inflow = []
    for k in range(sim.n_cycles):
        out = sim.step(np.full((1, len(NET.onramps)), sim.config.cycle_s))  # dark signals
        inflow.append(out.window_inflow_vehph[0, first] if plant == "ctm" else out.flow_vehph[0, NET.segment_index("S4")])
        if on[k] and k > np.flatnonzero(on)[0] + 10:
            # METANET's flow is the segment detector's mean (in- and outflow of the cell): allow the transient
            assert out.flow_vehph[0, NET.segment_index("S4")] <= cap * 1.10
    assert np.max(np.asarray(inflow)[~on & (t0 < 7.0)]) > cap  # before it, the merge carried more than that


@pytest.mark.parametrize("plant", ["ctm", "metanet"])
def test_vehicles_conserved_with_an_incident(plant):
    sim = Simulator(NET, SCEN, SimConfig(plant=plant), n=4)
    sim.reset([np.random.default_rng(s) for s in (20, 21, 22, 23)])
    greens = np.full((4, len(NET.onramps)), 15.0)
    while not sim.done.all():
        sim.step(greens)
    entered, exited = sim.counters[:, 0], sim.counters[:, 1]
    np.testing.assert_allclose(sim.initial_vehicles + entered - exited, sim.vehicles(), rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize("change, message", [
    ({"duration_median_min": 0.0}, r"incidents.duration_median_min must be in \[1.0, 600.0\]"),
    ({"duration_log_sd": -0.1}, r"incidents.duration_log_sd must be in \[0.0, 3.0\]"),
    ({"start_window_h": [9.0, 8.0]}, r"incidents.start_window_h must be \[earliest, latest\]"),
    ({"types": {"meteor-strike": 1.0}}, r"incidents.types: unknown .*valid: \['shoulder-disablement'"),
    ({"types": {"one-lane-blocked": 0.5}}, r"incidents.types: probabilities must be in \[0, 1\] and sum to 1"),
    ({"capacity_available": {"3": {"one-lane-blocked": 1.5}}}, r"capacity_available\[3\].one-lane-blocked must be a share"),
    ({"capacity_available": {"three": {}}}, r"incidents.capacity_available: keys are lane counts"),
    ({"colour": "red"}, r"incidents: unknown key\(s\) \['colour'\]"),
])
def test_config_validation_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        incident_model_from_dict({"segments": ["S4"], **change})


def test_model_must_fit_network_and_horizon():
    with pytest.raises(ValueError, match=r"incidents.segments: unknown segment 'S9'; valid: \['S1'"):
        Simulator(NET, SCEN.with_overrides(incidents={"segments": ["S9"]}))
    with pytest.raises(ValueError, match=r"start_window_h \[6.5, 10.5\] must lie in the horizon"):
        Simulator(NET, SCEN.with_overrides(incidents={"start_window_h": [6.5, 10.5]}))
    with pytest.raises(ValueError, match="type 'three-lanes-blocked' leaves no capacity on 3-lane segment S4"):
        Simulator(NET, SCEN.with_overrides(incidents={"segments": ["S4"], "types": {"three-lanes-blocked": 1.0}}))


def test_incidents_table_loads_from_a_scenario_toml():
    data = {"name": "x", "start_h": 6.0, "end_h": 10.0, "demand": {"times_h": [6.0], "origin": [3000], "R1": [500],
                                                                   "R2": [500], "R3": [500]},
            "incidents": {"segments": ["S2"], "duration_median_min": 20.0, "types": {"one-lane-blocked": 1.0},
                          "capacity_available": {"3": {"one-lane-blocked": 0.5}}}}
    scen = scenario_from_dict(data)
    assert scen.incidents.capacity_available == {3: {"one-lane-blocked": 0.5}}
    sim = Simulator(NET, scen)
    sim.reset([np.random.default_rng(1)])
    assert sim.incidents[0].segment == "S2" and sim.incidents[0].capacity_fraction == 0.5


def _observations(scenario: str, seed: int, cycles: int, action=None):
    env = gym.make("ramp_env/RampMetering-v2", scenario=scenario)
    obs, info = env.reset(seed=seed)
    rows, infos = [obs], [info]
    a = env.action_space.sample() * 0 + 0.5 if action is None else action
    for _ in range(cycles):
        obs, _, _, _, info = env.step(a)
        rows.append(obs)
        infos.append(info)
    return env, np.array(rows), infos


def test_nothing_observed_before_the_incident_starts():
    seed = 5
    env, with_inc, infos_inc = _observations("incident", seed, 0)
    inc = env.unwrapped.task.privileged_incidents[0]
    before = int(np.floor((inc.start_h - SCEN.start_h) * 3600.0 / 40.0 - 1e-9)) + 1  # cycles that start before it
    env, with_inc, infos_inc = _observations("incident", seed, before)
    _, without, infos_plain = _observations("nominal", seed, before)
    np.testing.assert_array_equal(with_inc, without)
    for a, b in zip(infos_inc, infos_plain):
        assert a.keys() == b.keys()
        for key in a:
            np.testing.assert_array_equal(np.asarray(a[key], dtype=object), np.asarray(b[key], dtype=object), err_msg=key)
    # one more cycle with the incident on its segment's cells: the detectors see it sooner or later
    _, later_inc, _ = _observations("incident", seed, before + 60)
    _, later_plain, _ = _observations("nominal", seed, before + 60)
    assert not np.array_equal(later_inc, later_plain)


def test_mpc_knows_the_incident_only_once_it_has_started():
    inc = Incident("S4", 7.0, 7.5, "one-lane-blocked", 0.49)
    model = IncidentModel(segments=("S4",), start_window_h=(7.0, 7.0), duration_log_sd=0.0,
                          types={"one-lane-blocked": 1.0})
    task = MeteringTask(EnvConfig(scenario=SCEN.with_overrides(incidents=model)), 1)
    task.reset(np.array([0]), [np.random.default_rng(0)])
    assert task.privileged_incidents[0] == inc
    start = int(np.flatnonzero(inc.active(SCEN.cycle_start_h(40.0)))[0])
    seen = mpc_plans_until(task, start + 4, "lanes_schedules")
    cells = NET.cell_segment == NET.segment_index("S4")
    full = NET.cell_lanes[cells]
    for k, lanes in seen:
        if k < start:  # planned before it: the lanes it sees are the full lanes, every cycle ahead
            np.testing.assert_array_equal(lanes[k:, cells], np.broadcast_to(full, lanes[k:, cells].shape))
        else:  # from its first cycle on: the reduced lanes, held
            np.testing.assert_allclose(lanes[k:, cells], 0.49 * np.broadcast_to(full, lanes[k:, cells].shape))
    assert any(k < start for k, _ in seen) and any(k >= start for k, _ in seen)


def test_incident_task_in_the_suite():
    task = get_task("incident")
    assert task.env_id == "ramp_env/RampMeteringIncident-v2" and task.scenario == "incident"
    env = gym.make(task.env_id)
    env.reset(seed=3)
    assert env.unwrapped.task.privileged_incidents[0] == _incident(3)  # the env's day is the seed's day


def test_sizing_arithmetic_of_an_incident():
    from ramp_env.road.sizing import arrivals_at, incident_queue

    t = np.arange(SCEN.start_h, SCEN.end_h, 1.0 / 60.0)
    cap = 3 * NET.segments[NET.segment_index("S1")].diagram.capacity_vehph_per_lane
    assert arrivals_at(NET, SCEN, "S1", t).max() < 0.99 * cap
    assert incident_queue(NET, SCEN, Incident("S1", 7.75, 8.25, "shoulder-disablement", 0.99)) == (0.0, 0.0)
    one = incident_queue(NET, SCEN, Incident("S1", 7.75, 8.25, "one-lane-blocked", 0.49))
    two = incident_queue(NET, SCEN, Incident("S1", 7.75, 8.25, "two-lanes-blocked", 0.17))
    # D/D/1: while on, the queue grows by arrivals - capacity left; at its end it has grown by their integral
    on = (t >= 7.75) & (t < 8.25)
    grown = np.sum(arrivals_at(NET, SCEN, "S1", t[on]) - 0.49 * cap) / 60.0
    assert one[0] == pytest.approx(grown, rel=0.02)
    assert two[0] > one[0] > 0.0 and 30.0 < one[1] < two[1] < np.inf
