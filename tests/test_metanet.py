"""The METANET plant: against sym-metanet's NumPy engine step by step, Hegyi et al.'s benchmark,
conservation, and the same env faces as the CTM plant."""

from __future__ import annotations

import numpy as np
import pytest

from ramp_env.plants.simulator import SimConfig, Simulator
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.road.diagrams import MetanetSegment
from ramp_env.plants import MetanetParams
from ramp_env.road.network import paper_network
from ramp_env.road.scenarios import load_scenario
from ramp_env.task.config import EnvConfig

HEGYI = {"tau_s": 18.0, "nu_km2ph": 60.0, "kappa_vehpkmpl": 40.0, "delta": 0.0122, "rho_max_vehpkmpl": 180.0}
#: Hegyi (2004, Section 6.1.2)'s initial state, per lane (veh/km/lane, km/h), as the scenario ships it.
RHO0 = np.array(load_scenario("hegyi2005").initial_state.density_vehpkmpl)
V0 = np.array(load_scenario("hegyi2005").initial_state.speed_kmh)


def hegyi_sim(metering: bool) -> Simulator:
    net, scen = EnvConfig(scenario="hegyi2005").network_and_scenario()
    cfg = SimConfig(plant="metanet", params=MetanetParams(**HEGYI), dt_s=10.0, metering=metering, override_fraction=None)
    sim = Simulator(net, scen, cfg, n=1)
    sim.reset([None])  # from the scenario's initial state
    np.testing.assert_array_equal(sim.rho[0], RHO0 * 2)  # 2 lanes: the state is veh/km over all lanes
    np.testing.assert_array_equal(sim.speed[0], V0)
    return sim


def hegyi_limits_kmh(k: int) -> np.ndarray:
    """Speed limits (km/h) of gantries V1, V2 in cycle ``k`` for the VSL trajectories: shown at the
    top of the range (102 km/h, above every speed) a third of the time, else varied over 34-94 km/h."""
    if k % 30 < 10:
        return np.array([102.0, 102.0])
    return np.array([34.0 + 6.0 * (k % 11), 40.0 + 9.0 * (k % 7)])


@pytest.mark.parametrize("vsl", [False, True], ids=["metering", "metering+vsl"])
def test_trajectories_match_sym_metanet_step_by_step(vsl):
    """The Hegyi benchmark network in sym-metanet (its NumPy engine) and in ramp-env, the same
    parameters, initial state, demands (held per 40 s cycle), metering rates and (with ``vsl``) speed
    limits on L1's last two segments (``LinkWithVsl``, alpha = 0.1): densities, speeds and queues agree
    within 1e-9 relative at every 10 s step for the whole 2.5 h."""
    pytest.importorskip("sym_metanet")
    import sym_metanet as sm
    from sym_metanet.engines.numpy import Engine

    eng = Engine()
    n1, n2, n3 = sm.Node(name="N1"), sm.Node(name="N2"), sm.Node(name="N3")
    o1, o2 = sm.MainstreamOrigin(name="O1"), sm.MeteredOnRamp(2000.0, name="O2", flow_eq_type="in")
    if vsl:
        l1 = sm.LinkWithVsl(4, 2, 1.0, 180.0, 33.5, 102.0, 1.867, segments_with_vsl={2, 3}, alpha=0.1, name="L1")
    else:
        l1 = sm.Link(4, 2, 1.0, 180.0, 33.5, 102.0, 1.867, name="L1")
    l2 = sm.Link(2, 2, 1.0, 180.0, 33.5, 102.0, 1.867, name="L2")
    net = sm.Network(name="A1").add_path(origin=o1, path=(n1, l1, n2, l2, n3), destination=sm.Destination(name="D1"))
    net.add_origin(o2, n2)
    sim = hegyi_sim(metering=True)
    greens = np.where(np.arange(sim.n_cycles) % 30 < 15, 40.0, np.linspace(15.0, 29.0, sim.n_cycles))  # dark and metered
    state = {"rho1": RHO0[:4].copy(), "v1": V0[:4].copy(), "rho2": RHO0[4:].copy(), "v2": V0[4:].copy(), "w1": 0.0, "w2": 0.0}
    worst = 0.0
    limited = False
    for k in range(sim.n_cycles):
        d = sim.demand_days[0, k]
        rate = 1.0 if greens[k] >= 40.0 else greens[k] / 40.0
        limits = hegyi_limits_kmh(k)
        for _ in range(4):  # the 10 s steps of one cycle, in sym-metanet
            init = {l1: {"rho": state["rho1"], "v": state["v1"]}, l2: {"rho": state["rho2"], "v": state["v2"]},
                    o1: {"w": np.array(state["w1"]), "d": np.array(d[0]), "v_ctrl": np.array(1e4)},
                    o2: {"w": np.array(state["w2"]), "d": np.array(d[1]), "r": np.array(rate)}}
            if vsl:
                init[l1]["v_ctrl"] = limits.copy()
                # the limit binds somewhere: the desired speed (1 + alpha) v_limit is below V(rho)
                v_eq = 102.0 * np.exp(-((state["rho1"][2:] / 33.5) ** 1.867) / 1.867)
                limited |= bool(np.any(1.1 * limits < v_eq))
            net.step(init_conditions=init, engine=eng, T=10 / 3600, tau=18 / 3600, eta=60.0, kappa=40.0, delta=0.0122,
                     positive_next_speed=True, positive_next_queue=True)
            state = {"rho1": l1.next_states["rho"], "v1": l1.next_states["v"], "rho2": l2.next_states["rho"],
                     "v2": l2.next_states["v"], "w1": float(o1.next_states["w"]), "w2": float(o2.next_states["w"])}
        sim.step(np.array([[greens[k]]]), speed_limit_kmh=limits[None] if vsl else None)
        theirs = np.concatenate([state["rho1"], state["rho2"]]) * 2, np.concatenate([state["v1"], state["v2"]])
        for a, b in ((sim.rho[0], theirs[0]), (sim.speed[0], theirs[1]),
                     (np.array([sim.origin_queue[0], sim.queue[0, 0]]), np.array([state["w1"], state["w2"]]))):
            scale = np.maximum(np.abs(b), 1.0)
            worst = max(worst, float(np.max(np.abs(a - b) / scale)))
    assert worst < 1e-9, worst
    assert limited == vsl


