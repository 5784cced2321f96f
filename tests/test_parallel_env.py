"""The PettingZoo face: API test, seeds, equivalence with the single env, actions, local rewards."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from pettingzoo.test import parallel_api_test  # noqa: E402

from ramp_env.envs.env import RampMeteringEnv  # noqa: E402
from ramp_env.envs.parallel_env import RampMeteringParallelEnv  # noqa: E402
from ramp_env.units import density_vehpkm  # noqa: E402


@pytest.mark.filterwarnings("ignore:.*ignoring unknown option")
@pytest.mark.parametrize("kwargs", [{}, {"observation_scope": "global", "reward": "local", "observation": "rich"},
                                    {"action": "discrete", "history_cycles": 2}])
def test_pettingzoo_parallel_api(kwargs):
    parallel_api_test(RampMeteringParallelEnv(**kwargs), num_cycles=400)


def test_joint_actions_give_the_single_env_trajectory_bit_for_bit():
    par, single = RampMeteringParallelEnv(observation_scope="global", action="residual"), RampMeteringEnv(action="residual")
    obs_p, _ = par.reset(seed=9)
    obs_s, _ = single.reset(seed=9)
    acts = np.random.default_rng(3).uniform(-1, 1, (360, 3)).astype(np.float32)
    for a in acts:
        np.testing.assert_array_equal(obs_p["R2"], obs_s)
        obs_p, rew_p, term_p, _, info_p = par.step({f"R{r + 1}": a[r:r + 1] for r in range(3)})
        obs_s, rew_s, term_s, _, info_s = single.step(a)
        assert all(v == rew_s for v in rew_p.values())
        np.testing.assert_array_equal(info_p["R1"]["green_s"], info_s["green_s"])
    assert term_s and all(term_p.values()) and par.agents == []
    assert info_p["R3"]["kpis"]["tts_vehh"] == info_s["kpis"]["tts_vehh"]


def test_same_seed_same_episode_and_local_observations():
    def run(seed):
        env = RampMeteringParallelEnv()
        obs, _ = env.reset(seed=seed)
        rows = []
        for _ in range(50):
            obs, *_ = env.step({a: env.action_space(a).sample() * 0 for a in env.agents})
            rows.append(np.concatenate([obs[a] for a in env.possible_agents]))
        return np.array(rows)

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.array_equal(run(4), run(5))
    env = RampMeteringParallelEnv()
    assert env.observation_layout("R2") == ["occupancy/100 S3", "occupancy/100 S4", "occupancy/100 S5", "queue/storage R2",
                                            "green/cycle R2", "elapsed fraction of the horizon"]
    assert env.observation_space("R1") == env.observation_space("R3")  # the edge segment repeats


def test_bad_actions_raise_and_change_nothing():
    env = RampMeteringParallelEnv()
    env.reset(seed=0)
    rho = env.task.sim.rho.copy()
    good = {a: np.zeros(1, np.float32) for a in env.agents}
    for bad, msg in (({"R1": np.zeros(1), "R2": np.zeros(1)}, r"missing \['R3'\]"),
                     ({**good, "R9": np.zeros(1)}, r"unknown \['R9'\]"),
                     ({**good, "R2": np.array([np.nan], np.float32)}, "NaN"),
                     ({**good, "R2": np.zeros(2, np.float32)}, "holds one value")):
        with pytest.raises(ValueError, match=msg):
            env.step(bad)
    np.testing.assert_array_equal(rho, env.task.sim.rho)
    with pytest.raises(ValueError, match=r"unknown agent 'R7'; agents are \['R1', 'R2', 'R3'\]"):
        env.action_space("R7")
    with pytest.raises(ValueError, match="observation_scope"):
        RampMeteringParallelEnv(observation_scope="team")


def test_local_rewards_split_the_mainline_tts_by_segment():
    env = RampMeteringParallelEnv(reward="local")
    env.reset(seed=2)
    for _ in range(200):
        _, rewards, *_ , info = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    out, net = env.task.sim.out, env.task.network
    # per-segment TTS from the cell occupancies adds up to the kernel's mainline TTS of the cycle
    mean_rho = density_vehpkm(out.cell_occupancy_pct[0], net.cell_lanes)
    per_cell = 40.0 / 3600.0 * mean_rho * net.cell_length_km_array
    assert per_cell.sum() == pytest.approx(out.tts_vehh[0, 0], rel=1e-9)
    seg = np.bincount(net.cell_segment, per_cell)
    assert rewards["R2"] == pytest.approx(-0.1 * (out.tts_vehh[0, 3] + seg[[2, 3, 4]].sum()), rel=1e-9)
    assert rewards["R1"] == pytest.approx(-0.1 * (out.tts_vehh[0, 2] + seg[[0, 1]].sum()), rel=1e-9)


def test_the_neighbours_view_adds_the_nearest_ramps_and_repeats_the_own_at_the_ends():
    env = RampMeteringParallelEnv(observation_scope="neighbours")
    queues = {a: [n for n in env.observation_layout(a) if n.startswith("queue")] for a in env.possible_agents}
    assert queues == {"R1": ["queue/storage R1", "queue/storage R1", "queue/storage R2"],
                      "R2": ["queue/storage R1", "queue/storage R2", "queue/storage R3"],
                      "R3": ["queue/storage R2", "queue/storage R3", "queue/storage R3"]}
    local = RampMeteringParallelEnv()
    assert env.observation_space("R2").shape[0] == local.observation_space("R2").shape[0] + 4  # 2 more queues, 2 more greens
    obs, _ = env.reset(seed=1)
    full = {n: v for a in env.possible_agents for n, v in zip(env.observation_layout(a), obs[a])}
    assert all(np.isclose(obs["R2"][i], full[n]) for i, n in enumerate(env.observation_layout("R2")))
