"""The stochastic breakdown model: Weibull breakdown flows, the window trigger, hysteresis, the drop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import constant_scenario, ctm_config, road, run_cycles

from ramp_env.road.diagrams import hcm
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import OnRamp
from ramp_env.road.scenarios import DemandProfile, DemandVariation, Scenario

DIAGRAM = hcm(105.0, 2000.0, 0.85, 80.0)
CAP2 = 2 * DIAGRAM.capacity_vehph_per_lane  # the 2-lane bottleneck of the lane-drop road
SHAPE = 12.0


def lane_drop_road():
    """3 lanes for 2 km, then 2 lanes for 2 km: the first 2-lane cell is the bottleneck."""
    return road([(2.0, 3), (2.0, 2)], DIAGRAM, cell_length_km=0.5)


def rising_demand(hours=3.0, low=0.6, high=1.15):
    """Origin demand rising linearly from ``low`` to ``high`` x the bottleneck's capacity."""
    profile = DemandProfile((0.0, hours), {"origin": (low * CAP2, high * CAP2)})
    return Scenario("rising", 0.0, hours, profile, DemandVariation(0, 0, 0, 0))


def weibull_cdf(x):
    return 1.0 - np.exp(-(np.asarray(x) ** SHAPE))


def test_breakdown_probability_recovered_from_simulated_days_matches_the_weibull():
    """Product-limit estimate (Brilon et al. 2005) over simulated no-metering days: a day that
    breaks down is an uncensored capacity observation at its 5-min (8-cycle) inflow before the
    breakdown; a day that does not is censored at its largest 5-min inflow. (The breakdown flow is
    a day's draw, so the observations are days, not Brilon's independent intervals.) Demand rises
    to 0.98 x capacity, so about 40 % of the days are censored. Draws below the floor (0.8 x capacity)
    break down at the floor."""
    n = 1500
    net = lane_drop_road()
    sim = Simulator(net, rising_demand(high=0.98), ctm_config(breakdown_shape=SHAPE, metering=False), n=n)
    sim.reset([np.random.default_rng(s) for s in range(n)])
    b = int(net.first_cell[1])
    assert sim.bottleneck_cells().tolist() == [b]
    seen = np.zeros(n)  # largest 5-min inflow so far (fraction of capacity)
    at = np.full(n, np.nan)  # the 5-min inflow that broke the day down
    while not sim.done[0]:
        before = sim.broken[:, b].copy()
        out = sim.step(np.zeros((n, 0)))
        q = out.window_inflow_vehph[:, b] / CAP2
        new = sim.broken[:, b] & ~before & np.isnan(at)
        at[new] = q[new]
        seen = np.where(np.isnan(at), np.maximum(seen, q), seen)
    broke = ~np.isnan(at)
    flows = np.where(broke, at, seen)
    assert 0.3 < 1.0 - broke.mean() < 0.5
    order = np.argsort(flows, kind="stable")
    q, d = flows[order], broke[order]
    at_risk = n - np.arange(n)
    surv = np.cumprod(np.where(d, (at_risk - 1.0) / at_risk, 1.0))
    assert np.all(at[broke] >= 0.8 - 1e-9)  # the floor: no day broke below 0.8 x capacity
    grid = np.linspace(0.81, 0.97, 17)  # above the floor the truncated Weibull's CDF is the Weibull's
    est = 1.0 - surv[np.searchsorted(q, grid, side="right") - 1]
    # Kolmogorov-Smirnov-like distance; the DKW 95 % band for 1500 days is 0.035
    assert np.max(np.abs(est - weibull_cdf(grid))) < 0.035


def test_the_day_draws_come_from_the_configured_weibull_and_none_gives_the_median():
    cfg = ctm_config(breakdown_shape=10.0, breakdown_scale=0.98)
    x = np.sort(cfg.params.breakdown_fractions(np.random.default_rng(0), 20000))
    emp = np.arange(1, x.size + 1) / x.size
    assert np.max(np.abs(emp - (1.0 - np.exp(-((x / 0.98) ** 10.0))))) < 0.015  # Kolmogorov-Smirnov distance
    assert cfg.params.breakdown_fractions(None, 3) == pytest.approx([0.98 * math.log(2.0) ** 0.1] * 3)


