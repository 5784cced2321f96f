"""Contracts of the env faces: for every plant x face x action kind, a face gives the same
observations, rewards and terminations as single envs stepped and reset by hand, bit for bit, across
the end of an episode (each face's own autoreset rule) and into the next episode.

Faces: the native Gymnasium vector env (next-step autoreset), the SB3 VecEnv (same-step autoreset)
and the PettingZoo parallel env (reset by hand after the episode ends; global observations, shared
reward). Two sub-envs for the vector faces; the rich observation with a 2-cycle history, so that
the history's reset is crossed too.
"""

from __future__ import annotations

import numpy as np
import pytest

from ramp_env.task.actions import ACTION_TYPES
from ramp_env.envs.env import RampMeteringEnv
from ramp_env.envs.parallel_env import RampMeteringParallelEnv
from ramp_env.plants import PLANTS
from ramp_env.envs.sb3_vec_env import RampMeteringVecEnv
from ramp_env.task.draws import sub_env_seeds
from ramp_env.envs.vector_env import RampMeteringVectorEnv

SEED, N = 11, 2
OPTIONS = {"observation": "rich", "history_cycles": 2}


def _actions(env: RampMeteringEnv, steps: int, n: int) -> np.ndarray:
    space = env.action_space
    space.seed(0)
    return np.stack([np.stack([space.sample() for _ in range(n)]) for _ in range(steps)])


class _Singles:
    """``n`` single envs seeded as a vector face seeds its sub-envs, reset by hand at the end."""

    def __init__(self, plant: str, action: str, seeds: list[int]):
        self.envs = [RampMeteringEnv(plant=plant, action=action, **OPTIONS) for _ in seeds]
        self.obs = np.stack([e.reset(seed=s)[0] for e, s in zip(self.envs, seeds)])

    def step(self, acts: np.ndarray, ended: np.ndarray):
        """One step of each env, or its reset where ``ended`` (next-step rule): obs, reward, terminated."""
        obs, rew, term = [], [], []
        for e, a, done in zip(self.envs, acts, ended):
            if done:
                o, r, t = e.reset()[0], 0.0, False
            else:
                o, r, t, _, _ = e.step(a)
            obs.append(o)
            rew.append(r)
            term.append(t)
        return np.stack(obs), np.array(rew), np.array(term)


@pytest.fixture(params=sorted(PLANTS))
def plant(request):
    return request.param


@pytest.mark.parametrize("action", sorted(ACTION_TYPES))
def test_native_vector_env_agrees_with_single_envs_across_the_autoreset(plant, action):
    singles = _Singles(plant, action, sub_env_seeds(SEED, N))
    horizon = singles.envs[0].task.horizon
    acts = _actions(singles.envs[0], horizon + 3, N)
    venv = RampMeteringVectorEnv(N, plant=plant, action=action, **OPTIONS)
    obs, _ = venv.reset(seed=SEED)
    np.testing.assert_array_equal(obs, singles.obs)
    ended = np.zeros(N, dtype=bool)
    for t in range(horizon + 3):
        want = singles.step(acts[t], ended)
        obs, rew, term, trunc, _ = venv.step(acts[t])
        np.testing.assert_array_equal(obs, want[0])
        np.testing.assert_array_equal(rew, want[1])
        np.testing.assert_array_equal(term, want[2])
        assert not trunc.any()
        ended = want[2]
    assert t > horizon  # crossed into the next episode


@pytest.mark.parametrize("action", sorted(ACTION_TYPES))
def test_sb3_vec_env_agrees_with_single_envs_across_the_autoreset(plant, action):
    singles = _Singles(plant, action, sub_env_seeds(SEED, N))
    horizon = singles.envs[0].task.horizon
    acts = _actions(singles.envs[0], horizon + 3, N)
    venv = RampMeteringVecEnv(N, plant=plant, action=action, **OPTIONS)
    venv.seed(SEED)
    np.testing.assert_array_equal(venv.reset(), singles.obs)
    never = np.zeros(N, dtype=bool)
    for t in range(horizon + 3):
        obs_s, rew_s, term_s = singles.step(acts[t], never)
        venv.step_async(acts[t])
        obs, rew, done, infos = venv.step_wait()
        np.testing.assert_array_equal(rew, rew_s.astype(np.float32))  # SB3 VecEnvs return float32 rewards
        np.testing.assert_array_equal(done, term_s)
        for i in np.flatnonzero(term_s):  # same-step autoreset: the final observation in the info
            np.testing.assert_array_equal(infos[i]["terminal_observation"], obs_s[i])
            obs_s[i] = singles.envs[i].reset()[0]
        np.testing.assert_array_equal(obs, obs_s)
    assert t > horizon


@pytest.mark.parametrize("action", sorted(ACTION_TYPES))
def test_pettingzoo_parallel_env_agrees_with_the_single_env_across_an_episode_end(plant, action):
    single = _Singles(plant, action, [SEED])
    horizon = single.envs[0].task.horizon
    acts = _actions(single.envs[0], horizon + 3, 1)[:, 0]
    env = RampMeteringParallelEnv(plant=plant, action=action, observation_scope="global", **OPTIONS)
    obs, _ = env.reset(seed=SEED)
    agents = env.possible_agents
    np.testing.assert_array_equal(np.stack([obs[a] for a in agents]), np.repeat(single.obs, len(agents), axis=0))
    for t in range(horizon + 3):
        if not env.agents:
            obs, _ = env.reset()
            want, _, _ = single.step(acts[t:t + 1], np.ones(1, dtype=bool))
            np.testing.assert_array_equal(obs[agents[0]], want[0])
            continue
        want, rew_s, term_s = single.step(acts[t:t + 1], np.zeros(1, dtype=bool))
        obs, rew, term, trunc, _ = env.step({a: acts[t][r:r + 1] for r, a in enumerate(agents)})
        for a in agents:
            np.testing.assert_array_equal(obs[a], want[0])
            assert rew[a] == rew_s[0] and term[a] == term_s[0] and not trunc[a]
    assert t > horizon
