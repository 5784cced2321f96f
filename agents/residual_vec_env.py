"""The residual agents' training env: an SB3 ``VecEnvWrapper`` around :class:`ResidualCore`
(:mod:`agents.residual`). Apart from that module so that importing it (the ES searches, the CLI's
parser) does not load SB3 and torch."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper

from agents.residual import ResidualCore, ResidualSpec
from baselines import ControllerContext


class ResidualVecEnv(VecEnvWrapper):
    """A :class:`~ramp_env.envs.sb3_vec_env.RampMeteringVecEnv` (``action="seconds"``, no vsl) whose
    actions are corrections in [-1, 1] per ramp to ``spec``'s base controller, and whose
    observations carry that controller's proposed greens (see the module docstring). A
    ``terminal_observation`` carries the greens proposed for the cycle that ended."""

    def __init__(self, venv, spec: ResidualSpec = ResidualSpec()):
        self.core = ResidualCore(spec, ControllerContext.from_env(venv), venv.num_envs)
        super().__init__(venv, observation_space=self.core.observation_space(venv.observation_space),
                         action_space=spaces.Box(-1.0, 1.0, (self.core.ctx.n_ramps,), np.float32))

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.core.propose(self.venv.task.info_arrays(), np.ones(self.num_envs, dtype=bool))
        return self.core.observation(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.core.actions(actions))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = self.core.observation(infos[i]["terminal_observation"][None], [i])[0]
        self.core.propose(self.venv.task.info_arrays(), dones)
        return self.core.observation(obs), rewards, dones, infos
