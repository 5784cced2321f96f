"""Variable speed limits: the network's gantries, the CTM plant's speed-limited cell, the env option
``vsl`` (spaces, observation, info, faces), the MTFC controller and the planners over both actuators.
(METANET against sym-metanet with speed limits: ``tests/test_metanet.py``.)"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.tuned import INFORMED_TUNED
from ramp_env.road.diagrams import triangular
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.road.network import Gantry, Network, Segment, SpeedLimits, network_from_dict, paper_network
from ramp_env.units import VEHICLE_LENGTH_KM
from conftest import constant_scenario

V_FREE, CRIT, JAM = 100.0, 10.0, 100.0  # km/h, occupancy % (a triangular diagram)


def two_cells(limit: bool) -> Simulator:
    """Two 2-lane cells of 2 km, one 40 s internal step a cycle, a gantry over the first; no demand."""
    d = triangular(V_FREE, CRIT, JAM)
    vsl = SpeedLimits((Gantry("G", "A"),), 20.0, 120.0, alpha=0.0) if limit else None
    net = Network((Segment("A", 2.0, 2, d), Segment("B", 2.0, 2, d)), cell_length_km=0.0, detector="mean", vsl=vsl)
    sim = Simulator(net, constant_scenario(1.0, 0.0), SimConfig(dt_s=40.0, override_fraction=None), n=1)
    sim.reset([None])
    return sim


def sending_flow(sim: Simulator, occupancy_pct: float, limit_kmh: float | None) -> float:
    """The flow (veh/h) out of cell 0 at ``occupancy_pct`` into an empty cell 1 over one internal step."""
    rho = occupancy_pct / 100.0 / VEHICLE_LENGTH_KM * 2  # veh/km over both lanes
    sim.rho[0] = [rho, 0.0]
    sim.step(np.zeros((1, 0)), speed_limit_kmh=None if limit_kmh is None else np.array([[limit_kmh]]))
    return (rho - sim.rho[0, 0]) * 2.0 / (40.0 / 3600.0)


@pytest.mark.parametrize("occ", [3.0, 6.0, 9.0])
def test_a_speed_limit_below_free_flow_speed_lowers_the_sending_flow_in_free_flow(occ):
    """In free flow the cell sends rho v_free without a limit, rho v under a limit v < v_free
    (D_v = min(D, v rho, C_v): the free-flow branch capped by the line v rho)."""
    rho = occ / 100.0 / VEHICLE_LENGTH_KM * 2
    free = sending_flow(two_cells(False), occ, None)
    assert free == pytest.approx(rho * V_FREE, rel=1e-9)
    for v in (90.0, 70.0):
        limited = sending_flow(two_cells(True), occ, v)
        w = V_FREE * CRIT / (JAM - CRIT)  # backward wave (km/h, in occupancy units)
        occ_star = w * JAM / (v + w)
        cap_v = 2 * v * occ_star / 100.0 / VEHICLE_LENGTH_KM
        assert limited == pytest.approx(min(rho * v, cap_v), rel=1e-9)
        assert limited < free


def test_a_low_limit_lowers_the_capacity_to_where_its_line_meets_the_congested_branch():
    """A limit below the speed at capacity: C_v = v rho*, rho* where v rho meets w (rho_jam - rho)
    (triangular diagram: closed form); the cell's sending flow at and above capacity is C_v."""
    w = V_FREE * CRIT / (JAM - CRIT)
    v = 5.0  # km/h: its line v rho meets the congested branch at 69 % occupancy
    occ_star = w * JAM / (v + w)
    cap_v = 2 * v * occ_star / 100.0 / VEHICLE_LENGTH_KM
    cap = 2 * V_FREE * CRIT / 100.0 / VEHICLE_LENGTH_KM
    assert sending_flow(two_cells(False), 60.0, None) == pytest.approx(cap, rel=1e-9)
    assert occ_star < 80.0
    assert sending_flow(two_cells(True), 80.0, v) == pytest.approx(cap_v, rel=1e-9)
    assert sending_flow(two_cells(True), 60.0, v) == pytest.approx(2 * v * 0.6 / VEHICLE_LENGTH_KM, rel=1e-9)
    assert cap_v < cap


