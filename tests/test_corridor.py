"""The ``corridor`` task: its generated files follow their rule, and the whole stack runs on it
(env checker, vector env, PettingZoo agents, every controller, HERO's clusters, mpc, oracle, both
plants, vehicle conservation). Short runs: a few cycles or one day, validation seeds only."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import load_script
from gymnasium.utils.env_checker import check_env

import ramp_env  # noqa: F401  (registers the ids)
from agents.actors import CLASSICAL
from baselines.tuned import INFORMED_TUNED
from baselines import ControllerContext, Hero, make_controller
from baselines.mpc import ModelPredictiveControl, MpcParams
from baselines.oracle import OracleParams, plan_days
from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.road.scenarios import load_scenario
from ramp_env.road.sizing import merge_sizing
from ramp_env.suite import get_task
from ramp_env.task.config import EnvConfig
from ramp_env.task.draws import sub_env_seeds
from ramp_env.envs.vector_env import RampMeteringVectorEnv

TASK = get_task("corridor")


@pytest.fixture(scope="module")
def corridor():
    return EnvConfig(scenario="corridor").network_and_scenario()


def test_the_shipped_files_are_what_the_rule_gives(tmp_path, monkeypatch):
    make = load_script("make_corridor")
    monkeypatch.setattr(make, "DATA", tmp_path)
    monkeypatch.setattr("sys.argv", ["make_corridor.py", "--write"])
    make.main()
    for name in ("corridor_network.toml", "corridor_scenario.toml"):
        shipped = (Path(__file__).resolve().parents[1] / "ramp_env" / "data" / name).read_text()
        assert (tmp_path / name).read_text() == shipped, f"{name}: rerun scripts/make_corridor.py"


def test_geometry_and_sizing_follow_the_stated_rule(corridor):
    net, scen = corridor
    assert 25.0 <= sum(s.length_km for s in net.segments) <= 35.0
    assert 8 <= len(net.onramps) <= 12 and len(net.offramps) >= 5
    assert all(0.0 < r.split < 0.5 for r in net.offramps)
    make = load_script("make_corridor")
    for k in range(1, len(net.onramps) + 1):
        m = merge_sizing(net, scen, f"M{k}")
        if k in make.CRITICAL:
            assert 1.05 <= m.peak15_ratio <= 1.10
            storage = 0.8 * sum(net.onramps[j - 1].storage_veh for j in make.cluster(k))
            assert 0.0 < m.excess_above_095_veh <= storage
            assert m.minutes_above_095 >= 45.0
        else:
            assert m.peak15_ratio < 0.95
    sat = net.onramps[0].saturation_flow_vehph
    for r in net.onramps:  # every ramp has authority, and maximum green passes its peak
        assert 15.0 / 40.0 * sat < max(scen.demand.flows_vehph[r.name]) < 29.0 / 40.0 * sat


def test_the_suite_id_passes_the_env_checker_and_names_its_ten_ramps():
    env = gym.make(TASK.env_id)
    assert env.unwrapped.task.network.ramp_names == tuple(f"R{k}" for k in range(1, 11))
    assert env.action_space.shape == (10,)
    check_env(env.unwrapped, skip_render_check=True)


def test_vector_env_gives_the_single_env_trajectories():
    venv = RampMeteringVectorEnv(3, TASK.env_options())
    obs_v, _ = venv.reset(seed=100)
    envs = [RampMeteringEnv(**TASK.env_options()) for _ in range(3)]
    obs = [e.reset(seed=s)[0] for e, s in zip(envs, sub_env_seeds(100, 3))]
    np.testing.assert_array_equal(obs_v, np.stack(obs))
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.uniform(-1, 1, (3, 10)).astype(np.float32)
        obs_v, rew_v, *_ = venv.step(a)
        for i, e in enumerate(envs):
            o, r, *_ = e.step(a[i])
            np.testing.assert_array_equal(obs_v[i], o)
            assert rew_v[i] == r


def test_pettingzoo_face_one_agent_per_ramp():
    pytest.importorskip("pettingzoo")
    from pettingzoo.test import parallel_api_test

    from ramp_env.envs.parallel_env import RampMeteringParallelEnv

    parallel_api_test(RampMeteringParallelEnv(**TASK.env_options()), num_cycles=20)
    par = RampMeteringParallelEnv(**TASK.env_options())
    single = RampMeteringEnv(**TASK.env_options())
    obs, _ = par.reset(seed=101)
    single.reset(seed=101)
    assert par.agents == [f"R{k}" for k in range(1, 11)]
    assert len({par.observation_space(a).shape for a in par.agents}) == 1  # one size for every agent
    rng = np.random.default_rng(1)
    for _ in range(5):
        a = rng.uniform(-1, 1, 10).astype(np.float32)
        _, rewards, *_ = par.step({f"R{k + 1}": a[k:k + 1] for k in range(10)})
        _, r, *_ = single.step(a)
        assert all(v == r for v in rewards.values())  # shared reward: the joint action's trajectory
    np.testing.assert_array_equal(par.task.sim.rho, single.unwrapped.task.sim.rho)


@pytest.mark.parametrize("name", [p for p in CLASSICAL if p not in INFORMED_TUNED])  # the tuned ones with the corridor's own parameters
def test_every_classical_controller_runs_in_bounds(name):
    venv = RampMeteringVectorEnv(2, {**TASK.env_options(), "observation": "rich", "action": "seconds"})
    ctrl = make_controller(name, ControllerContext.from_env(venv))
    ctrl.reset(2)
    _, info = venv.reset(seed=[102, 103])
    for _ in range(30):
        g = ctrl.act(info)
        assert g.shape == (2, 10) and np.all((g >= 15.0) & (g <= 29.0))
        _, _, _, _, info = venv.step(g)


def test_hero_forms_clusters_at_the_three_bottlenecks_over_a_day():
    """On the corridor's validation days the ramps of the critical merges (R3, R6, R9) become
    masters, and ramps upstream of them store vehicles for them as slaves."""
    venv = RampMeteringVectorEnv(2, {**TASK.env_options(), "observation": "rich"})
    ctrl = make_controller("hero", ControllerContext.from_env(venv))
    assert isinstance(ctrl, Hero)
    ctrl.reset(2)
    _, info = venv.reset(seed=[104, 105])
    masters, slaves = np.zeros(10, dtype=bool), np.zeros(10, dtype=bool)
    while True:
        _, _, term, trunc, info = venv.step(ctrl.act(info))
        masters |= ctrl.master.any(axis=0)
        slaves |= (ctrl.min_queue_veh > 0).any(axis=0)
        if np.all(term | trunc):
            break
    assert masters[[2, 5, 8]].sum() >= 2  # most of the sized bottlenecks call for help
    assert not masters[0]  # R1 has no ramp upstream
    assert slaves[[0, 1, 3, 4, 6, 7]].sum() >= 2  # their cluster ramps store for them


def test_mpc_and_oracle_run_and_the_oracle_is_not_worse_than_its_warm_starts(corridor):
    net, scen = corridor
    venv = RampMeteringVectorEnv(1, TASK.env_options())
    venv.reset(seed=106)
    mpc = ModelPredictiveControl(venv.task, MpcParams(popsize=4, generations=1, horizon_blocks=2))
    for _ in range(10):
        g = mpc.greens()
        assert g.shape == (1, 10) and np.all((g >= 15.0) & (g <= 29.0))
        venv.step_greens(g)
    sim = Simulator(net, scen, SimConfig(), n=1)
    sim.reset([np.random.default_rng(106)])
    warm = {f"green-{g:g}": np.full((1, sim.n_cycles, 10), g) for g in (40.0, 22.0)}
    res = plan_days([sim.snapshot(0)], net, scen, sim.config, warm, OracleParams(popsize=4, generations=2, runs=1))
    assert res.greens_s.shape == (1, sim.n_cycles, 10)
    assert res.objective[0] <= min(v[0] for v in res.warm_objective.values())


@pytest.mark.parametrize("plant", ["ctm", "metanet"])
def test_both_plants_load_it_and_conserve_vehicles(corridor, plant):
    net, scen = corridor
    cfg = EnvConfig(scenario="corridor", plant=plant).sim_config()
    sim = Simulator(net, scen, cfg, n=2)
    sim.reset([np.random.default_rng(s) for s in (107, 108)])
    rng = np.random.default_rng(2)
    while not sim.done[0]:
        sim.step(rng.uniform(15.0, 29.0, size=(2, 10)))
        assert np.all(sim.queue >= 0.0)
    balance = sim.initial_vehicles + sim.counters[:, 0] - sim.counters[:, 1] - sim.vehicles()
    assert np.all(np.abs(balance) <= 1e-9 * sim.counters[:, 0])
    assert np.all(sim.counters[:, 1] > 0.9 * sim.counters[:, 0])  # the off-ramps' exits are counted as exits


def test_builtin_name_and_scenario_network_key():
    scen = load_scenario("corridor")
    assert scen.network is not None and scen.network.endswith("corridor_network.toml")
    with pytest.raises(ValueError, match="corridor"):
        load_scenario("no-such-scenario")