def test_overload_shorter_than_the_window_does_not_break_the_bottleneck_down():
    """A merge overloaded for 40 s (demand 1.2 x its supply) stays free: its 5-min inflow stays
    far below the breakdown flow; the deterministic model breaks it down at once."""
    ramp = OnRamp("R", "S2", lanes=1, storage_veh=1000.0)
    net = road([(2.0, 3), (2.0, 3)], DIAGRAM, cell_length_km=0.5, onramps=[ramp])
    cap = 3 * DIAGRAM.capacity_vehph_per_lane
    t = (0.0, 0.5, 0.5 + 1e-6, 0.5 + 40 / 3600, 0.5 + 40 / 3600 + 1e-6, 1.0)
    origin = (0.75 * cap,) * 6
    ramp_d = (0.05 * cap, 0.05 * cap, 0.45 * cap, 0.45 * cap, 0.05 * cap, 0.05 * cap)  # 40 s of 1.2 x capacity
    scen = Scenario("spike", 0.0, 1.0, DemandProfile(t, {"origin": origin, "R": ramp_d}), DemandVariation(0, 0, 0, 0))
    results = {}
    for model in ("stochastic", "deterministic"):
        sim = Simulator(net, scen, ctm_config(breakdown=model, metering=False), n=1)
        sim.reset([None])
        merge_cell = int(net.first_cell[1])
        occ = []
        while not sim.done[0]:
            occ.append(sim.step(np.zeros((1, 1))).cell_occupancy_pct[0, merge_cell])
        results[model] = (int(sim.kpis.breakdowns[0]), max(occ))
    crit = DIAGRAM.critical_occupancy_pct
    assert results["stochastic"][0] == 0 and results["stochastic"][1] < crit  # the merge never left free flow
    assert results["deterministic"][1] > crit  # the instant drop pushed the merge cell past critical


def test_broken_bottleneck_discharges_one_minus_eps_of_capacity_and_recovers_only_below_critical():
    net = lane_drop_road()
    b = int(net.first_cell[1])
    hours = 3.0
    # 1 h at 1.1 x capacity, then 0.5 x capacity: the queue forms, discharges, then dissolves
    profile = DemandProfile((0.0, 1.0, 1.0 + 1e-6, hours), {"origin": (1.1 * CAP2, 1.1 * CAP2, 0.5 * CAP2, 0.5 * CAP2)})
    scen = Scenario("peak", 0.0, hours, profile, DemandVariation(0, 0, 0, 0))
    eps = 0.12
    sim = Simulator(net, scen, ctm_config(capacity_drop=eps, metering=False), n=1)
    sim.reset([None])
    crit = DIAGRAM.critical_occupancy_pct
    states, occ, exited = [], [], []
    while not sim.done[0]:
        out = sim.step(np.zeros((1, 0)))
        states.append(bool(sim.broken[0, b]))
        occ.append(out.cell_occupancy_pct[0, b])
        exited.append(sim.counters[0, 1])
    states, occ, exited = np.array(states), np.array(occ), np.array(exited)
    first = int(np.argmax(states))
    assert states.any() and sim.kpis.breakdowns[0] == 1
    # queue discharge in the broken state, measured at the exit over 30 min well after the breakdown
    k0, k1 = first + 30, first + 75
    assert np.all(states[k0:k1])
    assert (exited[k1] - exited[k0]) / ((k1 - k0) * 40 / 3600) == pytest.approx((1 - eps) * CAP2, rel=0.01)
    # hysteresis: broken for as long as the bottleneck's occupancy is above critical
    after = np.arange(states.size) >= first
    assert np.all(states[after & (occ > crit + 1e-9)])
    recovery = first + int(np.argmax(~states[first:]))
    assert not states[recovery] and occ[recovery] < crit
    assert occ[recovery - 1] >= crit - 1.0  # it recovered as the queue emptied, not before


