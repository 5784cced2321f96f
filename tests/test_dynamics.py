"""Physics of the Godunov core: conservation, analytic LWR solutions, bottlenecks, ramps."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import constant_scenario, make_sim, road, run_cycles
from hypothesis import given, settings
from hypothesis import strategies as st

from ramp_env.road.diagrams import greenshields, triangular
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import OnRamp, paper_network
from ramp_env.road.scenarios import load_scenario
from ramp_env.units import jam_density_vehpkm

VF, OC = 100.0, 10.0  # triangular law of the toy roads: free speed km/h, critical occupancy %
LANES = 3
RHO_MAX = jam_density_vehpkm(LANES)
W = VF * OC / (100.0 - OC)  # congested wave speed (km/h)


def flow_tri(rho):
    return np.minimum(VF * rho, W * (RHO_MAX - rho))


@pytest.mark.parametrize("scenario", ["nominal", "lane-drop"])
@pytest.mark.parametrize("metering", [True, False])
def test_conservation_bounds_under_random_greens(scenario, metering):
    net = paper_network()
    n = 4
    sim = Simulator(net, load_scenario(scenario), SimConfig(metering=metering), n=n)
    sim.reset([np.random.default_rng(s) for s in range(n)])
    rng = np.random.default_rng(7)
    lanes = sim.lanes_schedules[:, 0]
    rho_max = lanes / 5.5e-3
    while not sim.done[0]:
        sim.step(rng.uniform(10.0, 35.0, size=(n, 3)))  # out-of-range greens are clipped
        assert np.all(sim.rho >= -1e-9) and np.all(sim.rho <= rho_max + 1e-9)
        assert np.all(sim.queue >= 0.0) and np.all(sim.origin_queue >= 0.0)
    balance = sim.initial_vehicles + sim.counters[:, 0] - sim.counters[:, 1] - sim.vehicles()
    assert np.all(np.abs(balance) <= 1e-9 * sim.counters[:, 0])


def _riemann(rho_left, rho_right, diagram, x0_km=20.0, length_km=30.0, hours=0.5):
    net = road([(length_km, LANES)], diagram, cell_length_km=0.1)
    q_left = float(LANES * diagram.flow(100.0 * rho_left / RHO_MAX))
    sim = make_sim(net, constant_scenario(hours, q_left), dt_s=2.0, capacity_drop=0.0)
    x = (np.arange(net.n_cells) + 0.5) * 0.1
    sim.rho[0] = np.where(x < x0_km, rho_left, rho_right)
    run_cycles(sim, sim.n_cycles)
    return x, sim.rho[0]


def test_shock_moves_at_rankine_hugoniot_speed():
    rho_l, rho_r = 45.0, 500.0
    x, rho = _riemann(rho_l, rho_r, triangular(VF, OC, 100.0))
    sigma = (flow_tri(rho_r) - flow_tri(rho_l)) / (rho_r - rho_l)  # km/h, negative: moves upstream
    predicted = 20.0 + sigma * 0.5
    crossing = x[np.argmax(rho > 0.5 * (rho_l + rho_r))]
    assert sigma < -5.0
    assert abs(crossing - predicted) <= 0.1 + 1e-9  # within one cell


def test_triangular_rarefaction_spreads_at_wave_speeds():
    # Jam released into an empty road: capacity state between x0 - w t and x0 + vf t.
    rho_l = RHO_MAX * 0.95
    x, rho = _riemann(rho_l, 0.0, triangular(VF, OC, 100.0), x0_km=10.0, length_km=80.0)
    rho_c = RHO_MAX * OC / 100.0
    back, front = 10.0 - W * 0.5, 10.0 + VF * 0.5
    # the edges (half-level crossings) travel at -w and +vf; Godunov smears them a little
    back_x = x[np.argmax(rho < 0.5 * (rho_l + rho_c))]
    front_x = x[np.argmax((rho < 0.5 * rho_c) & (x > 10.0))]
    assert abs(back_x - back) < 0.3
    assert abs(front_x - front) < 1.0
    inner = (x > back + 3.0) & (x < front - 5.0)
    assert inner.sum() > 300
    assert np.allclose(rho[inner], rho_c, rtol=0.03)


def test_greenshields_rarefaction_fan_profile():
    # Smooth flux: the fan rho(x, t) = rho_max/2 (1 - (x - x0)/(vf t)) for |x - x0| < vf t.
    x, rho = _riemann(RHO_MAX, 0.0, greenshields(VF), x0_km=40.0, length_km=80.0, hours=0.25)
    xi = (x - 40.0) / (VF * 0.25)
    fan = (xi > -0.8) & (xi < 0.8)
    expected = RHO_MAX / 2.0 * (1.0 - xi[fan])
    assert np.max(np.abs(rho[fan] - expected)) < 0.03 * RHO_MAX


@pytest.mark.parametrize("eps", [0.0, 0.1, 0.2])
def test_bottleneck_discharges_capacity_or_dropped_capacity(eps):
    d = triangular(VF, OC, 100.0)
    net = road([(5.0, 3), (3.0, 2)], d, cell_length_km=0.25)
    cap2 = 2 * d.capacity_vehph_per_lane
    sim = make_sim(net, constant_scenario(2.0, 1.2 * cap2), capacity_drop=eps)
    run_cycles(sim, 90)  # 1 h: the queue forms upstream of the lane drop
    exited0 = sim.counters[0, 1]
    run_cycles(sim, 45)  # 0.5 h
    discharge = (sim.counters[0, 1] - exited0) / 0.5
    assert discharge == pytest.approx((1.0 - eps) * cap2, rel=1e-3)


def test_outflow_equals_inflow_after_transit_time():
    d = triangular(VF, OC, 100.0)
    net = road([(10.0, 3)], d, cell_length_km=0.5)
    demand = 0.7 * 3 * d.capacity_vehph_per_lane
    sim = make_sim(net, constant_scenario(1.0, demand))
    sim.rho[0] = 0.0
    run_cycles(sim, 9)  # 6 min: transit time 10 km / 100 km/h = 6 min
    assert sim.counters[0, 1] < demand * 0.1  # the front has barely arrived
    run_cycles(sim, 18)  # numerical diffusion of the front settles
    exited0 = sim.counters[0, 1]
    run_cycles(sim, 9)
    assert (sim.counters[0, 1] - exited0) / 0.1 == pytest.approx(demand, rel=1e-6)


def test_queue_grows_at_demand_minus_metered_flow_at_minimum_green():
    ramp = OnRamp("R1", "S1", lanes=1, storage_veh=5000.0, saturation_flow_vehph_per_lane=1800.0)
    net = road([(3.0, 3)], triangular(VF, OC, 100.0), cell_length_km=0.5, onramps=[ramp])
    sim = make_sim(net, constant_scenario(1.0, 2000.0, {"R1": 1500.0}), override_fraction=None)
    run_cycles(sim, 45, green_s=15.0)
    metered = 1800.0 * 15.0 / 40.0  # 675 veh/h
    assert sim.out.ramp_flow_vehph[0, 0] == pytest.approx(metered)
    assert sim.queue[0, 0] == pytest.approx((1500.0 - metered) * 0.5, rel=1e-9)


def test_override_forces_full_green_above_threshold():
    ramp = OnRamp("R1", "S1", lanes=1, storage_veh=100.0)
    net = road([(3.0, 3)], triangular(VF, OC, 100.0), cell_length_km=0.5, onramps=[ramp])
    sim = make_sim(net, constant_scenario(1.0, 1000.0, {"R1": 1500.0}), override_fraction=0.5)
    flags = []
    for _ in range(40):
        out = sim.step(np.array([[15.0]]))
        flags.append((out.queue_veh[0, 0], out.green_s[0, 0], bool(out.override[0, 0])))
    assert any(f[2] for f in flags)
    for (q_before, _, _), (_, green, ov) in zip(flags, flags[1:]):
        assert ov == (q_before >= 50.0)
        assert green == (40.0 if ov else 15.0)


def test_dark_signals_ignore_green():
    net = paper_network()
    runs = []
    for green in (15.0, 29.0):
        sim = Simulator(net, load_scenario("nominal"), SimConfig(metering=False), n=1)
        sim.reset([np.random.default_rng(3)])
        run_cycles(sim, 60, green)
        runs.append(sim.rho.copy())
    np.testing.assert_array_equal(runs[0], runs[1])


def test_lane_drop_keeps_vehicles_and_rescales_occupancy():
    net = paper_network()
    nominal = Simulator(net, load_scenario("nominal"), SimConfig(), n=1)
    drop = Simulator(net, load_scenario("lane-drop-all"), SimConfig(), n=1)
    s2 = net.cell_segment == net.segment_index("S2")
    assert np.all(drop.lanes_schedules[0][:, s2] == 2) and np.all(nominal.lanes_schedules[0][:, s2] == 3)
    incident = Simulator(net, load_scenario("lane-drop"), SimConfig(), n=1)
    t0 = incident.scenario.cycle_start_h(40.0)
    two = incident.lanes_schedules[0][:, s2][:, 0] == 2
    assert np.all(two == ((t0 >= 7.5) & (t0 < 8.5)))
    for sim in (nominal, drop):
        sim.reset([None])
        sim.rho[0] = 100.0
        sim.step(np.full((1, 3), 29.0))
    # same density at the first internal step: occupancy scales with 1/lanes
    assert drop.out.cell_occupancy_pct[0, s2][0] > nominal.out.cell_occupancy_pct[0, s2][0]


def test_same_seed_same_episode_bit_for_bit():
    def episode(seed):
        sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(), n=1)
        sim.reset([np.random.default_rng(seed)])
        rows = []
        while not sim.done[0]:
            rows.append(sim.step(np.full((1, 3), 20.0)).occupancy_pct.copy())
        return np.concatenate(rows)

    a, b, c = episode(1), episode(1), episode(2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_batched_and_single_scenarios_agree_bit_for_bit():
    net, scen = paper_network(), load_scenario("nominal")
    batch = Simulator(net, scen, SimConfig(), n=40)  # parallel driver
    batch.reset([np.random.default_rng(s) for s in range(40)])
    single = Simulator(net, scen, SimConfig(), n=1)  # serial driver
    single.reset([np.random.default_rng(17)])
    greens = np.random.default_rng(0).uniform(15, 29, size=(100, 3))
    for g in greens:
        batch.step(np.tile(g, (40, 1)))
        single.step(g[None])
    np.testing.assert_array_equal(batch.rho[17], single.rho[0])
    np.testing.assert_array_equal(batch.queue[17], single.queue[0])


def test_default_scenario_congests_at_the_s4_merge_without_metering():
    net = paper_network()
    sim = Simulator(net, load_scenario("nominal"), SimConfig(metering=False), n=1)
    sim.reset([None])
    s4 = net.segment_index("S4")
    crit = net.segments[s4].diagram.critical_occupancy_pct
    congested_h = []
    while not sim.done[0]:
        t = sim.time_of_day_h()[0]
        out = sim.step(np.full((1, 3), 29.0))
        if out.occupancy_pct[0, s4] > crit:
            congested_h.append(t)
    assert len(congested_h) * 40 / 3600 > 0.5  # more than half an hour of breakdown at the merge
    assert 6.5 < congested_h[0] < 8.5


def test_step_past_horizon_raises():
    sim = make_sim(road([(1.0, 3)], cell_length_km=0.5), constant_scenario(40 / 3600, 1000.0))
    run_cycles(sim, 1)
    with pytest.raises(RuntimeError, match="reset"):
        run_cycles(sim, 1)


@pytest.mark.parametrize("n", [3, 40])  # serial and parallel drivers
def test_a_scenario_past_its_horizon_stops_the_whole_step_before_any_change(n):
    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(), n=n)
    sim.reset([np.random.default_rng(s) for s in range(n)])
    green = np.full((n, 3), 20.0)
    for _ in range(5):
        sim.step(green)
    sim.k[n - 1] = sim.n_cycles  # the last slot has finished its day
    before = {name: a.copy() for name, a in sim.row_arrays().items()}
    with pytest.raises(RuntimeError, match="reset"):
        sim.step(green)
    for name, a in sim.row_arrays().items():
        np.testing.assert_array_equal(a, before[name], err_msg=name)
    active = np.ones(n, dtype=bool)
    active[n - 1] = False
    sim.step(green, active)  # the others go on
    assert sim.k.tolist() == [6] * (n - 1) + [sim.n_cycles]


@pytest.mark.parametrize("model", ["ctm", "metanet"])
def test_a_pickled_or_copied_simulator_continues_bit_for_bit(model):
    import copy
    import pickle

    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(plant=model), n=2)
    sim.reset([np.random.default_rng(s) for s in range(2)])
    for _ in range(60):
        sim.step(np.full((2, 3), 20.0))
    clones = [pickle.loads(pickle.dumps(sim)), copy.deepcopy(sim)]
    for s in (sim, *clones):
        for _ in range(60):
            s.step(np.full((2, 3), 17.0))
    for c in clones:
        np.testing.assert_array_equal(c.rho, sim.rho)
        np.testing.assert_array_equal(c.kpis.tts_mainline_vehh, sim.kpis.tts_mainline_vehh)


def test_episode_kpis_are_the_sums_of_the_cycles():
    sim = Simulator(paper_network(), load_scenario("nominal"), SimConfig(metering=False), n=1)
    sim.reset([np.random.default_rng(4)])
    tts = ttd = 0.0
    while not sim.done[0]:
        out = sim.step(np.full((1, 3), 29.0))
        tts += out.tts_vehh.sum()
        ttd += out.ttd_vehkm[0]
    k = sim.episode_kpis(0)
    assert k["tts_vehh"] == pytest.approx(tts, rel=1e-12)
    assert k["ttd_vehkm"] == pytest.approx(ttd, rel=1e-12)
    assert k["mean_speed_kmh"] == pytest.approx(ttd / k["tts_mainline_vehh"])
    assert k["tts_vehh"] == pytest.approx(k["tts_mainline_vehh"] + k["tts_ramps_vehh"] + k["tts_origin_vehh"])
    assert k["cycles"] == sim.n_cycles == 360
    # mean speed is a real average: between the slowest queue and free flow
    assert 20.0 < k["mean_speed_kmh"] < 115.0


@settings(max_examples=25, deadline=None)
@given(
    segments=st.lists(st.tuples(st.floats(0.5, 3.0), st.integers(1, 4)), min_size=1, max_size=4),
    ramp_segment=st.integers(0, 3),
    origin=st.floats(0.0, 9000.0),
    ramp=st.floats(0.0, 2000.0),
    eps=st.floats(0.0, 0.3),
    seed=st.integers(0, 2**31),
)
def test_conservation_and_bounds_on_random_networks(segments, ramp_segment, origin, ramp, eps, seed):
    seg = min(ramp_segment, len(segments) - 1)
    onramp = OnRamp("R1", f"S{seg + 1}", lanes=1, storage_veh=100.0)
    net = road(segments, triangular(VF, OC, 100.0), cell_length_km=0.5, onramps=[onramp])
    sim = make_sim(net, constant_scenario(0.5, origin, {"R1": ramp}), capacity_drop=eps)
    rng = np.random.default_rng(seed)
    rho_max = net.cell_lanes / 5.5e-3
    while not sim.done[0]:
        sim.step(rng.uniform(15.0, 29.0, size=(1, 1)))
        assert np.all(sim.rho >= -1e-9) and np.all(sim.rho <= rho_max + 1e-9)
        assert sim.queue.min() >= 0.0 and sim.origin_queue.min() >= 0.0
    balance = sim.initial_vehicles + sim.counters[:, 0] - sim.counters[:, 1] - sim.vehicles()
    assert abs(balance[0]) <= 1e-9 * max(sim.counters[0, 0], 1.0)