def test_a_limit_above_the_free_flow_speed_changes_nothing_and_no_limit_is_the_old_cell():
    for occ in (4.0, 10.0, 40.0):
        assert sending_flow(two_cells(True), occ, 120.0) == sending_flow(two_cells(False), occ, None)
        assert sending_flow(two_cells(True), occ, None) == sending_flow(two_cells(False), occ, None)


def test_compliance_scales_the_limit_drivers_keep():
    """alpha = 0.1: drivers keep 1.1 x the shown limit (Hegyi et al. 2005)."""
    d = triangular(V_FREE, CRIT, JAM)
    net = Network((Segment("A", 2.0, 2, d), Segment("B", 2.0, 2, d)), cell_length_km=0.0, detector="mean",
                  vsl=SpeedLimits((Gantry("G", "A"),), 20.0, 120.0, alpha=0.1))
    sim = Simulator(net, constant_scenario(1.0, 0.0), SimConfig(dt_s=40.0, override_fraction=None), n=1)
    sim.reset([None])
    rho = 5.0 / 100.0 / VEHICLE_LENGTH_KM * 2
    assert sending_flow(sim, 5.0, 60.0) == pytest.approx(rho * 66.0, rel=1e-9)


def test_the_gantries_cover_the_cells_their_stretch_names():
    net = paper_network()
    s1 = np.flatnonzero(net.cell_segment == 0)
    mid = np.cumsum(net.cell_length_km_array[s1]) - net.cell_length_km_array[s1] / 2
    np.testing.assert_array_equal(net.gantry_cells[0], s1[mid >= 3.2])
    np.testing.assert_array_equal(net.gantry_cells[1], np.flatnonzero(net.cell_segment == 2))
    assert net.with_cells(0.25).vsl == net.vsl


VSL_OK = {"limits_kmh": [60, 120], "step_kmh": 10, "alpha": 0.1, "max_change_kmh": 20,
          "gantries": [{"name": "G1", "segment": "S1"}]}


@pytest.mark.parametrize("change, match", [
    ({"limits_kmh": [120, 60]}, r"vsl.limits_kmh\[1\]"),
    ({"limits_kmh": [60]}, "vsl.limits_kmh must be"),
    ({"step_kmh": 7}, "vsl.step_kmh must divide"),
    ({"step_kmh": -1}, "vsl.step_kmh"),
    ({"alpha": 0.9}, "vsl.alpha"),
    ({"max_change_kmh": float("nan")}, "vsl.max_change_kmh"),
    ({"gantries": []}, "at least one gantry"),
    ({"gantries": [{"name": "G1", "segment": "S9"}]}, r"vsl.gantries\[0\].segment: unknown value 'S9'"),
    ({"gantries": [{"name": "G1", "segment": "S1", "end_km": 9.0}]}, r"vsl.gantries\[0\].end_km"),
    ({"gantries": [{"name": "G1", "segment": "S1", "lanes": 2}]}, r"vsl.gantries\[0\]: unknown key"),
    ({"gantries": [{"name": "G1", "segment": "S1"}, {"name": "G1", "segment": "S2"}]}, "duplicate names"),
    ({"speed": 3}, "vsl: unknown key"),
])
def test_the_vsl_table_is_validated_field_by_field(change, match):
    data = {"segments": [{"name": "S1", "length_km": 2.0, "lanes": 2}, {"name": "S2", "length_km": 1.0, "lanes": 2}],
            "vsl": {**VSL_OK, **change}}
    with pytest.raises(ValueError, match=match):
        network_from_dict(data).gantry_cells


