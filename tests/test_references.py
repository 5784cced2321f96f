"""The model-based references: CMA-ES, schedules, rollouts, the hindsight oracle and MPC."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ctm_config, road

from baselines.cmaes import BatchedCMAES
from baselines.mpc import ModelPredictiveControl, MpcParams
from baselines.oracle import OracleParams, plan_days
from baselines.planning import GreenCodec, Rollout
from ramp_env.road.diagrams import hcm
from ramp_env.plants.simulator import Simulator
from ramp_env.road.network import OnRamp
from ramp_env.road.scenarios import DemandProfile, DemandVariation, Scenario
from ramp_env.envs.vector_env import RampMeteringVectorEnv

DIAGRAM = hcm(105.0, 2000.0, 0.85, 80.0)
CAP = 3 * DIAGRAM.capacity_vehph_per_lane


def test_cmaes_finds_interior_and_boundary_optima_of_batched_problems():
    rng = np.random.default_rng(0)
    target = rng.uniform(0.2, 0.8, (3, 10))
    es = BatchedCMAES(np.full((3, 10), 0.5), 0.3, 12, [rng] * 3)
    for _ in range(150):
        x = es.ask()
        es.tell(((x - target[:, None]) ** 2).sum(-1))
    np.testing.assert_allclose(es.mean, target, atol=1e-4)
    es = BatchedCMAES(np.full((2, 5), 0.5), 0.3, 12, [rng, np.random.default_rng(1)])
    for _ in range(100):
        x = es.ask()
        es.tell(((x - 1.3) ** 2).sum(-1))
    assert np.all(np.clip(es.mean, 0, 1) > 0.999)
    with pytest.raises(ValueError, match="popsize"):
        BatchedCMAES(np.zeros((1, 2)), 0.1, 2, [rng])
    with pytest.raises(ValueError, match="one Generator per problem"):
        BatchedCMAES(np.zeros((2, 2)), 0.1, 4, [rng])


def test_pycma_behind_the_batched_interface_solves_each_problem_on_its_own():
    from baselines.oracle import OPTIMIZERS

    target = np.random.default_rng(0).uniform(0.2, 0.8, (2, 6))
    make = OPTIMIZERS["pycma"]
    np.random.seed(5)  # pycma draws from the problems' generators only, never numpy's global state
    expected = np.random.rand()
    np.random.seed(5)
    es = make(np.full((2, 6), 0.5), 0.3, 12, [np.random.default_rng(1), np.random.default_rng(2)], "reflect")
    alone = make(np.full((1, 6), 0.5), 0.3, 12, [np.random.default_rng(2)], "reflect")
    for _ in range(120):
        x, y = es.ask(), alone.ask()
        assert x.shape == (2, 12, 6) and x.min() >= 0.0 and x.max() <= 1.0
        np.testing.assert_array_equal(x[1], y[0])  # problem 1's search does not depend on problem 0's
        es.tell(((x - target[:, None]) ** 2).sum(-1))
        alone.tell(((y - target[1:, None]) ** 2).sum(-1))
    assert ((x - target[:, None]) ** 2).sum(-1).min(1).max() < 1e-6
    assert np.random.rand() == expected
    with pytest.raises(ValueError, match="unknown 'nelder-mead'"):
        plan_days([], None, None, None, {}, optimizer="nelder-mead")


def test_green_codec_round_trips_blocks_and_dark_signals():
    codec = GreenCodec(block_cycles=3, green_min_s=15.0, green_max_s=29.0, cycle_s=40.0)
    x = np.array([[0.0, 0.5], [1.0, 14.0 / 15.0]])  # (blocks, ramps)
    g = codec.greens(x, 6)
    assert g.shape == (6, 2)
    np.testing.assert_allclose(g[:3], [[15.0, 22.5]] * 3)
    np.testing.assert_allclose(g[3:], [[40.0, 29.0]] * 3)  # the top of the range is dark
    np.testing.assert_allclose(codec.greens(codec.schedule(g), 6), g)


def merge_toy(capacity_drop=0.1):
    """Origin 0.8 x capacity; the ramp rises from 0.05 to 0.35 x capacity in 15 min and stays there
    until 1.5 h: 1.15 x capacity into a 3-lane merge; unlimited storage."""
    ramp = OnRamp("R", "S2", lanes=1, storage_veh=5000.0)
    net = road([(2.0, 3), (2.0, 3)], DIAGRAM, cell_length_km=0.5, onramps=[ramp])
    flows = {"origin": (0.8 * CAP,) * 3, "R": (0.05 * CAP, 0.35 * CAP, 0.35 * CAP)}
    scen = Scenario("merge", 0.0, 1.5, DemandProfile((0.0, 0.25, 1.5), flows), DemandVariation(0, 0, 0, 0))
    sim = Simulator(net, scen, ctm_config(capacity_drop=capacity_drop, override_fraction=None), n=1)
    sim.reset([None])  # the nominal day: median breakdown flow, 0.97 x capacity
    return sim


def warm_starts(sim, greens=(40.0, 15.0)):
    """Dark signals (no metering) and constant greens, as (days, cycles, ramps) arrays."""
    return {f"green-{g:g}": np.full((1, sim.n_cycles, 1), g) for g in greens}


def replay(sim, greens):
    """Run greens (cycles, ramps) on a copy of the day; returns the simulator after the day."""
    copy = Simulator(sim.network, sim.scenario, sim.config, n=1)
    copy.restore(sim.snapshot(0))
    window = []
    while not copy.done[0]:
        copy.step(greens[copy.k[:1]])
        window.append(copy.out.window_inflow_vehph[0, 4])
    return copy, np.array(window)


FAST = OracleParams(block_s=600.0, popsize=12, generations=25, runs=2)


def test_oracle_holds_a_merge_at_its_breakdown_flow_when_storage_is_unlimited():
    sim = merge_toy()
    res = plan_days([sim.snapshot(0)], sim.network, sim.scenario, sim.config, warm_starts(sim), FAST)
    assert res.objective[0] < res.warm_objective["green-40"][0]  # better than dark signals
    day, window = replay(sim, res.greens_s[0])
    assert day.kpis.tts_vehh[0] == pytest.approx(res.objective[0], rel=1e-12)  # the plan is what the replay gives
    threshold = sim.config.params.median_breakdown_fraction * CAP
    # held just below the breakdown flow for an hour (the ramp stores the rest); in the last block
    # flushing the ramp may pay, since what a breakdown costs after the horizon is not counted
    hold = window[-90:-15]
    assert np.all(hold < threshold) and np.mean(hold) > 0.97 * threshold
    dark, _ = replay(sim, np.full((sim.n_cycles, 1), 40.0))
    assert dark.kpis.breakdowns[0] == 1


def test_without_capacity_drop_the_optimum_is_no_metering():
    sim = merge_toy(capacity_drop=0.0)
    res = plan_days([sim.snapshot(0)], sim.network, sim.scenario, sim.config, warm_starts(sim), FAST)
    dark = res.warm_objective["green-40"][0]
    assert res.objective[0] <= dark and res.objective[0] == pytest.approx(dark, rel=5e-3)


def test_oracle_is_deterministic_never_worse_than_its_warm_starts_and_rejects_bad_options():
    venv = RampMeteringVectorEnv(2)
    venv.reset(seed=[101, 102])
    sim = venv.task.sim
    snaps = [sim.snapshot(i) for i in range(2)]
    warm = {"dark": np.full((2, sim.n_cycles, 3), 40.0), "g20": np.full((2, sim.n_cycles, 3), 20.0)}
    params = OracleParams(popsize=8, generations=3, runs=1)
    a = plan_days(snaps, sim.network, sim.scenario, sim.config, warm, params)
    b = plan_days(snaps, sim.network, sim.scenario, sim.config, warm, params)
    np.testing.assert_array_equal(a.greens_s, b.greens_s)
    np.testing.assert_array_equal(a.objective, b.objective)
    # a day's plan depends on its key, not on the other days planned with it
    alone = plan_days(snaps[1:], sim.network, sim.scenario, sim.config, {k: v[1:] for k, v in warm.items()}, params,
                      day_keys=[102])
    batch = plan_days(snaps, sim.network, sim.scenario, sim.config, warm, params, day_keys=[101, 102])
    np.testing.assert_array_equal(alone.greens_s[0], batch.greens_s[1])
    for name, obj in a.warm_objective.items():
        assert np.all(a.objective <= obj), name
    assert a.convergence.shape == (2, 3) and np.all(np.diff(a.convergence, axis=1) <= 0)
    with pytest.raises(ValueError, match="do not divide the horizon of 360 cycles"):
        plan_days(snaps, sim.network, sim.scenario, sim.config, warm, OracleParams(block_s=280.0 * 4))
    with pytest.raises(ValueError, match=r"green bounds must satisfy 15 <= green_min_s < green_max_s <= 29"):
        plan_days(snaps, sim.network, sim.scenario, sim.config, warm, OracleParams(green_min_s=10.0))
    with pytest.raises(ValueError, match="whole number of 40 s cycles"):
        plan_days(snaps, sim.network, sim.scenario, sim.config, warm, OracleParams(block_s=100.0))


def test_identical_schedules_give_identical_tts_on_every_row_and_in_the_env():
    venv = RampMeteringVectorEnv(1)
    venv.reset(seed=[7])
    sim = venv.task.sim
    greens = np.random.default_rng(1).uniform(15.0, 29.0, (sim.n_cycles, 3))
    rollout = Rollout(sim.network, sim.scenario, sim.config, 1, 5, storage_penalty=0.0)
    f = rollout.run([sim.snapshot(0)], np.broadcast_to(greens, (1, 5, *greens.shape)).copy())
    assert np.all(f == f[0, 0])
    fresh = Simulator(sim.network, sim.scenario, sim.config, n=3)  # rows reset from the day's own generator
    fresh.reset([np.random.default_rng(7) for _ in range(3)])
    while not fresh.done[0]:
        fresh.step(np.repeat(greens[fresh.k[:1]], 3, axis=0))
    assert np.all(fresh.kpis.tts_vehh == f[0, 0])
    for k in range(sim.n_cycles):
        _, _, term, _, info = venv.step_greens(greens[k][None])
    assert term[0] and info["kpis"]["tts_vehh"][0] == f[0, 0]


def _mpc_greens(scenario: str, perturb=None, cycles: int = 150):
    """The greens (s) of a small-search MPC over the first ``cycles`` cycles of demand day 3 on
    ``scenario``, and the simulator; ``perturb(sim)`` edits the day after the reset."""
    venv = RampMeteringVectorEnv(1, {"scenario": scenario})
    venv.reset(seed=3)
    sim = venv.task.sim
    if perturb is not None:
        perturb(sim)
    mpc = ModelPredictiveControl(venv.task, MpcParams(popsize=6, generations=2))
    run = []
    for _ in range(cycles):
        g = mpc.greens()
        run.append(g.copy())
        venv.step_greens(g)
    return np.array(run), sim


def test_mpc_does_not_see_the_incident_coming():
    """Same demand seed on ``nominal`` and ``lane-drop`` (S2 at 2 lanes from 07:30): the MPC's greens
    are identical until the incident starts, and differ once it knows the incident."""
    greens, sims = zip(*(_mpc_greens(scenario) for scenario in ("nominal", "lane-drop")))
    sim = sims[1]  # the old, clairvoyant mpc differed from cycle 112 (07:14:40) on this day
    lanes = sim.lanes_schedules[0]  # the lane-drop day's
    start = int(np.flatnonzero((lanes != lanes[0]).any(axis=1))[0])  # the incident's first cycle
    assert sim.scenario.start_h + start * sim.config.cycle_s / 3600.0 == pytest.approx(7.5) and start < 150
    np.testing.assert_array_equal(greens[0][:start], greens[1][:start])
    assert np.any(greens[0][start:] != greens[1][start:])


def test_mpc_is_causal_and_deterministic():
    """The MPC's greens up to cycle k do not depend on the demand or breakdown flows after k (it
    forecasts from measurements)."""
    def perturb(sim):
        sim.demand_days[0, 150:] *= 1.3
        sim.breakdown_fraction[0] *= 0.9

    greens = [_mpc_greens("nominal", change)[0] for change in (None, perturb, None)]
    np.testing.assert_array_equal(greens[0], greens[1])
    np.testing.assert_array_equal(greens[0], greens[2])
    assert np.all((greens[0] >= 15.0) & (greens[0] <= 29.0))  # the env's action set: no dark signals
    # a day's greens depend on its key, not on the other days controlled in the same batch
    venv = RampMeteringVectorEnv(2)
    venv.reset(seed=[5, 3])
    mpc = ModelPredictiveControl(venv.task, MpcParams(popsize=6, generations=2), day_keys=[5, 3])
    batched = []
    for _ in range(150):
        g = mpc.greens()
        batched.append(g[1].copy())
        venv.step_greens(g)
    venv = RampMeteringVectorEnv(1)
    venv.reset(seed=[3])  # the day of seed 3 itself (an int seeds the sub-envs through a SeedSequence)
    mpc = ModelPredictiveControl(venv.task, MpcParams(popsize=6, generations=2), day_keys=[3])
    alone = []
    for _ in range(150):
        g = mpc.greens()
        alone.append(g[0].copy())
        venv.step_greens(g)
    np.testing.assert_array_equal(np.array(batched), np.array(alone))
    with pytest.raises(ValueError, match="day_keys"):
        ModelPredictiveControl(venv.task, day_keys=[1, 2])
    with pytest.raises(ValueError, match="replan_cycles"):
        MpcParams(replan_cycles=9, block_cycles=8)


@pytest.mark.slow
def test_more_search_seeds_keep_the_first_seeds_result_per_day_and_only_improve():
    venv = RampMeteringVectorEnv(2)
    venv.reset(seed=[101, 102])
    sim = venv.task.sim
    snaps = [sim.snapshot(i) for i in range(2)]
    warm = {"dark": np.full((2, sim.n_cycles, 3), 40.0)}  # the start in the corner of the box
    one = OracleParams(popsize=8, generations=3, runs=1, start_margin=0.05, boundary="reflect")
    a = plan_days(snaps, sim.network, sim.scenario, sim.config, warm, one, day_keys=[101, 102])
    b = plan_days(snaps, sim.network, sim.scenario, sim.config, warm, OracleParams(**{**one.__dict__, "seeds": 3}),
                  day_keys=[101, 102])
    assert b.extra["seed_objective"].shape == (2, 3)
    np.testing.assert_array_equal(b.extra["seed_objective"][:, 0], a.objective)  # seed 0 is the one-seed search
    np.testing.assert_array_equal(b.objective, b.extra["seed_objective"].min(axis=1))
    assert np.all(b.objective <= a.objective) and np.all(b.objective <= b.warm_objective["dark"])
    assert b.evaluations == 1 + 3 * 8 * 3 and one.search_evaluations == 24
    with pytest.raises(ValueError, match="start_margin"):
        OracleParams(start_margin=0.5)
    with pytest.raises(ValueError, match="boundary"):
        OracleParams(boundary="clip")
