"""Native Gymnasium vector env over the batched simulator (the registered ``vector_entry_point``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ramp_env.envs.env import RENDER_MODES, check_render_mode
from ramp_env.task.config import EnvConfig
from ramp_env.task.draws import sub_env_seeds
from ramp_env.task.metering import MeteringTask


class RampMeteringVectorEnv(VectorEnv):
    """``num_envs`` ramp-metering episodes stepping together in one numba kernel.

    Same options, spaces, rewards and infos as :class:`ramp_env.envs.env.RampMeteringEnv` (batched).
    ``autoreset_mode`` (Gymnasium's :class:`~gymnasium.vector.AutoresetMode`, also in
    ``metadata["autoreset_mode"]``), as in Gymnasium's ``SyncVectorEnv``:

    * ``NEXT_STEP`` (default): the step after an episode ends resets that sub-env, ignores its
      action and returns its first observation with reward 0.
    * ``SAME_STEP``: the step that ends an episode resets the sub-env at once and returns its first
      observation; the ended step's observation and info are in ``info["final_obs"]`` and
      ``info["final_info"]`` (masks ``_final_obs``, ``_final_info``); the sub-env's other entries
      are its reset info.
    * ``DISABLED``: no autoreset; ``reset(options={"reset_mask": mask})`` resets the sub-envs of a
      boolean mask, and stepping an ended sub-env before that raises ``ResetNeeded``.

    No TimeLimit wraps this path: ``max_episode_steps`` (default: the horizon) truncates episodes
    that are still running. ``reset(seed=s)`` seeds sub-env i with ``sub_env_seeds(s, num_envs)[i]``
    (a SeedSequence; a list: one seed per sub-env); an unseeded reset continues each sub-env's
    generator. Infos are dicts of arrays with Gymnasium's ``_key`` masks; ``kpis`` appears for the
    sub-envs whose episode ended (``episode`` is left to ``RecordEpisodeStatistics``).
    ``call``, ``get_attr`` and ``set_attr`` reach this face's own attributes, which every sub-env
    shares (one face, one batched task): ``call`` runs a method once for the batch (``render``
    answers per sub-env), and ``set_attr`` takes one value for all.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, config: dict[str, Any] | None = None, render_mode: str | None = None,
                 max_episode_steps: int | None = None, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 **kwargs: Any):
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        check_render_mode(render_mode)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(f"autoreset_mode: unknown value {autoreset_mode!r}; valid: {list(AutoresetMode)} "
                             f"or their values {[m.value for m in AutoresetMode]}") from None
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.config = EnvConfig.from_kwargs(config, **kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.task = MeteringTask(self.config, num_envs, record=render_mode == "rgb_array")
        horizon = self.task.horizon
        self.max_episode_steps = horizon if max_episode_steps is None else int(max_episode_steps)
        if not 1 <= self.max_episode_steps:
            raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps!r}")
        self.single_action_space = self.task.action_space
        self.single_observation_space = self.task.observation_space
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rngs = [np.random.default_rng() for _ in range(num_envs)]
        self._ended = np.zeros(num_envs, dtype=bool)  # the sub-envs whose episode ended at the last step
        self._all = np.arange(num_envs)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset every sub-env (or those of ``options["reset_mask"]``, a bool array (num_envs,));
        the other options are the single env's."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        idx = self._all if mask is None else np.flatnonzero(self._reset_mask(mask))
        super().reset(seed=seed if isinstance(seed, int) else None)
        for i, s in zip(self._all, sub_env_seeds(seed, self.num_envs)):
            if s is not None and (mask is None or mask[i]):
                self._rngs[i] = np.random.default_rng(s)
        self.task.reset(idx, [self._rngs[i] for i in idx], options)
        self._ended[idx] = False
        infos = self._infos(None, None)
        if mask is not None:
            for k in [k for k in infos if not k.startswith("_")]:
                infos[f"_{k}"] = mask.copy()
        return self.task.observations(), infos

    def _reset_mask(self, mask: Any) -> np.ndarray:
        if not (isinstance(mask, np.ndarray) and mask.dtype == np.bool_ and mask.shape == (self.num_envs,)):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {mask!r}")
        if not mask.any():
            raise ValueError("options['reset_mask'] must select at least one sub-env")
        return mask

    def step(self, actions):
        return self._step(self.task.greens(actions))  # validates before anything changes

    def step_greens(self, green_s: np.ndarray, speed_limit_kmh: np.ndarray | None = None):
        """Privileged stepping for planners (``oracle``, ``mpc``): greens in s, shape (num_envs, ramps),
        instead of actions; a green of a whole cycle switches that signal dark for the cycle. With
        ``vsl``: ``speed_limit_kmh`` (num_envs, gantries) asked (None: the limits shown are held).
        Everything else (autoreset, rewards, infos) is :meth:`step`'s."""
        g = np.asarray(green_s, dtype=float)
        if g.shape != (self.num_envs, self.task.n_ramps) or not np.isfinite(g).all():
            raise ValueError(f"green_s must be finite, shape {(self.num_envs, self.task.n_ramps)}; got shape {g.shape}")
        if speed_limit_kmh is not None:
            self.task.ask_speed_limits(speed_limit_kmh)
        return self._step(g)

    def _step(self, greens: np.ndarray):
        active = None
        if self._ended.any():
            if self.autoreset_mode == AutoresetMode.DISABLED:
                raise ResetNeeded(f"sub-envs {np.flatnonzero(self._ended).tolist()} ended (autoreset_mode DISABLED): "
                                  "reset them with reset(options={'reset_mask': mask}) before stepping")
            # NEXT_STEP (SAME_STEP has reset them already)
            reset_idx = np.flatnonzero(self._ended)
            self.task.reset(reset_idx, [self._rngs[i] for i in reset_idx])
            active = ~self._ended
        reward, cost = self.task.step(greens, self._rngs, active)
        stepped = np.ones(self.num_envs, dtype=bool) if active is None else active
        terminated = self.task.terminated & stepped
        truncated = (self.task.cycle_index >= self.max_episode_steps) & stepped & ~terminated
        infos = self._infos(self.task.cycle_tts(active), cost)
        if active is not None:  # the sub-envs just reset report their reset info (no tts, cost)
            for k in ("tts", "cost"):
                infos[f"_{k}"] = active.copy()
        ended = np.flatnonzero(terminated | truncated)
        if ended.size:
            infos["kpis"], infos["_kpis"] = self._masked(self.task.episode_kpis_of(ended), ended)
        obs = self.task.observations()
        self._ended = terminated | truncated
        if ended.size and self.autoreset_mode == AutoresetMode.SAME_STEP:
            obs, infos = self._reset_ended(ended, obs, infos)
        return obs, reward, terminated, truncated, infos

    def _reset_ended(self, ended: np.ndarray, obs: np.ndarray, infos: dict[str, Any]) -> tuple[np.ndarray, dict]:
        """SAME_STEP: reset the sub-envs ``ended`` now; their final observation and info go under
        ``final_obs`` / ``final_info``, their reset info replaces the step's."""
        final_obs = np.full(self.num_envs, None, dtype=object)
        for i in ended:
            final_obs[i] = obs[i]
        final_info, mask = self._masked(_rows(infos, ended), ended)
        self.task.reset(ended, [self._rngs[i] for i in ended])
        self._ended[ended] = False
        fresh = self.task.info_arrays()
        out: dict[str, Any] = {}
        for k, v in infos.items():
            if k.startswith("_"):
                continue
            if k in fresh:
                v = v.copy()
                v[ended] = fresh[k][ended]
                out[k], out[f"_{k}"] = v, infos[f"_{k}"]
            else:  # tts, cost, kpis: the ended step's, now only in final_info
                keep = infos[f"_{k}"].copy()
                keep[ended] = False
                if keep.any():
                    out[k], out[f"_{k}"] = v, keep
        out["final_obs"], out["_final_obs"] = final_obs, mask.copy()
        out["final_info"], out["_final_info"] = final_info, mask
        return self.task.observations(), out

    def _infos(self, tts: np.ndarray | None, cost: np.ndarray | None) -> dict[str, Any]:
        arrays = self.task.info_arrays(tts, cost)
        mask = np.ones(self.num_envs, dtype=bool)  # one mask for all the entries every sub-env has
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
                out[k] = np.zeros((self.num_envs, *v.shape[1:]), dtype=v.dtype)
                out[k][idx] = v
                out[f"_{k}"] = mask.copy()
        return out, mask

    def render(self):
        if self.render_mode is None:
            return None
        return tuple(self.task.render_frame(i, self.render_mode) for i in range(self.num_envs))

    # ------------------------------------------------------------------ Gymnasium's VectorEnv attributes
    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """One result per sub-env of the method (or attribute) ``name`` of this face, called once
        for the whole batch; ``render`` gives each sub-env's frame."""
        if name == "render":
            frames = self.render()
            return (None,) * self.num_envs if frames is None else frames
        value = getattr(self, name)
        if callable(value):
            value = value(*args, **kwargs)
        return (value,) * self.num_envs

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """The attribute ``name`` of every sub-env (this face's own: every sub-env shares it)."""
        return (getattr(self, name),) * self.num_envs

    def set_attr(self, name: str, values: Any) -> None:
        """Set the attribute ``name``: one value, or a list/tuple of ``num_envs`` equal values (the
        sub-envs share this face's attributes, so different values per sub-env raise ValueError)."""
        if isinstance(values, (list, tuple)):
            if len(values) != self.num_envs:
                raise ValueError(f"set_attr: {len(values)} values for {self.num_envs} sub-envs")
            if any(v is not values[0] and not np.array_equal(v, values[0]) for v in values):
                raise ValueError(f"set_attr({name!r}): the sub-envs of {type(self).__name__} share one face and "
                                 "its attributes; different values per sub-env are not supported")
            values = values[0]
        setattr(self, name, values)


def _rows(tree: dict[str, Any], idx: np.ndarray) -> dict[str, Any]:
    """The entries ``idx`` of every array of a vector info (its masks dropped), nested dicts kept."""
    return {k: _rows(v, idx) if isinstance(v, dict) else v[idx] for k, v in tree.items() if not k.startswith("_")}
