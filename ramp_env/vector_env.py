"""Native Gymnasium vector env over the batched simulator (the registered ``vector_entry_point``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ramp_env.env import RENDER_MODES, check_render_mode
from ramp_env.task import EnvConfig, MeteringTask, sub_env_seeds


class RampMeteringVectorEnv(VectorEnv):
    """``num_envs`` ramp-metering episodes stepping together in one numba kernel.

    Same options, spaces, rewards and infos as :class:`ramp_env.env.RampMeteringEnv` (batched).
    Autoreset is ``NEXT_STEP``: the step after an episode ends resets that sub-env, ignores its
    action and returns its first observation with reward 0. No TimeLimit wraps this path:
    ``max_episode_steps`` (default: the horizon) truncates episodes that are still running.
    ``reset(seed=s)`` seeds sub-env i with ``sub_env_seeds(s, num_envs)[i]`` (a SeedSequence).
    Infos are dicts of arrays with Gymnasium's ``_key`` masks; ``episode`` appears for the sub-envs
    whose episode ended.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, config: dict[str, Any] | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None, **kwargs: Any):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        check_render_mode(render_mode)
        self.config = EnvConfig.from_kwargs(config, **kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.task = MeteringTask(self.config, num_envs, record=render_mode == "rgb_array")
        horizon = self.task.sim.n_cycles
        self.max_episode_steps = horizon if max_episode_steps is None else int(max_episode_steps)
        if not 1 <= self.max_episode_steps:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
        self.single_action_space = self.task.action_space
        self.single_observation_space = self.task.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._all = np.arange(num_envs)

    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed if isinstance(seed, int) else None)
        self._rngs = [np.random.default_rng(s) for s in sub_env_seeds(seed, self.num_envs)]
        self.task.reset(self._all, self._rngs, options)
        self._autoreset[:] = False
        return self.task.observations(), self._infos(None, None)

    def step(self, actions):
        return self._step(self.task.greens(actions))  # validates before anything changes

    def step_greens(self, green_s: np.ndarray):
        """Privileged stepping for planners (``oracle``, ``mpc``): greens in s, shape (num_envs, ramps),
        instead of actions; a green of a whole cycle switches that signal dark for the cycle.
        Everything else (autoreset, rewards, infos) is :meth:`step`'s."""
        g = np.asarray(green_s, dtype=float)
        if g.shape != (self.num_envs, self.task.n_ramps) or not np.isfinite(g).all():
            raise ValueError(f"green_s must be finite, shape {(self.num_envs, self.task.n_ramps)}; got shape {g.shape}")
        return self._step(g)

    def _step(self, greens: np.ndarray):
        reset_idx = np.flatnonzero(self._autoreset)
        active = None
        if reset_idx.size:
            self.task.reset(reset_idx, [self._rngs[i] for i in reset_idx])
            active = ~self._autoreset
        reward, cost = self.task.step(greens, self._rngs, active)
        stepped = np.ones(self.num_envs, dtype=bool) if active is None else active
        terminated = self.task.terminated & stepped
        truncated = (self.task.lengths >= self.max_episode_steps) & stepped & ~terminated
        infos = self._infos(self.task.cycle_tts(active), cost)
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            infos["episode"], infos["_episode"] = self._masked(self.task.episode_infos(ended), ended)
        self._autoreset = terminated | truncated
        return self.task.observations(), reward, terminated, truncated, infos

    def _infos(self, tts: np.ndarray | None, cost: np.ndarray | None) -> dict[str, Any]:
        arrays = self.task.info_arrays(tts, cost)
        mask = np.ones(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        for k, v in arrays.items():
            infos[k] = v
            infos[f"_{k}"] = mask
        return infos

    def _masked(self, tree: dict, idx: np.ndarray) -> tuple[dict, np.ndarray]:
        """Gymnasium's vector-info form (what ``_add_info`` builds env by env) of a nested dict of
        arrays over the sub-envs ``idx``: arrays over all sub-envs, 0 elsewhere, each with its
        ``_key`` mask; and the mask of the whole."""
        mask = np.zeros(self.num_envs, dtype=np.bool_)
        mask[idx] = True
        out: dict[str, Any] = {}
        for k, v in tree.items():
            if isinstance(v, dict):
                out[k], out[f"_{k}"] = self._masked(v, idx)
            else:
                out[k] = np.zeros(self.num_envs, dtype=v.dtype)
                out[k][idx] = v
                out[f"_{k}"] = mask.copy()
        return out, mask

    def render(self):
        if self.render_mode is None:
            return None
        return tuple(self.task.render_frame(i, self.render_mode) for i in range(self.num_envs))