def test_hegyi_benchmark_as_shipped_gives_the_published_no_control_tts():
    """No control on Hegyi's benchmark, the shipped scenario through the env with its default
    METANET options (as ``ramp-env simulate --plant metanet --scenario hegyi2005 --policy
    no-metering`` runs it; no injected state): TTS within 0.5 % of the 1491.3 veh h that Airaldi's
    reproduction of Hegyi (2004, Section 6.1.2) reports (FilippoAiraldi/mpcrl-for-ramp-metering,
    papers/hegyi2004model/data/no_ctrl.pkl; 1490.7 here); the gap comes from demands held per 40 s
    cycle here, the 8 s internal step (Hegyi's 10 s: 1490.6) and where the sum starts and ends."""
    from agents.registry import resolve_policy
    from agents.rollout import RunSpec, run_policy

    record = run_policy(resolve_policy("no-metering", "hegyi2005"), RunSpec.of_scenario("hegyi2005", plant="metanet"), [0])[0][0]
    assert record["tts"] == pytest.approx(1491.3, rel=0.005)
    sim = hegyi_sim(metering=False)  # Hegyi's own 10 s step and parameters
    while not sim.done[0]:
        sim.step(np.zeros((1, 1)))
    tts = float(sim.kpis.tts_vehh[0])
    assert tts == pytest.approx(1491.3, rel=0.005)
    # metering pays here: a fixed 20 s green already beats dark signals
    fixed = hegyi_sim(metering=True)
    while not fixed.done[0]:
        fixed.step(np.full((1, 1), 20.0))
    assert fixed.kpis.tts_vehh[0] < tts


@pytest.mark.parametrize("scenario", ["nominal", "lane-drop"])
def test_metanet_conserves_vehicles_and_keeps_speeds_in_range(scenario):
    sim = Simulator(paper_network(), load_scenario(scenario), SimConfig(plant="metanet"), n=4)
    sim.reset([np.random.default_rng(s) for s in range(4)])
    rng = np.random.default_rng(0)
    vmax = max(f.v_free_kmh for f in sim.plant.fd)
    while not sim.done[0]:
        sim.step(rng.uniform(10.0, 40.0, (4, 3)))
        assert np.all(sim.rho >= -1e-9) and np.all(sim.speed >= 0.0) and np.all(sim.speed <= vmax * 1.2)
    balance = sim.initial_vehicles + sim.counters[:, 0] - sim.counters[:, 1] - sim.vehicles()
    assert np.all(np.abs(balance) <= 1e-9 * sim.counters[:, 0])


def test_metanet_diagram_fit_matches_the_data_derived_diagrams():
    """The fit keeps each diagram's free-flow speed and capacity, with a = 3 (speed at capacity
    exp(-1/3) = 0.72 x free-flow speed, inside HCM's 71-91 %)."""
    for seg in paper_network().segments:
        fd = MetanetSegment.fit(seg.diagram)
        d = seg.diagram
        cap = fd.critical_density_vehpkmpl * fd.speed(fd.critical_density_vehpkmpl)
        assert cap == pytest.approx(d.capacity_vehph_per_lane, rel=1e-6)
        assert fd.v_free_kmh == d.free_speed_kmh and fd.a == 3.0
        assert 0.71 <= float(fd.speed(fd.critical_density_vehpkmpl)) / fd.v_free_kmh <= 0.91


def test_the_env_option_model_is_a_deprecated_alias_of_plant():
    with pytest.warns(DeprecationWarning, match="use 'plant'"):
        env = RampMeteringEnv(model="metanet")
    assert env.task.config.plant == "metanet" and env.task.config.model is None
    with pytest.warns(DeprecationWarning), pytest.raises(ValueError, match="disagree"):
        RampMeteringEnv(plant="metanet", model="ctm")


def test_metanet_env_passes_the_checkers_and_faces_agree():
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
    from ramp_env.envs.vector_env import RampMeteringVectorEnv

    check_env(gym.make("ramp_env/RampMetering-v2", plant="metanet").unwrapped)
    sb3_check_env(gym.make("ramp_env/RampMetering-v2", plant="metanet"))
    single = RampMeteringEnv(plant="metanet")
    single.reset(seed=3)
    venv = RampMeteringVectorEnv(2, plant="metanet")
    venv.reset(seed=[3, 4])  # sub-env 0 draws the day of seed 3
    sb3 = RampMeteringVecEnv(2, plant="metanet")
    sb3.seed([3, 4])  # the same days as the native vector env
    sb3.reset()
    acts = np.random.default_rng(1).uniform(-1, 1, (100, 3)).astype(np.float32)
    for a in acts:
        o1, r1, *_ = single.step(a)
        o2, r2, *_ = venv.step(np.stack([a, a]))
        sb3.step_async(np.stack([a, a]))
        obs_b, r3, _, _ = sb3.step_wait()
        np.testing.assert_array_equal(o1, o2[0])
        np.testing.assert_array_equal(o2, obs_b)
        assert r1 == r2[0] and np.float32(r1) == r3[0]