def test_two_gantries_on_one_cell_and_a_gantry_over_no_cell_are_rejected():
    segs = [{"name": "S1", "length_km": 2.0, "lanes": 2}]
    overlap = {**VSL_OK, "gantries": [{"name": "A", "segment": "S1"}, {"name": "B", "segment": "S1", "start_km": 1.0}]}
    with pytest.raises(ValueError, match="same cell"):
        network_from_dict({"segments": segs, "vsl": overlap}).gantry_cells
    empty = {**VSL_OK, "gantries": [{"name": "A", "segment": "S1", "start_km": 0.3, "end_km": 0.4}]}
    with pytest.raises(ValueError, match="no cell centre"):
        network_from_dict({"segments": segs, "cell_length_km": 1.0, "vsl": empty}).gantry_cells


def test_admissible_limits_lie_on_the_range_and_steps_and_move_at_most_max_change():
    lim = network_from_dict({"segments": [{"name": "S1", "length_km": 2.0, "lanes": 2}], "vsl": VSL_OK}).vsl
    np.testing.assert_array_equal(lim.admissible(np.array([10.0, 87.0, 200.0]), np.array([60.0, 120.0, 100.0])),
                                  [60.0, 100.0, 120.0])
    np.testing.assert_array_equal(lim.admissible(np.array([60.0]), np.array([120.0])), [100.0])
    np.testing.assert_array_equal(lim.levels_kmh, [60, 70, 80, 90, 100, 110, 120])


# ---------------------------------------------------------------------------------------- the env option


@pytest.mark.parametrize("plant", ["ctm", "metanet"])
def test_vsl_env_passes_the_checkers_and_three_faces_agree(plant):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from ramp_env.envs.env import RampMeteringEnv
    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    opts = {"plant": plant, "vsl": True}
    check_env(gym.make("ramp_env/RampMetering-v2", **opts).unwrapped)
    sb3_check_env(gym.make("ramp_env/RampMetering-v2", **opts))
    single = RampMeteringEnv(**opts)
    single.reset(seed=3)
    venv = RampMeteringVectorEnv(2, **opts)
    venv.reset(seed=[3, 4])
    sb3 = RampMeteringVecEnv(2, **opts)
    sb3.seed([3, 4])
    sb3.reset()
    acts = np.random.default_rng(1).uniform(-1, 1, (120, 5)).astype(np.float32)
    for a in acts:
        o1, r1, _, _, info = single.step(a)
        o2, r2, _, _, infos = venv.step(np.stack([a, a]))
        sb3.step_async(np.stack([a, a]))
        obs_b, r3, _, _ = sb3.step_wait()
        np.testing.assert_array_equal(o1, o2[0])
        np.testing.assert_array_equal(o2, obs_b)
        assert r1 == r2[0] and np.float32(r1) == r3[0]
        np.testing.assert_array_equal(info["speed_limit_kmh"], infos["speed_limit_kmh"][0])


def test_vsl_extends_action_observation_and_info_and_the_limits_act():
    from ramp_env.envs.env import RampMeteringEnv

    env = RampMeteringEnv(vsl=True)
    assert env.action_space.shape == (5,) and env.observation_space.shape == (16,)
    assert env.task.observation_layout()[-2:] == ["speed limit/highest G1", "speed limit/highest G2"]
    obs, info = env.reset(seed=0)
    np.testing.assert_array_equal(info["speed_limit_kmh"], [120.0, 120.0])
    assert obs[-1] == 1.0
    obs, *_, info = env.step(np.array([0, 0, 0, -1.0, 0.05], np.float32))  # 60 km/h, 91.5 -> 90 km/h (10 km/h steps)
    np.testing.assert_array_equal(info["speed_limit_kmh"], [60.0, 90.0])
    np.testing.assert_allclose(obs[-2:], [0.5, 0.75])
    # the limit is in force: G2's cells run no faster than drivers' 1.1 x 90 km/h
    cells = env.task.network.gantry_cells[1]
    np.testing.assert_allclose(env.task.sim.speed_limit[0, cells], 99.0)
    # the same day with no limit shown is the run without vsl (the limits only bind below free-flow speed)
    plain, on = RampMeteringEnv(), RampMeteringEnv(vsl=True)
    plain.reset(seed=5)
    on.reset(seed=5)
    for _ in range(50):
        o1, r1, *_ = plain.step(np.zeros(3, np.float32))
        o2, r2, *_ = on.step(np.array([0, 0, 0, 1, 1], np.float32))
        np.testing.assert_array_equal(o1, o2[:-2])
        assert r1 == r2


