"""A stable-baselines3 ``VecEnv`` over the batched simulator (SB3 does not take Gymnasium vector envs).

Requires the ``rl`` extra (stable-baselines3).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from ramp_env.envs.env import check_render_mode
from ramp_env.plants.kpis import row_of
from ramp_env.task.config import EnvConfig
from ramp_env.task.draws import sub_env_seeds
from ramp_env.task.metering import MeteringTask


class RampMeteringVecEnv(VecEnv):
    """``num_envs`` ramp-metering episodes in one kernel, with SB3's same-step autoreset.

    When an episode ends, ``step_wait`` resets that sub-env at once and returns its new first
    observation; the info holds ``terminal_observation``, ``TimeLimit.truncated`` (True only for a
    ``max_episode_steps`` cut, never at the horizon, which is a true terminal) and ``kpis`` (the
    episode's KPIs; wrap the face in SB3's ``VecMonitor`` for ``episode``, its return and length).
    ``seed(s)`` seeds sub-env i with ``sub_env_seeds(s, num_envs)[i]``, as the native vector env
    does (``seed([s0, s1, ...])``: one seed per sub-env); options set by ``set_options`` are
    honoured at the next reset. ``step_infos=False`` keeps only ``tts`` and ``cost`` in the
    per-step infos (faster with many envs).
    ``demand_seeds``: if given, every new episode (reset or autoreset, sub-env by sub-env) draws its
    demand day from ``default_rng`` of the next seed of this sequence, restarting at each
    ``reset()``: training and evaluation then use documented, disjoint day sets.
    """

    def __init__(self, num_envs: int = 1, config: dict[str, Any] | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None, step_infos: bool = True,
                 demand_seeds: Sequence[int] | None = None, **kwargs: Any):
        check_render_mode(render_mode)
        self.render_mode = render_mode  # SB3's base constructor reads it through get_attr
        self.config = EnvConfig.from_kwargs(config, **kwargs)
        self.task = MeteringTask(self.config, num_envs, record=render_mode == "rgb_array")
        self.max_episode_steps = self.task.horizon if max_episode_steps is None else int(max_episode_steps)
        self.step_infos = step_infos
        self.demand_seeds = demand_seeds
        self._next_day = 0
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._actions: np.ndarray | None = None
        super().__init__(num_envs, self.task.observation_space, self.task.action_space)

    @property
    def days_drawn(self) -> int:
        """How many demand days the episodes since the last :meth:`reset` took from ``demand_seeds``."""
        return self._next_day

    # ------------------------------------------------------------------ episodes
    def seed(self, seed: int | Sequence[int] | None = None) -> Sequence[int | None]:
        """Seeds of the sub-envs for the next :meth:`reset`: from one int (a SeedSequence, as the
        native vector env does), or one int per sub-env."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._seeds = sub_env_seeds(seed, self.num_envs)
        return self._seeds

    def _day_options(self, n: int) -> list[dict[str, Any]]:
        """Per new episode, the ``demand_seed`` option from ``demand_seeds`` (or nothing)."""
        if self.demand_seeds is None:
            return [{} for _ in range(n)]
        out = []
        for _ in range(n):
            out.append({"demand_seed": int(self.demand_seeds[self._next_day % len(self.demand_seeds)])})
            self._next_day += 1
        return out

    def reset(self) -> np.ndarray:
        for i, s in enumerate(self._seeds):
            if s is not None:
                self._rngs[i] = np.random.default_rng(s)
        self._next_day = 0
        days = self._day_options(self.num_envs)
        options = [{**days[i], **self._options[i]} for i in range(self.num_envs)]
        if self.demand_seeds is None and all(o == options[0] for o in options):
            self.task.reset(np.arange(self.num_envs), self._rngs, options[0])
        else:
            for i in range(self.num_envs):
                self.task.reset(np.array([i]), [self._rngs[i]], options[i])
        fresh = self.task.info_arrays()
        self.reset_infos = [self._info_row(fresh, i) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return self.task.observations()

    # ------------------------------------------------------------------ stepping
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        greens = self.task.greens(self._actions)
        reward, cost = self.task.step(greens, self._rngs)
        terminated = self.task.terminated.copy()
        truncated = (self.task.cycle_index >= self.max_episode_steps) & ~terminated
        done = terminated | truncated
        obs = self.task.observations()
        arrays = self.task.info_arrays(self.task.cycle_tts(), cost) if self.step_infos else {"tts": self.task.cycle_tts(), "cost": cost}
        infos = [self._info_row(arrays, i) for i in range(self.num_envs)]
        ended = np.flatnonzero(done)
        if ended.size:
            kpis = self.task.episode_kpis_of(ended)
            for j, i in enumerate(ended):
                infos[i]["terminal_observation"] = obs[i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
                infos[i]["kpis"] = row_of(kpis, j, numpy_scalars=True)
            if self.demand_seeds is None:
                self.task.reset(ended, [self._rngs[i] for i in ended])
            else:
                for i, day in zip(ended, self._day_options(ended.size)):
                    self.task.reset(np.array([i]), [self._rngs[i]], day)
            obs = self.task.observations()
            fresh = self.task.info_arrays()
            for i in ended:
                self.reset_infos[i] = self._info_row(fresh, int(i))
        return obs, reward.astype(np.float32), done, infos

    @staticmethod
    def _info_row(arrays: dict[str, np.ndarray], i: int) -> dict[str, Any]:
        return {k: v[i] for k, v in arrays.items()}

    # ------------------------------------------------------------------ SB3 plumbing
    def close(self) -> None:
        pass

    def render(self, mode: str | None = None):
        mode = mode or self.render_mode
        if mode is None:
            return None
        return self.task.render_frame(0, mode)

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [self.task.render_frame(i, "rgb_array") for i in range(self.num_envs)]

    # The sub-envs are slots of one batched task: they share this face's attributes and methods.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the sub-envs ``indices`` (this face's own: every sub-env shares it)."""
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set a (shared) attribute: only for every sub-env at once; a subset raises ValueError."""
        self._whole_batch(indices, f"set_attr({attr_name!r})")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call this face's method once for the whole batch (its result given for every sub-env); a
        subset of sub-envs raises ValueError (a batched method cannot act on some of them only)."""
        idx = self._whole_batch(indices, f"env_method({method_name!r})")
        return [getattr(self, method_name)(*method_args, **method_kwargs)] * len(idx)

    def env_is_wrapped(self, wrapper_class, indices: VecEnvIndices = None) -> list[bool]:
        """False: no sub-env is wrapped (wrap the face in ``VecMonitor`` for episode returns)."""
        return [False] * len(self._indices(indices))

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        idx = list(self._get_indices(indices))
        bad = [i for i in idx if not (isinstance(i, (int, np.integer)) and 0 <= i < self.num_envs)]
        if bad:
            raise ValueError(f"indices {bad} out of range for {self.num_envs} sub-envs")
        return idx

    def _whole_batch(self, indices: VecEnvIndices, what: str) -> list[int]:
        idx = self._indices(indices)
        if sorted(set(idx)) != list(range(self.num_envs)):
            raise ValueError(f"{what} with indices {idx}: the {self.num_envs} sub-envs of {type(self).__name__} are "
                             "slots of one batched simulator sharing its attributes and methods; only indices=None "
                             "(all of them) is supported")
        return idx
