"""Diagrams (data pipeline, laws, loaders), network and scenario loading and validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ramp_env.road import diagrams as dg
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import load_network, network_from_dict, paper_network
from ramp_env.road.scenarios import load_scenario, scenario_from_dict
from conftest import load_script

FIX = Path(__file__).parent / "fixtures"


@pytest.mark.parametrize("segment", sorted(dg.SYNTHETIC_GROUND_TRUTH))
def test_pipeline_recovers_synthetic_ground_truth(segment):
    truth, fitted = dg.synthetic_truth(segment), dg.synthetic_diagram(segment)
    assert fitted.capacity_vehph_per_lane == pytest.approx(truth.capacity_vehph_per_lane, rel=0.05)
    assert fitted.critical_occupancy_pct == pytest.approx(truth.critical_occupancy_pct, rel=0.05)
    assert np.all(np.diff(fitted.speed_kmh) <= 1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_pipeline_on_fresh_samples_from_other_seeds(seed):
    for segment in ("S1", "S4", "S7"):
        occ, spd = dg.synthetic_samples(np.random.default_rng(seed), dg.SYNTHETIC_GROUND_TRUTH[segment], 2000)
        fitted, truth = dg.from_samples(occ, spd), dg.synthetic_truth(segment)
        assert fitted.capacity_vehph_per_lane == pytest.approx(truth.capacity_vehph_per_lane, rel=0.05)
        assert fitted.critical_occupancy_pct == pytest.approx(truth.critical_occupancy_pct, rel=0.05)


@pytest.mark.parametrize("segment", sorted(dg.SYNTHETIC_GROUND_TRUTH))
def test_shipped_diagrams_have_field_like_speed_at_capacity(segment):
    """HCM-type curves: speed stays at free flow to the breakpoint, then falls to 80-90 % of the
    free-flow speed at capacity (HCM 7th ed.: 71-91 % across 55-75 mi/h)."""
    d = dg.synthetic_diagram(segment)
    ratio = float(d.speed(d.critical_occupancy_pct)) / d.free_speed_kmh
    assert 0.80 <= ratio <= 0.90
    truth = dg.SYNTHETIC_GROUND_TRUTH[segment]
    assert truth.speed(0.3 * truth.critical_occupancy_pct) == pytest.approx(truth.v_free_kmh)  # flat below BP
    assert 1900.0 <= d.capacity_vehph_per_lane <= 2300.0 and 11.0 <= d.critical_occupancy_pct <= 15.0


def test_hcm_curve_follows_the_hcm_shape():
    c = dg.HcmCurve(110.0, 2100.0, 0.85, 80.0)
    ffs_mph = 110.0 / 1.609344
    assert c.breakpoint_vehph_per_lane == pytest.approx(2100.0 * (1000 + 40 * (75 - ffs_mph)) / (2200 + 10 * (ffs_mph - 50)))
    d = dg.hcm(110.0, 2100.0, 0.85, 80.0)
    assert d.capacity_vehph_per_lane == pytest.approx(2100.0, rel=2e-3)
    assert d.critical_occupancy_pct == pytest.approx(c.critical_occupancy_pct, abs=0.05)
    # halfway between the breakpoint and capacity (in flow) the speed has fallen by a quarter of the drop
    q = 0.5 * (c.breakpoint_vehph_per_lane + 2100.0)
    v = 110.0 - 0.25 * (110.0 - 0.85 * 110.0)
    assert c.speed(100.0 * q * 5.5e-3 / v) == pytest.approx(v, rel=1e-3)
    with pytest.raises(ValueError, match="speed_ratio_at_capacity"):
        dg.HcmCurve(110.0, 2100.0, 1.5, 80.0)


def test_shipped_dataset_is_what_the_generator_makes():
    gen = load_script("generate_synthetic_detectors")
    rng = np.random.default_rng(gen.SEED)
    data = dg.synthetic_dataset()
    for name, params in dg.SYNTHETIC_GROUND_TRUTH.items():
        occ, spd = dg.synthetic_samples(rng, params, gen.SAMPLES_PER_SEGMENT)
        np.testing.assert_allclose(data[name][0], occ, atol=5e-4)
        np.testing.assert_allclose(data[name][1], spd, atol=5e-3)


def test_parametric_laws():
    g = dg.greenshields(110.0)
    assert g.capacity_vehph_per_lane == pytest.approx(110.0 * 181.818 / 4, rel=1e-3)  # ~5000 veh/h/lane
    assert g.critical_occupancy_pct == pytest.approx(50.0)
    m = dg.may(110.0, 12.0, 2.0)
    assert m.critical_occupancy_pct == pytest.approx(12.0, abs=0.05)
    t = dg.triangular(100.0, 10.0, 100.0)
    assert t.capacity_vehph_per_lane == pytest.approx(100.0 * 18.1818, rel=1e-3)
    assert t.max_wave_speed_kmh == pytest.approx(100.0, rel=1e-6)
    for d in (g, m, t):
        assert d.speed_kmh[-1] == 0.0 and d.supply_vehph_per_lane[-1] == 0.0


def test_isotonic_regression_is_monotone_and_exact_on_monotone_data():
    y = np.array([5.0, 6.0, 4.0, 4.0, 7.0, 1.0])
    fit = dg.isotonic_nonincreasing(y, np.ones_like(y))
    assert np.all(np.diff(fit) <= 0) and fit.sum() == pytest.approx(y.sum())
    mono = np.array([9.0, 7.0, 7.0, 2.0])
    np.testing.assert_array_equal(dg.isotonic_nonincreasing(mono, np.ones(4)), mono)


def test_csv_loader_skips_bad_rows_and_names_missing_columns():
    occ, spd = dg.load_csv(FIX / "detectors.csv", "occ", "spd")
    np.testing.assert_array_equal(occ, [1.0, 2.0, 5.0])
    np.testing.assert_array_equal(spd, [110.0, 109.0, 105.0])
    with pytest.raises(ValueError, match="missing column"):
        dg.load_csv(FIX / "detectors.csv")


def test_pems_loader_converts_units_and_filters_station():
    occ, spd = dg.load_pems_station_5min(FIX / "pems_station_5min.txt", station=400001)
    np.testing.assert_allclose(occ, [5.2, 15.0])
    np.testing.assert_allclose(spd, [64.5 * 1.609344, 30.0 * 1.609344])
    assert dg.load_pems_station_5min(FIX / "pems_station_5min.txt")[0].size == 3


def test_paper_network_layout():
    net = paper_network()
    assert [s.length_km for s in net.segments] == [4.7, 0.6, 1.4, 1.7, 3.7, 0.6, 0.9]
    assert [s.lanes for s in net.segments] == [3, 3, 3, 3, 3, 3, 4]
    assert net.ramp_segment_index.tolist() == [0, 3, 6]
    assert net.cell_length_km_array.max() <= 0.6
    assert paper_network(0).n_cells == 7
    np.testing.assert_allclose(np.bincount(net.cell_segment, net.detector_weights), 1.0)
    assert net.segments[0].diagram.critical_occupancy_pct == pytest.approx(
        dg.SYNTHETIC_GROUND_TRUTH["S1"].critical_occupancy_pct, rel=0.05)


def _net_doc(**changes):
    doc = {
        "segments": [
            {"name": "A", "length_km": 1.0, "lanes": 3, "diagram": {"law": "triangular"}},
            {"name": "B", "length_km": 1.0, "lanes": 2, "diagram": {"law": "may", "v_free_kmh": 100.0}},
        ],
        "onramps": [{"name": "R", "segment": "B", "storage_m": 550.0}],
    }
    for path, value in changes.items():
        table, _, key = path.partition(".")
        if key:
            doc[table][0][key] = value
        else:
            doc[table] = value
    return doc


def test_network_from_dict_and_storage_in_metres():
    net = network_from_dict(_net_doc())
    assert net.onramps[0].storage_veh == pytest.approx(100.0)
    assert net.onramps[0].queue_length_m(10.0) == pytest.approx(55.0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"segments.length_km": -1.0}, r"segments\[0\].length_km"),
        ({"segments.lanes": 0}, r"segments\[0\].lanes"),
        ({"onramps.segment": "Z"}, r"onramps\[0\].segment: unknown value 'Z'; valid: \['A', 'B'\]"),
        ({"onramps.storage_m": -5.0}, r"onramps\[0\].storage_m"),
        ({"onramps.saturation_flow_vehph_per_lane": 9000.0}, r"saturation_flow_vehph_per_lane must be in"),
        ({"segments.diagram": {"law": "greenberg"}}, r"unknown segments\[0\].diagram.law 'greenberg'; valid"),
        ({"segments.colour": "red"}, r"segments\[0\]: unknown key\(s\) \['colour'\]"),
        ({"detector": "middle"}, r"detector: unknown value 'middle'"),
    ],
)
def test_invalid_network_names_the_field(change, message):
    with pytest.raises(ValueError, match=message):
        network_from_dict(_net_doc(**change))


def test_network_toml_roundtrip(tmp_path):
    (tmp_path / "d.csv").write_text((FIX / "detectors.csv").read_text())
    (tmp_path / "net.toml").write_text(
        'cell_length_km = 0.5\n[[segments]]\nname = "A"\nlength_km = 2.0\nlanes = 2\n'
        'diagram = { law = "triangular", v_free_kmh = 90.0 }\n'
    )
    net = load_network(tmp_path / "net.toml")
    assert net.n_cells == 4 and net.segments[0].diagram.free_speed_kmh == 90.0
    with pytest.raises(ValueError, match="network file not found"):
        load_network(tmp_path / "missing.toml")


def test_scenarios_load_and_validate(tmp_path):
    with pytest.raises(ValueError, match=r"unknown scenario 'rush'.*\['nominal', 'lane-drop', 'lane-drop-all', 'incident', 'rain', 'snow', 'calendar', 'roadworks', 'hegyi2005', 'corridor'\]"):
        load_scenario("rush")
    with pytest.raises(ValueError, match="scenario file not found: .*missing.toml"):
        load_scenario(tmp_path / "missing.toml")
    (tmp_path / "dem.csv").write_text("time_h,origin,R1,R2,R3\n6,1000,100,100,100\n8,3000,300,300,300\n")
    (tmp_path / "s.toml").write_text('name = "x"\nstart_h = 6.0\nend_h = 8.0\n[demand]\ncsv = "dem.csv"\n')
    scen = load_scenario(tmp_path / "s.toml")
    net = paper_network()
    scen.check(net)
    day = scen.demand_days(net, 40.0, [None])[0]
    assert day.shape == (180, 4) and day[0, 0] == pytest.approx(1000.0 + 2000.0 * 20 / 7200, rel=1e-9)
    bad = scenario_from_dict({"name": "y", "start_h": 6.0, "end_h": 7.0, "demand": {"times_h": [6.0], "origin": [1.0]}})
    with pytest.raises(ValueError, match=r"no demand profile for on-ramp\(s\) \['R1', 'R2', 'R3'\]"):
        bad.check(net)
    with pytest.raises(ValueError, match="scale_sd"):
        scenario_from_dict({"name": "z", "start_h": 6, "end_h": 7, "demand": {"times_h": [6], "origin": [1]}, "variation": {"scale_sd": 2.0}})


def test_an_initial_state_is_validated_and_starts_the_episode():
    base = {"name": "s", "start_h": 6, "end_h": 7, "demand": {"times_h": [6], "origin": [1000], "R1": [0], "R2": [0], "R3": [0]}}
    net = paper_network()
    for state, message in (({"density_vehpkmpl": [-1.0] * net.n_cells}, r"initial_state.density_vehpkmpl must be .* \[0, 181.8\]"),
                           ({"density_vehpkmpl": [20.0] * 3, "speed_kmh": [90.0] * 2}, "initial_state.speed_kmh must hold 3 speeds"),
                           ({"speed_kmh": [90.0]}, "initial_state.density_vehpkmpl is required"),
                           ({"density_vehpkmpl": [1.0], "flow": [1.0]}, r"initial_state: unknown key")):
        with pytest.raises(ValueError, match=message):
            scenario_from_dict({**base, "initial_state": state})
    short = scenario_from_dict({**base, "initial_state": {"density_vehpkmpl": [20.0] * 3}})
    with pytest.raises(ValueError, match=f"initial_state.density_vehpkmpl has 3 values; the network has {net.n_cells} cells"):
        short.check(net)
    rho = np.linspace(10.0, 40.0, net.n_cells)
    scen = scenario_from_dict({**base, "initial_state": {"density_vehpkmpl": list(rho)}})
    for model in ("ctm", "metanet"):
        sim = Simulator(net, scen, SimConfig(plant=model), n=2)
        sim.reset([None, None])
        np.testing.assert_allclose(sim.rho, np.broadcast_to(rho * net.cell_lanes, (2, net.n_cells)), rtol=1e-12)
        assert np.all(sim.initial_vehicles == sim.vehicles())


def test_demand_variation_is_seeded():
    net, scen = paper_network(), load_scenario("nominal")
    a = scen.demand_days(net, 40.0, [np.random.default_rng(5)])
    b = scen.demand_days(net, 40.0, [np.random.default_rng(5)])
    c = scen.demand_days(net, 40.0, [np.random.default_rng(6)])
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    both = scen.demand_days(net, 40.0, [np.random.default_rng(5), np.random.default_rng(6)])
    np.testing.assert_array_equal(both[0], a[0])
    np.testing.assert_array_equal(both[1], c[0])


def test_nominal_scenario_meets_the_sizing_rule_stated_in_its_file():
    from ramp_env.road.sizing import critical_merge, merge_sizing

    net, scen = paper_network(), load_scenario("nominal")
    m = critical_merge(net, scen)
    assert m.segment == "S4" and m.ramp == "R2"
    assert 1.05 <= m.peak15_ratio <= 1.10  # rule 1
    assert 50.0 <= m.minutes_above_095 <= 75.0
    assert m.ratio_with_upstream_ramps_at_min_green <= 0.90 + 1e-3 and m.ratio_with_own_ramp_at_min_green < 0.97  # rule 2
    assert m.excess_above_095_veh <= m.usable_storage_upstream_veh  # rule 3
    ramps = {r.name: r for r in net.onramps}
    peak = {k: max(scen.demand.flows_vehph[k]) for k in ramps}
    assert peak["R1"] - ramps["R1"].saturation_flow_vehph * 15.0 / 40.0 >= 300.0  # rule 4
    assert all(peak[k] < ramps[k].saturation_flow_vehph * 29.0 / 40.0 for k in ramps)  # rule 5
    assert merge_sizing(net, scen, "S1").peak15_ratio < 0.8 and merge_sizing(net, scen, "S7").peak15_ratio < 0.9
    # the incident: S2 at 2 lanes is overloaded even with R1 at minimum green (no room to meter it away)
    assert merge_sizing(net, load_scenario("lane-drop"), "S2").ratio_with_upstream_ramps_at_min_green > 1.0