def test_vsl_discrete_form_and_bad_actions_change_nothing():
    from ramp_env.envs.env import RampMeteringEnv

    env = RampMeteringEnv(vsl=True, action="discrete")
    np.testing.assert_array_equal(env.action_space.nvec, [15, 15, 15, 7, 7])
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0, 0, 0, 2, 6]))
    np.testing.assert_array_equal(info["speed_limit_kmh"], [80.0, 120.0])
    before = env.task.sim.snapshot(0)
    for bad in (np.array([0, 0, 0, 7, 0]), np.array([0, 0, 0, 1.5, 0]), np.array([0, 0, 0, 1])):
        with pytest.raises(ValueError):
            env.step(bad)
    after = env.task.sim.snapshot(0)
    assert all(np.array_equal(before[k], after[k]) for k in before)
    np.testing.assert_array_equal(env.task.limits_kmh[0], [80.0, 120.0])


def test_vsl_needs_gantries_and_the_pettingzoo_face_refuses_it(tmp_path):
    from ramp_env.envs.env import RampMeteringEnv
    from ramp_env.envs.parallel_env import RampMeteringParallelEnv

    from importlib import resources

    text = resources.files("ramp_env.data").joinpath("paper_network.toml").read_text()
    bare = tmp_path / "bare.toml"
    bare.write_text(text[:text.index("[vsl]")])
    with pytest.raises(ValueError, match=r"\[vsl\] table"):
        RampMeteringEnv(vsl=True, network=str(bare))
    with pytest.raises(ValueError, match="PettingZoo"):
        RampMeteringParallelEnv(vsl=True)
    with pytest.raises(ValueError, match="vsl must be True or False"):
        RampMeteringEnv(vsl=1)


def test_max_change_holds_between_cycles():
    from ramp_env.envs.env import RampMeteringEnv
    from dataclasses import replace

    net = paper_network()
    net = Network(net.segments, net.onramps, net.offramps, net.cell_length_km, net.detector, net.detector_span_km,
                  replace(net.vsl, max_change_kmh=20.0))
    env = RampMeteringEnv(vsl=True, network=net, action="seconds")
    env.reset(seed=0)
    shown = []
    for _ in range(4):
        *_, info = env.step(np.array([20, 20, 20, 60, 60], np.float32))
        shown.append(info["speed_limit_kmh"][0])
    assert shown == [100.0, 80.0, 60.0, 60.0]


# ---------------------------------------------------------------------------------------- the policies


def test_mtfc_lowers_the_limit_while_its_bottleneck_is_above_the_setpoint_and_releases_it_below():
    from baselines import ControllerContext, make_controller
    from ramp_env.envs.env import RampMeteringEnv

    env = RampMeteringEnv(vsl=True, observation="rich")
    ctx = ControllerContext.from_env(env)
    np.testing.assert_array_equal(ctx.gantry_bottleneck, [1, 3])  # S2 (the lane drop), S4 (the R2 merge)
    ctrl = make_controller("alinea+mtfc", ctx)
    ctrl.reset(1)
    crit = ctx.gantry_critical_pct
    first = ctrl.limits_kmh(crit[None] + 5.0)
    np.testing.assert_allclose(first, 120.0 * (1.0 - 0.02 * 5.0))
    for _ in range(100):
        low = ctrl.limits_kmh(crit[None] + 5.0)
    np.testing.assert_allclose(low, 60.0)  # b_min = lowest / highest limit
    for _ in range(100):
        high = ctrl.limits_kmh(crit[None] - 5.0)
    np.testing.assert_allclose(high, 120.0)
    obs, info = env.reset(seed=0)
    action = ctrl.act(info)
    assert action.shape == env.action_space.shape and env.action_space.contains(action)
    with pytest.raises(ValueError, match="vsl=True"):
        make_controller("hero+mtfc", ControllerContext.from_env(RampMeteringEnv()))