def test_a_cleared_incident_queue_discharges_at_the_dropped_rate_until_it_dissolves():
    from ramp_env.road.scenarios import LaneChange

    net = road([(3.0, 3), (2.0, 3)], DIAGRAM, cell_length_km=0.5)
    cap3 = 3 * DIAGRAM.capacity_vehph_per_lane
    profile = DemandProfile((0.0, 2.5), {"origin": (0.8 * cap3, 0.8 * cap3)})
    scen = Scenario("incident", 0.0, 2.5, profile, DemandVariation(0, 0, 0, 0), (LaneChange("S2", 2, 0.25, 0.75),))
    sim = Simulator(net, scen, SimConfig(metering=False), n=1)
    sim.reset([None])
    b = int(net.first_cell[1])
    states, exited = [], []
    while not sim.done[0]:
        sim.step(np.zeros((1, 0)))
        states.append(bool(sim.broken[0, b]))
        exited.append(sim.counters[0, 1])
    states, exited = np.array(states), np.array(exited)
    t = np.arange(1, states.size + 1) * 40 / 3600
    assert states[(t > 0.4) & (t < 0.75)].all()  # broken during the incident ...
    after = np.flatnonzero((t > 0.8) & states)
    assert after.size > 10  # ... and after it, while its queue discharges
    k0, k1 = after[2], after[-3]
    assert (exited[k1] - exited[k0]) / ((k1 - k0) * 40 / 3600) == pytest.approx(0.9 * cap3, rel=0.01)
    assert not states[-1]  # recovered once the queue had gone


@pytest.mark.parametrize("eps", [0.0, 0.1])
def test_capacity_drop_zero_still_breaks_down_but_discharges_capacity(eps):
    net = lane_drop_road()
    sim = Simulator(net, constant_scenario(2.0, 1.2 * CAP2), ctm_config(capacity_drop=eps, metering=False), n=1)
    sim.reset([None])
    run_cycles(sim, 120)
    e0 = sim.counters[0, 1]
    run_cycles(sim, 45)
    assert sim.broken[0].any()
    assert (sim.counters[0, 1] - e0) / 0.5 == pytest.approx((1 - eps) * CAP2, rel=0.01)


def test_added_lane_merge_is_not_a_bottleneck_and_deterministic_has_no_state():
    ramp = OnRamp("R", "S2", lanes=1, storage_veh=100.0)
    add = road([(2.0, 3), (1.0, 4)], DIAGRAM, cell_length_km=0.5, onramps=[ramp])
    sim = Simulator(add, constant_scenario(1.0, 1000.0, {"R": 500.0}), SimConfig(), n=1)
    assert sim.bottleneck_cells().size == 0
    merge = road([(2.0, 3), (1.0, 3)], DIAGRAM, cell_length_km=0.5, onramps=[ramp])
    sim = Simulator(merge, constant_scenario(1.0, 1.2 * CAP2, {"R": 900.0}), ctm_config(breakdown="deterministic"), n=1)
    sim.reset([None])
    run_cycles(sim, 60)
    assert not sim.broken.any() and sim.kpis.breakdowns[0] == 0


@pytest.mark.parametrize("load, breaks", [(0.70, False), (0.78, False), (0.83, True)])
def test_no_breakdown_below_the_floor_whatever_the_draw(load, breaks):
    """A day drawn at 0.5 x capacity (the Weibull's far tail) breaks down only once the bottleneck's
    5-min inflow reaches the floor, 0.8 x capacity; below it the bottleneck stays free all day."""
    net = lane_drop_road()
    sim = Simulator(net, constant_scenario(2.0, load * CAP2), SimConfig(metering=False), n=1)
    sim.reset([None])
    sim.breakdown_fraction[:] = 0.5
    run_cycles(sim, 180)
    assert sim.config.params.breakdown_floor == 0.8
    assert bool(sim.kpis.breakdowns[0]) is breaks


def test_the_floor_consumes_no_draw_and_keeps_the_draws_above_it():
    """Truncation by clipping in the kernel: the generator's stream and the stored draws are the
    same with and without a floor."""
    net = lane_drop_road()
    sims = [Simulator(net, rising_demand(), ctm_config(breakdown_floor=f), n=4) for f in (0.0, 0.8)]
    for sim in sims:
        sim.reset([np.random.default_rng(s) for s in range(4)])
    assert np.array_equal(sims[0].breakdown_fraction, sims[1].breakdown_fraction)
    assert np.array_equal(sims[0].demand_days, sims[1].demand_days)
