"""Every agent of several PettingZoo envs as one row of an SB3 ``VecEnv``: how one PPO network trains at
every ramp of every task (:mod:`agents.shared_policy`). Apart from that module so that importing it (the
CLI's parser reads its scopes) does not load SB3 and torch."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

if TYPE_CHECKING:
    from ramp_env.envs.parallel_env import RampMeteringParallelEnv


class PerRampVecEnv(VecEnv):
    """Every agent of every PettingZoo env in ``envs`` as one row of an SB3 ``VecEnv``, with SB3's
    same-step autoreset; env i plays the demand days ``days[i]`` yields, one per episode
    (``reset(seed=day)``, so a day is the one the harness runs for that seed). Rewards are each
    agent's; infos hold ``terminal_observation`` and ``task``. ValueError if the agents' spaces differ."""

    render_mode = None  # SB3's VecEnv reads it through get_attr

    def __init__(self, envs: Sequence[RampMeteringParallelEnv], days: Sequence[Callable[[], Iterator[int]]],
                 tasks: Sequence[str]):
        if not (len(envs) == len(days) == len(tasks)):
            raise ValueError(f"one day sequence and task name per env: {len(envs)} envs, {len(days)}, {len(tasks)}")
        self.envs, self.day_streams, self.tasks = list(envs), list(days), list(tasks)
        first = self.envs[0].possible_agents[0]
        obs_space, act_space = self.envs[0].observation_space(first), self.envs[0].action_space(first)
        for env, task in zip(self.envs, self.tasks):
            for agent in env.possible_agents:
                if env.observation_space(agent) != obs_space or env.action_space(agent) != act_space:
                    raise ValueError(f"task {task!r}, agent {agent!r}: spaces {env.observation_space(agent)}, "
                                     f"{env.action_space(agent)} differ from {obs_space}, {act_space}")
        self.rows = [(i, a) for i, env in enumerate(self.envs) for a in env.possible_agents]
        self._days: list[Iterator[int]] = []
        self._actions: np.ndarray | None = None
        super().__init__(len(self.rows), obs_space, act_space)

    def _obs(self, per_env: list[dict[str, np.ndarray]]) -> np.ndarray:
        return np.stack([per_env[i][a] for i, a in self.rows])

    def reset(self) -> np.ndarray:
        self._days = [stream() for stream in self.day_streams]
        return self._obs([env.reset(seed=next(d))[0] for env, d in zip(self.envs, self._days)])

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, dones, infos = [], np.zeros(self.num_envs, np.float32), np.zeros(self.num_envs, bool), []
        row = 0
        for i, env in enumerate(self.envs):
            agents = env.possible_agents
            acts = {a: self._actions[row + k] for k, a in enumerate(agents)}
            o, r, term, trunc, _ = env.step(acts)
            done = bool(term[agents[0]] or trunc[agents[0]])
            for k, a in enumerate(agents):
                rewards[row + k], dones[row + k] = r[a], done
                infos.append({"task": self.tasks[i], **({"terminal_observation": o[a], "TimeLimit.truncated": False}
                                                        if done else {})})
            obs.append(env.reset(seed=next(self._days[i]))[0] if done else o)
            row += len(agents)
        return self._obs(obs), rewards, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _rows(self, indices: VecEnvIndices) -> list[int]:
        return list(range(self.num_envs)) if indices is None else (
            [indices] if isinstance(indices, int) else list(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name, None) if attr_name == "render_mode" else
                getattr(self.envs[self.rows[i][0]], attr_name) for i in self._rows(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"PerRampVecEnv: cannot set {attr_name!r} on its envs")

    def env_method(self, method_name: str, *args, indices: VecEnvIndices = None, **kwargs) -> list[Any]:
        return [getattr(self.envs[self.rows[i][0]], method_name)(*args, **kwargs) for i in self._rows(indices)]

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._rows(indices)]