def test_mpc_plans_both_actuators_within_the_env_rules():
    from baselines.mpc import ModelPredictiveControl, MpcParams
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    venv = RampMeteringVectorEnv(2, scenario="hegyi2005", plant="metanet", vsl=True)
    venv.reset(seed=[0, 1])
    mpc = ModelPredictiveControl(venv.task, MpcParams(popsize=4, generations=2, horizon_blocks=2), day_keys=[0, 1])
    shown = []
    for _ in range(24):
        greens = mpc.greens()
        limits = mpc.speed_limits()
        assert limits.shape == (2, 2) and ((20.0 <= limits) & (limits <= 102.0)).all()
        *_, info = venv.step_greens(greens, limits)
        np.testing.assert_allclose(info["speed_limit_kmh"], limits)  # continuous, no bound on the change
        shown.append(info["speed_limit_kmh"])
    assert np.ptp(np.array(shown)) > 0.0  # the planner used the limits


def test_the_oracle_with_limits_is_never_worse_than_its_warm_starts_and_replays_exactly():
    from baselines.oracle import OracleParams, plan_days
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    venv = RampMeteringVectorEnv(1, scenario="hegyi2005", plant="metanet", vsl=True)
    venv.reset(seed=[0])
    task = venv.task
    n = task.horizon
    warm = {"dark": np.full((1, n, 1), 40.0), "fixed": np.full((1, n, 1), 20.0)}
    lims = {"dark": np.full((1, n, 2), 102.0), "fixed": np.full((1, n, 2), 70.0)}
    res = plan_days([task.snapshot(0)], task.network, task.scenario, task.plant_config, warm,
                    OracleParams(block_s=1800.0, popsize=6, generations=3, runs=1, storage_penalty=0.0), warm_limits=lims)
    assert res.limits_kmh.shape == (1, n, 2)
    assert res.objective[0] <= min(v[0] for v in res.warm_objective.values())
    while True:
        k = task.cycle_index[0]
        *_, terminated, _, info = venv.step_greens(res.greens_s[:, k], res.limits_kmh[:, k])
        if terminated[0]:
            break
    assert info["kpis"]["tts_vehh"][0] == pytest.approx(res.objective[0], rel=1e-12)


@pytest.mark.slow
def test_the_oracle_with_vsl_warm_starts_from_mtfc_and_from_the_metering_only_optimum(monkeypatch):
    import baselines.oracle as oracle
    from agents.actors import CLASSICAL
    from agents.registry import resolve_policy
    from agents.rollout import RunSpec, run_policy
    from baselines.oracle import OracleResult

    calls: list[tuple[set, bool]] = []

    class Planned(Exception):
        pass

    def fake_plan(snapshots, network, scenario, config, warm, params, day_keys=None, **kw):
        calls.append((set(warm), "warm_limits" in kw))
        if "warm_limits" not in kw:
            g = next(iter(warm.values()))
            return OracleResult(g, np.zeros(len(g)), ["x"] * len(g), {}, np.zeros((len(g), 0)), 0.0)
        assert set(kw["warm_limits"]) == set(warm)
        raise Planned

    monkeypatch.setattr(oracle, "plan_days", fake_plan)
    with pytest.raises(Planned):
        run_policy(resolve_policy("oracle", "nominal"), RunSpec.of_scenario("nominal", vsl=True), [100])
    (first, lim1), (second, lim2) = calls
    assert not lim1 and lim2 and first == (set(CLASSICAL) - set(INFORMED_TUNED)) | {"alinea+mtfc", "hero+mtfc"}
    assert second == first | {"oracle (metering)"}


@pytest.mark.slow
def test_the_hegyi_table_of_the_docs_recomputes(tmp_path):
    """docs/hegyi_vsl.json (docs/vsl.md's table, generated at the build): the rows without a search
    recompute within 1e-9 on any machine; mpc's rows bit for bit on the machine that made the file
    (elsewhere its CMA-ES may take another path: docs/vsl.md; metering within 1 %)."""
    from conftest import load_script
    from ramp_env.road.provenance import machine

    shipped = json.loads((Path(__file__).resolve().parents[1] / "docs" / "hegyi_vsl.json").read_text())
    stored = {r["run"]: r["tts_vehh"] for r in shipped["runs"]}
    runs = ["no-control", "alinea", "alinea+mtfc", "mpc metering", "mpc metering+vsl"]
    assert load_script("hegyi_vsl_benchmark").main(["--out", str(tmp_path / "h.json"), *runs]) == 0
    now = {r["run"]: r["tts_vehh"] for r in json.loads((tmp_path / "h.json").read_text())["runs"]}
    for run in runs[:3]:
        assert now[run] == pytest.approx(stored[run], rel=1e-9), run
    if shipped["machine"] == machine():
        assert [now[r] for r in runs[3:]] == [stored[r] for r in runs[3:]]
    else:
        assert now["mpc metering"] == pytest.approx(stored["mpc metering"], rel=1e-2)
    assert now["mpc metering+vsl"] < now["mpc metering"]  # the speed limits' gain, on every machine


def test_the_symmetanet_script_parses_its_bounds():
    """scripts/symmetanet_coordinated_mpc.py: the defaults are the example's problem (r in [0, 1], queue <=
    100 veh; the shipped rows), ramp-env's is asked for explicitly, and bad bounds are refused."""
    from conftest import load_script

    script = load_script("symmetanet_coordinated_mpc")
    default = script.parse_args([])
    assert (default.settings, default.vsl, default.rate_bounds, default.queue_max) == ("ramp-env", False, (0.0, 1.0), 100.0)
    ours = script.parse_args(["--vsl", "--rate-bounds", "0.375,0.725", "--queue-max", "80"])
    assert (ours.vsl, ours.rate_bounds, ours.queue_max) == (True, (0.375, 0.725), 80.0)
    for bad in (["--rate-bounds", "0.7,0.3"], ["--rate-bounds", "-0.1,1"], ["--rate-bounds", "0.375"],
                ["--rate-bounds", "a,b"], ["--queue-max", "0"], ["--queue-max", "nan"]):
        with pytest.raises(SystemExit):
            script.parse_args(bad)


@pytest.mark.slow
def test_the_hegyi_study_rows_run_by_name_only(tmp_path):
    """scripts/hegyi_vsl_benchmark.py: issue 34's study rows run when named and never by default (the
    shipped docs/hegyi_vsl.json's command is unchanged); the mpc replanning every 80 s is that planner."""
    from conftest import load_script

    script = load_script("hegyi_vsl_benchmark")
    assert not set(script.STUDY_RUNS) & set(script.RUNS)
    assert script.PLANNER_PARAMS["mpc-80s"].replan_cycles == 2
    assert script.main(["--out", str(tmp_path / "h.json"), "mpc-80s metering"]) == 0
    (row,) = json.loads((tmp_path / "h.json").read_text())["runs"]
    assert row["run"] == "mpc-80s metering" and 1400.0 < row["tts_vehh"] < 1490.71  # below no control's
